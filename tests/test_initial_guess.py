"""The extrapolated initial guess of the implicit viscous solves (solve/initial_guess.py, issue 12).

* The kernels are exact for a velocity linear in time (the line through two samples is the line itself),
  including unequal steps (c = theta dt / (t^n - t^(n-1))) and the first step (t^n = t^(n-1): c = 0).
* On the crucible with the lava at the viscosity cap (the stiff case of the source), the guess lowers the
  Krylov iterations per step and changes the solution only at the solver's tolerance: both runs converge
  every solve to |r|/|b| < 1.19e-7 per component, so each of the 40 solves of 20 steps may leave a
  relative error of that size in either run: if all of them added up, 4.8e-6. Bound: relative L2 difference
  of the fluid velocities < 1e-5 (measured 1.5e-7; a guess that changed what is solved, or an extrapolation
  the solver did not converge from, would show at 1e-3 or more, and the iteration count would rise).
"""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation
from lavastruct.solve import initial_guess as G

ROOT = Path(__file__).resolve().parents[1]


def _v3(a):
    return wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device=DEVICE)


def _f64(x):
    return wp.array([x], dtype=wp.float64, device=DEVICE)


@pytest.mark.parametrize("dt_prev,dt,theta", [(1e-3, 1e-3, 0.5), (2e-3, 1e-3, 0.5), (1e-3, 1.5e-3, 0.5)])
def test_the_time_extrapolation_is_exact_for_a_linear_velocity(dt_prev, dt, theta):
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3)) * 100.0  # u(t) = a + b t [m/s]
    t = 0.2
    u, u_prev = a + b * t, a + b * (t - dt_prev)
    out = wp.zeros(50, dtype=wp.vec3, device=DEVICE)
    wp.launch(G.guess_extrapolate_time, dim=50, device=DEVICE,
              inputs=[_v3(u), _v3(u_prev), _f64(t), _f64(t - dt_prev), wp.array([dt], dtype=float, device=DEVICE),
                      theta], outputs=[out])
    exact = a + b * (t + theta * dt)
    # float32 inputs of size |u| ~ 20 m/s: a few ulp
    assert np.allclose(out.numpy(), exact, rtol=0, atol=1e-4 * np.abs(exact).max())


def test_the_first_step_falls_back_to_the_current_velocity():
    u = np.ones((4, 3))
    out = wp.zeros(4, dtype=wp.vec3, device=DEVICE)
    wp.launch(G.guess_extrapolate_time, dim=4, device=DEVICE,
              inputs=[_v3(u), _v3(5 * u), _f64(0.0), _f64(0.0), wp.array([1e-3], dtype=float, device=DEVICE), 0.5],
              outputs=[out])
    assert np.array_equal(out.numpy(), u.astype(np.float32))


def test_the_half_step_extrapolation_is_exact():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    dt = 1e-3
    out = wp.zeros(20, dtype=wp.vec3, device=DEVICE)
    wp.launch(G.guess_extrapolate_half, dim=20, device=DEVICE, inputs=[_v3(a + b * dt / 2), _v3(a)], outputs=[out])
    assert np.allclose(out.numpy(), a + b * dt, rtol=0, atol=1e-6)


def _run(extrapolate: bool):
    ov = ["solver.dp=0.04", "fluid.0.temperature=1100", 'solver.scheme="semi_implicit"',
          f"solver.linear.extrapolate={'true' if extrapolate else 'false'}"]
    sim = Simulation(load_scene(ROOT / "scenarios" / "crucible_incline.toml", ov), DEVICE)
    sim.advance(20)
    sim.check_health()
    st = sim.linear_stats()
    nf = sim.model.n_fluid
    return sim.state.v.numpy()[:nf].astype(np.float64), st, sim.time()


def test_the_guess_saves_iterations_and_changes_the_solution_only_at_the_tolerance():
    v_on, on, t_on = _run(True)
    v_off, off, t_off = _run(False)
    print(f"iterations over 20 steps: extrapolated {on['iterations']}, warm start {off['iterations']}; "
          f"not converged {on['not_converged']} / {off['not_converged']}")
    assert on["not_converged"] == 0 and off["not_converged"] == 0
    assert on["iterations"] < off["iterations"]
    assert t_on == pytest.approx(t_off, rel=1e-5)  # the same dt sequence (dt comes from inviscid limits)
    rel = np.linalg.norm(v_on - v_off) / np.linalg.norm(v_off)
    print(f"relative L2 difference of the fluid velocities after 20 steps: {rel:.2e}")
    assert rel < 1e-5
