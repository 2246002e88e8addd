"""Heat transfer of issue 4 against closed-form solutions.

1) Half-space conduction (Cleary & Monaghan 1999 SPH Laplacian): a periodic slab at T0 on a
   solid held at Ts from t = 0; T(z, t) = Ts + (T0 - Ts) erf(z / (2 sqrt(kappa t))) (Carslaw &
   Jaeger 1959, sec. 2.4). Tolerance: 2% of T0 - Ts at every particle within 10 dp of the
   surface, at three times (issue 4).
2) Radiative + convective cooling of an isolated hot blob (sphere of fluid at rest, no
   gravity, no neighbours but itself): total loss rate sum_i m_i c_p dT_i/dt against
   (eps sigma (T^4 - T_air^4) + h_c (T - T_air)) 4 pi R^2 within 10% (issue 4), and, with a
   conduction fast enough to keep it nearly isothermal, its mean temperature after a lumped
   cooling interval against the lumped ODE m c_p dT/dt = -q(T) A, also within 10% of the drop.
The fluid never moves (p = 0, no gravity): the tests isolate the thermal operators.
"""

import math

import numpy as np
import pytest

from conftest import DEVICE
from lavastruct.lava.cooling_radiation_convection import SIGMA_SB
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation.analytic import erf_halfspace


def test_halfspace_conduction_matches_erf():
    dp, n_xy, depth = 0.01, 6, 0.2
    rho, cp, k = 1000.0, 1000.0, 100.0  # kappa = 1e-4 m^2/s
    kappa = k / (rho * cp)
    T0, Ts = 1300.0, 300.0
    w = n_xy * dp
    scene = scene_from_dict({
        "gravity": [0.0, 0.0, 0.0],
        "domain": {"lo": [0.0, 0.0, 0.0], "hi": [w, w, depth + 0.05], "periodic": ["x", "y"]},
        "solver": {"dp": dp, "t_end": 20.0, "c0": 0.01, "dt_max": 1.0},
        "material": {"density": rho, "viscosity": {"law": "constant", "nu": 1e-6}},
        "fluid": [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [w, w, depth], "hydrostatic": False,
                   "temperature": T0}],
        "boundary": [{"type": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "thermal": "fixed",
                      "temperature": Ts, "k": k}],
        "heat": {"conduction": "cleary_monaghan1999", "cp": cp, "k": k},
    })
    sim = Simulation(scene, DEVICE)
    nf = sim.model.n_fluid
    z = sim.state.x.numpy()[:nf, 2]
    near = z < 10 * dp
    errs = []
    for t_check in (2.5, 8.0, 20.0):
        while sim.time() < t_check - 1e-9:
            sim.advance(1)
        t = sim.time()
        T = sim.in_build_order(sim.state.extra["T"].numpy())[:nf]  # the rows of z (solver.resort_every)
        ref = erf_halfspace(z[near], t, T0, Ts, kappa)
        err = np.max(np.abs(T[near] - ref)) / (T0 - Ts)
        errs.append((t, err))
    assert np.allclose(sim.in_build_order(sim.state.x.numpy())[:nf, 2], z)  # nothing moved
    print("half-space conduction: max |T - T_erf| / (T0 - Ts) at t =", [f"{t:.2f} s: {e:.4f}" for t, e in errs])
    assert all(e < 0.02 for _, e in errs), errs


def blob_scene(R, dp, T0, k, t_end, eps=0.9, h_c=50.0, T_air=300.0):
    L = 2 * R + 8 * dp
    return {
        "gravity": [0.0, 0.0, 0.0],
        "domain": {"lo": [-L / 2] * 3, "hi": [L / 2] * 3},
        "solver": {"dp": dp, "t_end": t_end, "c0": 0.01, "dt_max": 10.0},
        "material": {"density": 2350.0, "viscosity": {"law": "constant", "nu": 1e-6}},
        "fluid": [{"type": "mesh", "file": "sphere_unit.stl", "scale": R, "hydrostatic": False, "temperature": T0}],
        "heat": {"cooling": "radiation_convection", "conduction": "cleary_monaghan1999" if k > 0 else "none",
                 "k": max(k, 1e-9), "cp": 1150.0, "emissivity": eps, "h_c": h_c, "T_air": T_air},
    }


def q_surface(T, eps=0.9, h_c=50.0, T_air=300.0):
    return eps * SIGMA_SB * (T**4 - T_air**4) + h_c * (T - T_air)


def test_blob_cooling_rate_matches_radiation_plus_convection():
    dp, R, T0 = 0.01, 0.06, 1323.0
    scene = scene_from_dict(blob_scene(R, dp, T0, 0.0, 1.0))
    sim = Simulation(scene, DEVICE)
    m, st = sim.model, sim.state
    sim.solvers["explicit"].evaluate_rates(st)
    nf = m.n_fluid
    area = sim.work.extra["surface_area"].numpy()[:nf]
    dTdt = sim.work.extra["dTdt"].numpy()[:nf]
    mass = m.mass.numpy()[:nf]
    # the sphere of the same volume as the particles (lattice sampling of the mesh)
    R_eq = (3 * nf * dp**3 / (4 * math.pi)) ** (1 / 3)
    A_ref = 4 * math.pi * R_eq**2
    loss = -float(np.sum(mass * 1150.0 * dTdt))
    ref = q_surface(T0) * A_ref
    flagged = area > 0
    x = st.x.numpy()[:nf]
    r = np.linalg.norm(x, axis=1)
    print(f"blob: {nf} particles, R_eq = {R_eq:.4f} m, area {area.sum():.5f} vs 4 pi R^2 = {A_ref:.5f} m^2, "
          f"loss {loss:.1f} W vs {ref:.1f} W ({loss / ref - 1:+.2%}); flagged r in [{r[flagged].min():.4f}, "
          f"{r[flagged].max():.4f}] m")
    assert loss == pytest.approx(ref, rel=0.10)
    # detection: no flagged particle deeper than one kernel support 2h below the surface
    assert r[flagged].min() > R_eq - 2 * m.h


def lumped(T0, t, a_over_mc, n=4000):
    """RK4 of dT/dt = -q(T) A / (M c_p) (smooth, slow: 4000 steps are converged to 1e-10)."""
    T, h = T0, t / n
    f = lambda y: -q_surface(y) * a_over_mc  # noqa: E731
    for _ in range(n):
        k1 = f(T)
        k2 = f(T + 0.5 * h * k1)
        k3 = f(T + 0.5 * h * k2)
        k4 = f(T + h * k3)
        T += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return T


def test_blob_cooling_lumped_temperature():
    """Conduction (k = 200 W/(m K), Biot = h_eff R / 3k ~ 0.01) keeps the blob nearly isothermal;
    the mean temperature follows the lumped ODE."""
    dp, R, T0, t_end = 0.01, 0.05, 1323.0, 40.0
    scene = scene_from_dict(blob_scene(R, dp, T0, 200.0, t_end))
    sim = Simulation(scene, DEVICE)
    nf = sim.model.n_fluid
    mass = sim.model.mass.numpy()[:nf]
    R_eq = (3 * nf * dp**3 / (4 * math.pi)) ** (1 / 3)
    A, M = 4 * math.pi * R_eq**2, float(mass.sum())
    while sim.time() < t_end - 1e-9:
        sim.advance(10)
    t = sim.time()
    T = sim.state.extra["T"].numpy()[:nf]
    T_mean = float(np.sum(mass * T) / M)
    T_ref = lumped(T0, t, A / (M * 1150.0))
    print(f"lumped blob: t = {t:.2f} s, {sim.steps()} steps, mean T {T_mean:.2f} K vs lumped {T_ref:.2f} K, drop "
          f"{T0 - T_mean:.2f} vs {T0 - T_ref:.2f} K ({(T0 - T_mean) / (T0 - T_ref) - 1:+.2%}), spread "
          f"{T.max() - T.min():.2f} K")
    assert (T0 - T_mean) == pytest.approx(T0 - T_ref, rel=0.10)


def test_conduction_into_a_conducting_solid():
    """Two half-spaces in contact (fluid at T1 over a conducting solid at T2, different k and rho c):
    the contact temperature is T_c = (e1 T1 + e2 T2) / (e1 + e2), e = sqrt(k rho c), and each side is
    an erf profile about it (Carslaw & Jaeger 1959, sec. 2.15). Checks the harmonic-mean pair
    conductivity and the solid's own heat capacity. Tolerance 2% of T1 - T2 within 8 dp of the
    contact (as the half-space test). The solid is 16 particle layers deep (solver.boundary_layers)."""
    dp, n_xy, depth = 0.01, 6, 0.16
    rho1, cp1, k1 = 1000.0, 1000.0, 100.0
    rho2, cp2, k2 = 2000.0, 500.0, 50.0
    T1, T2 = 1300.0, 300.0
    w = n_xy * dp
    scene = scene_from_dict({
        "gravity": [0.0, 0.0, 0.0],
        "domain": {"lo": [0.0, 0.0, 0.0], "hi": [w, w, depth + 0.05], "periodic": ["x", "y"]},
        "solver": {"dp": dp, "t_end": 20.0, "c0": 0.01, "dt_max": 1.0, "boundary_layers": 16},
        "material": {"density": rho1, "viscosity": {"law": "constant", "nu": 1e-6}},
        "fluid": [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [w, w, depth], "hydrostatic": False,
                   "temperature": T1}],
        "boundary": [{"type": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "thermal": "conducting",
                      "temperature": T2, "k": k2, "cp": cp2, "density": rho2}],
        "heat": {"conduction": "cleary_monaghan1999", "cp": cp1, "k": k1},
    })
    sim = Simulation(scene, DEVICE)
    z = sim.state.x.numpy()[:, 2]
    e1, e2 = math.sqrt(k1 * rho1 * cp1), math.sqrt(k2 * rho2 * cp2)
    Tc = (e1 * T1 + e2 * T2) / (e1 + e2)
    kap1, kap2 = k1 / (rho1 * cp1), k2 / (rho2 * cp2)
    near = np.abs(z) < 8 * dp
    errs = []
    for t_check in (4.0, 12.0):
        while sim.time() < t_check - 1e-9:
            sim.advance(1)
        t = sim.time()
        T = sim.in_build_order(sim.state.extra["T"].numpy())  # the rows of z (solver.resort_every)
        ref = np.where(z > 0, erf_halfspace(np.abs(z), t, T1, Tc, kap1), erf_halfspace(np.abs(z), t, T2, Tc, kap2))
        errs.append((t, float(np.max(np.abs(T[near] - ref[near])) / (T1 - T2))))
    print(f"two half-spaces: contact T {Tc:.1f} K; max |T - T_ref| / (T1 - T2):",
          [f"{t:.2f} s: {e:.4f}" for t, e in errs])
    assert all(e < 0.02 for _, e in errs), errs
