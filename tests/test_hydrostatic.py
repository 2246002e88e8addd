"""A column at rest: after settling, p = rho g d (hydrostatics) and nothing moves."""

import numpy as np

from conftest import DEVICE, column_in_tank
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation

RHO, G, H = 1000.0, 9.81, 0.2


def test_hydrostatic_column_pressure_and_rest():
    # A viscous liquid (nu = 0.05 m^2/s, lava-like) so the start-up acoustic oscillation is
    # damped within the run (decay rate ~ nu (pi/H)^2 = 12 1/s); dp = H/16.
    scene = scene_from_dict(column_in_tank(0.0125, 0.1, H, 0.25, nu=0.05, solver={"t_end": 0.3}))
    sim = Simulation(scene, DEVICE)
    sim.run(t_end=0.3, progress=False)
    nf = sim.model.n_fluid
    x = sim.state.x.numpy()[:nf]
    p = sim.state.p.numpy()[:nf]
    v = sim.state.v.numpy()[:nf]
    depth = H - x[:, 2]
    # away from the free surface (depth > 0.05 m = 4 dp) and from the walls (2 dp)
    m = (depth > 0.05) & (x[:, 2] > 0.025) & (x[:, 0] > 0.025) & (x[:, 0] < 0.075)
    assert m.sum() > 50
    ref = RHO * G * depth[m]
    rel = np.abs(p[m] - ref) / ref
    print(f"hydrostatic: max |p - rho g d| / rho g d = {rel.max():.4f} over {m.sum()} particles")
    # the bound: 3% (WCSPH pressure noise after settling is well below this)
    assert rel.max() < 0.03
    # at rest: speeds small against the gravity-wave speed sqrt(g H) = 1.4 m/s
    vmax = np.linalg.norm(v, axis=1).max()
    assert vmax < 0.01 * np.sqrt(G * H), vmax
    # no particle left the tank
    assert sim.state.active.numpy()[:nf].all()
