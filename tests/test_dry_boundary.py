"""Cost that follows the wetted work (issue 12): a boundary particle with no fluid within its kernel
support skips its neighbour loops (sph/fluid.py mark_wet; boundary_state, fluid_rates, the implicit
wall mirror viscous_implicit.wall_mirror_assemble and the thermal mirror heat_wall_temperature take
the no-neighbour values directly). The skip must change nothing: on the CPU (one thread,
deterministic sums) every array after 40 steps (the lava fields included) is bit-identical to the
run with solver.skip_dry_boundary = false, for a dynamic-boundary dam break (periodic in y: images),
the same with dummy particles and Adami no-slip, a wall of Newton tiles, the semi-implicit viscous
dam break (implicit wall mirror) and the lava crucible (fixed-temperature solids); and the skip must
actually skip: most of each scene's boundary is dry (the dam break's tank is 6 times as long as its
water column)."""

from pathlib import Path

import numpy as np
import pytest

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
CASES = [("dam_break", []),
         ("dam_break", ["solver.boundary_model=\"dummy\"", "solver.noslip=\"adami2012\""]),
         ("wall_impact_small", []), ("dam_break_viscous", ["solver.dp=0.04"]),
         ("crucible_incline", ["solver.dp=0.04"])]


def _state(scene_name, overrides, skip):
    scene = load_scene(ROOT / "scenarios" / f"{scene_name}.toml", overrides + [f"solver.skip_dry_boundary={skip}"])
    sim = Simulation(scene, DEVICE)
    sim.advance(40)
    st, w = sim.state, sim.work
    solver = sim.solvers[sim.scheme]
    out = {k: getattr(st, k).numpy().copy() for k in ("x", "v", "rho", "p")}
    out.update({k: getattr(w, k).numpy().copy() for k in ("a", "drho", "xh", "vh", "rhoh", "ph")})
    out.update({k: a.numpy().copy() for k, a in (st.extra | w.extra).items()})  # T, T_half, dTdt ... (lava)
    if sim.coupling is not None:
        out["body_force"] = sim.coupling.body_force.numpy().copy()
        out["body_q"] = sim.coupling.s0.body_q.numpy().copy()
    wet = solver.wet.numpy()[sim.model.n_fluid:]
    return out, float(np.mean(wet == 0)), sim.time()


@pytest.mark.parametrize("scene_name,overrides", CASES, ids=["dam_break", "dam_break_dummy_adami", "wall_impact_small",
                                                                      "dam_break_viscous_semi_implicit",
                                                                      "crucible_lava"])
def test_skipping_dry_boundary_changes_nothing(scene_name, overrides):
    on, dry, t = _state(scene_name, overrides, "true")
    off, dry_off, _ = _state(scene_name, overrides, "false")
    print(f"{scene_name} {overrides}: {dry:.1%} of the boundary dry at t = {t:.4f} s")
    assert dry_off == 0.0  # without the skip every particle counts as wet
    assert dry > 0.5       # measured: dam break 0.8x, wall 0.7x (see the printout)
    for k in on:
        assert np.array_equal(on[k], off[k], equal_nan=True), k
