"""Dam break against the surge-front data of Martin & Moyce (1952)."""

import numpy as np

from conftest import DEVICE, column_in_tank
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation.analytic import MARTIN_MOYCE_T, MARTIN_MOYCE_Z

A, G = 0.1, 9.81


def test_dam_break_front_matches_martin_moyce():
    # square column a x 2a (n^2 = 2), water, quasi-2D, dp = a/10
    scene = scene_from_dict(column_in_tank(0.01, A, 2 * A, 0.3, nu=1e-6, fluid_width=A, tank_width=0.6,
                                           solver={"t_end": 0.23}))
    sim = Simulation(scene, DEVICE)
    T_star = np.sqrt(2 * G / A)
    results = []
    for T in (2.0, 2.5, 3.0):  # established surge; earlier times depend on the gate in the experiment
        t = T / T_star
        while sim.time() < t:
            sim.advance(1)
        x = sim.state.x.numpy()[: sim.model.n_fluid]
        front = x[:, 0].max() + 0.5 * sim.model.dp  # particle centre + half a spacing
        Z = front / A
        Z_ref = np.interp(sim.time() * T_star, MARTIN_MOYCE_T, MARTIN_MOYCE_Z)
        results.append((T, Z, Z_ref))
        print(f"T = {T}: Z = {Z:.3f}, Martin & Moyce {Z_ref:.3f}")
    for T, Z, Z_ref in results:
        # the bound: 10% (experiment scatter and the gate release are a few %)
        assert abs(Z - Z_ref) / Z_ref < 0.10
