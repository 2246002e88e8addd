"""Semi-implicit viscous integration (Zago et al. 2018): hard cases stay stable and accurate
in float32 at time steps far beyond the explicit viscous limit C3 rho h^2 / mu."""

import numpy as np
import pytest

from conftest import DEVICE, channel, column_in_tank
from lavastruct.model import kinetic_energy
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation.analytic import couette_series, poiseuille_series

RHO_LAVA, G = 2350.0, 9.81


@pytest.mark.parametrize("nu_cap", [46.45, 81.93, 67258.0], ids=["low", "medium", "high"])
def test_still_lava_box_stays_at_rest(nu_cap):
    """The source's viscosity caps; 300 semi-implicit steps at the sound-speed dt."""
    H = 0.1
    scene = scene_from_dict(column_in_tank(0.01, 0.1, H, 0.12, nu=nu_cap, material={"density": RHO_LAVA},
                                           solver={"scheme": "semi_implicit", "t_end": 1.0}))
    sim = Simulation(scene, DEVICE)
    mass = sim.model.n_fluid * RHO_LAVA * sim.model.dp**3
    energy_scale = mass * G * H  # potential energy of the column [J]
    ke = []
    for _ in range(10):
        sim.advance(30)
        sim.check_health()  # raises on NaN / runaway speed / collapsed dt
        ke.append(kinetic_energy(sim.model, sim.state))
    lg = sim.work.dt_log.numpy()
    dt, dt_visc = lg[0], lg[3]
    print(f"nu_max = {nu_cap} m^2/s: dt = {dt:.3g} s; the explicit scheme would need dt <= {dt_visc:.3g} s "
          f"({dt / dt_visc:.3g}x smaller, {int(sim.time() / dt_visc)} steps for these {sim.steps()}); "
          f"KE/(M g H) = {max(ke) / energy_scale:.2e}")
    assert sim.steps() == 300
    # dt set by sound speed, not by viscosity: at least 100x the explicit viscous limit
    assert dt > 100 * dt_visc
    # at rest: kinetic energy is round-off small against the column's potential energy ...
    assert max(ke) < 1e-9 * energy_scale
    # ... and does not grow: the last third of the run holds no more than the first third
    assert np.mean(ke[-3:]) <= np.mean(ke[:3]) * 1.01
    # hydrostatic pressure kept (3%, as for the explicit column test), away from surface and walls
    nf = sim.model.n_fluid
    x, p = sim.state.x.numpy()[:nf], sim.state.p.numpy()[:nf]
    depth = H - x[:, 2]
    m = (depth > 0.04) & (x[:, 2] > 0.02) & (x[:, 0] > 0.02) & (x[:, 0] < 0.08)
    ref = RHO_LAVA * G * depth[m]
    assert np.max(np.abs(p[m] - ref) / ref) < 0.03
    ls = sim.linear_stats()
    assert ls["not_converged"] == 0 and ls["solves"] == 600


L_CH, NU_CH = 0.1, 1.0  # 10 cm channel of a 1 m^2/s fluid: tau = L^2 / (pi^2 nu) = 1.01 ms


def _be_series(z, t, dt, L, nu, coeffs):
    """The series solution with each mode damped as backward Euler does, (1 + lambda dt)^(-t/dt)
    instead of exp(-lambda t): the time-discretisation error the implicit viscous step is
    expected to make. ``coeffs(z)`` yields (amplitude(z), lambda) per mode."""
    out = 0.0
    for amp, lam in coeffs(z):
        out = out + amp * (1.0 + lam * dt) ** (-t / dt)
    return out


def _run_channel(F, c0, steps_per_check, checks, lid=0.0):
    d = channel(L_CH / 20, L_CH, NU_CH, F, solver={"scheme": "semi_implicit", "c0": c0, "dt_max": 1.0})
    d["boundary"][1]["velocity"] = [lid, 0.0, 0.0]
    sim = Simulation(scene_from_dict(d), DEVICE)
    for _ in range(checks):
        sim.advance(steps_per_check)
        nf = sim.model.n_fluid
        yield sim, sim.state.x.numpy()[:nf, 2], sim.state.v.numpy()[:nf]


def test_high_viscosity_poiseuille_at_100x_viscous_dt():
    F = 8.0
    vmax = F * L_CH**2 / (8 * NU_CH)  # 1 cm/s
    tau = L_CH**2 / (np.pi**2 * NU_CH)

    def modes(z):
        for n in range(200):
            k = 2 * n + 1
            yield (-4 * F * L_CH**2 / (NU_CH * np.pi**3 * k**3) * np.sin(k * np.pi * z / L_CH),
                   k * k * np.pi**2 * NU_CH / L_CH**2)

    # c0 = 3.08 m/s puts the sound-speed dt at 100x the explicit viscous limit (dt = 0.52 tau)
    worst_be, worst_exact = 0.0, 0.0
    for sim, z, v in _run_channel(F, 3.08, 2, 8):
        t, dt = sim.time(), sim.dt()
        lg = sim.work.dt_log.numpy()
        assert dt >= 99 * lg[3]
        exact = poiseuille_series(z, t, L_CH, NU_CH, F)
        be = F / (2 * NU_CH) * z * (L_CH - z) + _be_series(z, t, dt, L_CH, NU_CH, modes)
        e_exact = np.sqrt(np.mean((v[:, 0] - exact) ** 2)) / vmax
        e_be = np.sqrt(np.mean((v[:, 0] - be) ** 2)) / vmax
        worst_be, worst_exact = max(worst_be, e_be), max(worst_exact, e_exact)
        print(f"t/tau = {t / tau:.2f}: L2 vs exact {e_exact:.4f}, vs backward-Euler-damped series {e_be:.4f}")
    # transient: the time-discretisation (backward-Euler) damping error, quantified here as up
    # to 6% of v_max at t = tau, is what separates SPH from the exact series; against the
    # series with backward-Euler damping the SPH transient agrees within 1% L2 at all times
    assert worst_be < 0.01
    assert worst_exact > 0.03  # the damping error is real and visible at this dt, not hidden
    # steady state (t = 8 tau): within 1% of the analytic profile
    assert e_exact < 0.01
    for sim, z, v in _run_channel(F, 1.0, 40, 1):  # dt = 300x the viscous limit, 64 tau
        steady = F / (2 * NU_CH) * z * (L_CH - z)
        e = np.sqrt(np.mean((v[:, 0] - steady) ** 2)) / vmax
        print(f"dt = {sim.dt() / sim.work.dt_log.numpy()[3]:.0f}x viscous limit: steady L2 = {e:.4f}")
        assert e < 0.01


def test_high_viscosity_couette_at_100x_viscous_dt():
    v0 = 0.01
    tau = L_CH**2 / (np.pi**2 * NU_CH)

    def modes(z):
        for n in range(1, 200):
            yield 2 * v0 / (n * np.pi) * (-1) ** n * np.sin(n * np.pi * z / L_CH), n * n * np.pi**2 * NU_CH / L_CH**2

    worst_be = 0.0
    for sim, z, v in _run_channel(0.0, 3.08, 2, 8, lid=v0):
        t, dt = sim.time(), sim.dt()
        be = v0 * z / L_CH + _be_series(z, t, dt, L_CH, NU_CH, modes)
        exact = couette_series(z, t, L_CH, NU_CH, v0)
        e_be = np.sqrt(np.mean((v[:, 0] - be) ** 2)) / v0
        e_exact = np.sqrt(np.mean((v[:, 0] - exact) ** 2)) / v0
        worst_be = max(worst_be, e_be)
        print(f"Couette t/tau = {t / tau:.2f}: L2 vs exact {e_exact:.4f}, vs backward-Euler series {e_be:.4f}")
    # the lid's mirrored wall velocity is solved with the unknowns (BiCGSTAB): the transient
    # matches the backward-Euler-damped series within 1% of v0 (0.07% measured; with the wall
    # velocity lagged one stage instead it was 15% at t = tau), the steady profile within 1%
    assert worst_be < 0.01
    assert e_exact < 0.01


def test_viscous_column_collapse_explicit_and_semi_implicit_agree():
    """Column collapse at nu = 1 m^2/s, same resolution: fronts within 5%, and the whole
    displacement field of the particles (same particles in both runs) within 10%."""
    runs = {}
    for scheme in ("explicit", "semi_implicit"):
        scene = scene_from_dict(column_in_tank(0.02, 0.15, 0.3, 0.35, nu=1.0, fluid_width=0.15, tank_width=0.3,
                                               solver={"scheme": scheme, "t_end": 0.25}))
        sim = Simulation(scene, DEVICE)
        x0 = sim.state.x.numpy()[: sim.model.n_fluid].copy()
        sim.run(progress=False)
        x = sim.in_build_order(sim.state.x.numpy())[: sim.model.n_fluid]  # the rows of x0 (solver.resort_every)
        runs[scheme] = (x[:, 0].max() - x0[:, 0].max(), x - x0, sim.steps())
        print(f"{scheme}: front advanced {runs[scheme][0]:.4f} m, mean displacement "
              f"{np.linalg.norm(x - x0, axis=1).mean():.4f} m in {sim.steps()} steps")
    (adv_e, d_e, n_e), (adv_s, d_s, n_s) = runs["explicit"], runs["semi_implicit"]
    field = np.linalg.norm(d_s - d_e) / np.linalg.norm(d_e)
    print(f"front difference {abs(adv_s - adv_e) / adv_e:.4f}, displacement-field difference {field:.4f}")
    assert adv_e > 0.005  # the column really collapses (a quarter dp of front advance at t = 0.25 s)
    assert abs(adv_s - adv_e) / adv_e < 0.05
    # the two schemes move the same particles the same way (different dt and viscous
    # integration: the difference is the time-discretisation error, a few %)
    assert field < 0.10
    # and in fewer steps: at dp = 0.02 m the viscous limit is only ~4x below the sound-speed dt
    assert n_s * 2 < n_e


def test_auto_scheme_picks_the_cheaper_one():
    # water: the viscous limit is far above the sound-speed dt -> explicit is cheaper
    water = scene_from_dict(column_in_tank(0.02, 0.1, 0.2, 0.3, nu=1e-6, fluid_width=0.1, tank_width=0.5,
                                           solver={"scheme": "auto", "t_end": 1.0, "sync_interval": 10}))
    sim = Simulation(water, DEVICE)
    sim.run(progress=False, max_steps=80)
    print("water:", sim.steps_by_scheme)
    assert sim.scheme == "explicit" and sim.steps_by_scheme["explicit"] > sim.steps_by_scheme["semi_implicit"]
    # lava at the low cap: explicit dt is ~500x smaller -> semi-implicit
    lava = scene_from_dict(column_in_tank(0.02, 0.1, 0.2, 0.3, nu=46.45, fluid_width=0.1, tank_width=0.5,
                                          material={"density": RHO_LAVA},
                                          solver={"scheme": "auto", "t_end": 1.0, "sync_interval": 10}))
    sim = Simulation(lava, DEVICE)
    sim.run(progress=False, max_steps=80)
    print("lava:", sim.steps_by_scheme)
    assert sim.scheme == "semi_implicit"
    assert sim.steps_by_scheme["semi_implicit"] > sim.steps_by_scheme["explicit"]
