"""Viscosity laws of issue 4 against their formulas (evaluated by the Warp kernels the solver runs).

References: VFT base-10 form with the GPUSPH lava test constants (A = -5.94, B = 5500 K,
C = 610 K; nu(1323 K) = 0.0253 m^2/s at rho = 2350, shared/notes/references.md), the source's
cap nu_max = 46.45 m^2/s; Arrhenius mu_ref exp(E/R (1/T - 1/T_ref)); Papanastasiou (1987)
mu = K gd^(n-1) + tau_y (1 - exp(-m gd))/gd. Tolerances: 2e-5 relative against the closed form
(float32 kernels, exponent ~ 10: float32 rounding of log10 mu is ~1e-7 x 10 -> 2.3e-6 x ln 10),
and the published 3-digit nu(T0) to half a unit of its last digit (0.2%).
"""

import math

import numpy as np
import pytest
import warp as wp

from conftest import DEVICE, channel
from lavastruct.lava.rheology_arrhenius import R_GAS, rheology_arrhenius
from lavastruct.lava.rheology_vft import rheology_vft
from lavastruct.errors import SceneError
from lavastruct.lava.yield_papanastasiou1987 import TAU_CONSTANT, TAU_DRAGONI1989, rheology_papanastasiou1987
from lavastruct.lava.yield_stress_dragoni1989 import EXP_BOUND, dragoni1989_yield_stress, dragoni1989_yield_stress_host
from lavastruct.model import build
from lavastruct.scene import scene_from_dict
from lavastruct.solve.integrators import make_solver

A, B, C = -5.94, 5500.0, 610.0
RHO = 2350.0
CAP = 46.45 * RHO  # nu_max = 46.45 m^2/s
CONST_TAU = (None, TAU_CONSTANT, 0.0, 0.0, 0.0)  # rheology_papanastasiou1987's T, tau_law, b, c, T_L: constant tau_y


def run_pointwise(kernel, T, *args, mu_in=None):
    T = np.asarray(T, np.float32)
    Ta = wp.array(T, dtype=float, device=DEVICE)
    kind = wp.zeros(len(T), dtype=wp.int32, device=DEVICE)
    mu = wp.array(np.zeros(len(T), np.float32) if mu_in is None else np.asarray(mu_in, np.float32), dtype=float,
                  device=DEVICE)
    wp.launch(kernel, dim=len(T), inputs=[Ta, kind, *args], outputs=[mu], device=DEVICE)
    return mu.numpy().astype(float)


def vft(T):
    return 10.0 ** (A + B / (np.asarray(T, float) - C))


def test_vft_values_cap_and_continuity():
    T = np.array([1323.0, 1250.0, 1200.0, 1150.0])
    mu = run_pointwise(rheology_vft, T, A, B, C, 1e30)
    np.testing.assert_allclose(mu, vft(T), rtol=2e-5)
    assert abs(mu[0] / RHO - 0.0253) < 0.5e-4  # the source's nu(T0) (0.02528 here)
    # cap: below the cap temperature the viscosity is the cap, never above it
    T_cap = C + B / (math.log10(CAP) - A)  # 1111.0 K
    assert abs(T_cap - 1111.0) < 1.0
    cold = np.array([T_cap - 1.0, 1000.0, 800.0, 611.0, 610.0, 500.0])
    mu_c = run_pointwise(rheology_vft, cold, A, B, C, CAP)
    np.testing.assert_allclose(mu_c, CAP, rtol=1e-6)
    # continuity at the cap: mu(T_cap +- 0.01 K) within the slope d ln mu/dT = ln10 B/(T-C)^2 = 0.0505/K of the cap
    mu_pm = run_pointwise(rheology_vft, [T_cap - 0.01, T_cap + 0.01, T_cap + 1.0], A, B, C, CAP)
    slope = math.log(10) * B / (T_cap - C) ** 2
    assert mu_pm[0] == pytest.approx(CAP, rel=1e-6)
    assert 0.0 <= 1.0 - mu_pm[1] / CAP < 2 * slope * 0.01
    assert mu_pm[2] == pytest.approx(vft(T_cap + 1.0), rel=2e-5)
    # monotone over the whole range
    Ts = np.linspace(700.0, 1400.0, 200)
    mus = run_pointwise(rheology_vft, Ts, A, B, C, CAP)
    assert np.all(np.diff(mus) <= 0.0) and mus.max() <= CAP


def test_arrhenius_values_and_cap():
    mu_ref, T_ref, E = 100.0, 1373.0, 3.0e5
    T = np.array([1373.0, 1300.0, 1250.0, 1400.0])
    mu = run_pointwise(rheology_arrhenius, T, mu_ref, E / R_GAS, T_ref, 1e30)
    np.testing.assert_allclose(mu, mu_ref * np.exp(E / R_GAS * (1 / T - 1 / T_ref)), rtol=2e-5)
    mu_c = run_pointwise(rheology_arrhenius, [900.0], mu_ref, E / R_GAS, T_ref, 5.0e4)
    assert mu_c[0] == pytest.approx(5.0e4, rel=1e-6)


def test_papanastasiou_bingham_and_herschel_bulkley():
    tau, m, K = 200.0, 50.0, 10.0
    gd = np.array([1e-6, 1e-3, 0.1, 1.0, 10.0, 100.0])
    ref = K + tau * (1 - np.exp(-m * gd)) / gd
    out = run_pointwise(rheology_papanastasiou1987, gd, K, tau, 1.0, m, 1e30, *CONST_TAU)
    np.testing.assert_allclose(out, ref, rtol=1e-4)
    assert out[0] == pytest.approx(K + tau * m, rel=1e-4)  # finite at rest
    # Herschel-Bulkley n = 0.5, consistency from the temperature law (mu array), cap respected
    n = 0.5
    out = run_pointwise(rheology_papanastasiou1987, gd, 0.0, tau, n, m, 1e30, *CONST_TAU,
                        mu_in=np.full(len(gd), K))
    np.testing.assert_allclose(out, K * gd ** (n - 1) + tau * (1 - np.exp(-m * gd)) / gd, rtol=1e-4)
    out = run_pointwise(rheology_papanastasiou1987, gd, K, tau, 1.0, m, 500.0, *CONST_TAU)
    assert out.max() <= 500.0 * (1 + 1e-6)


def test_strain_rate_of_simple_shear_and_scene_viscosity():
    """gd = sqrt(2 D:D) of v = (S z, 0, 0) is S; interior particles of a periodic channel, the
    renormalised gradient is exact for a linear field on the lattice (tolerance 0.1%)."""
    dp, L, S = 0.01, 0.12, 2.0
    sc = channel(dp, L, 1.0, 0.0, solver={"c0": 1.0},
                 material={"density": RHO, "viscosity": {"law": "vft", "nu_max": 46.45, "yield_law": "bingham",
                                                         "yield_stress": 100.0, "regularisation": 10.0}})
    sc.pop("gravity")
    sc["gravity"] = [0.0, 0.0, 0.0]
    _, _, mu, gd, _ = sheared_viscosity(scene_from_dict(sc), S)
    np.testing.assert_allclose(gd, S, rtol=1e-3)
    # T = 1323 K everywhere: mu = VFT(1323) + tau (1 - exp(-m S))/S
    np.testing.assert_allclose(mu, vft(1323.0) + 100.0 * (1 - math.exp(-10.0 * S)) / S, rtol=1e-4)


# --- temperature-dependent yield stress, Dragoni (1989): tau_y = b (exp(c (T_L - T)) - 1) below T_L, 0 above ---

B_D, C_D, T_LIQ = 0.01, 0.08, 1393.0  # Pa, 1/K, K (typical basalt b, c; a basalt liquidus)
EPS32 = float(np.finfo(np.float32).eps)  # 1.19e-7


@wp.kernel
def eval_dragoni1989(T: wp.array(dtype=float), b: float, c: float, T_L: float, tau: wp.array(dtype=float)):
    i = wp.tid()
    tau[i] = dragoni1989_yield_stress(T[i], b, c, T_L)


def f32(v):
    """The float32 value a kernel receives, back in float64."""
    return np.asarray(v, np.float32).astype(float)


def dragoni_device(T, b=B_D, c=C_D, T_L=T_LIQ):
    Ta = wp.array(np.asarray(T, np.float32), dtype=float, device=DEVICE)
    out = wp.zeros(len(T), dtype=float, device=DEVICE)
    wp.launch(eval_dragoni1989, dim=len(T), inputs=[Ta, b, c, T_L], outputs=[out], device=DEVICE)
    return out.numpy().astype(float)


def dragoni_numpy(T, b=B_D, c=C_D, T_L=T_LIQ):
    """The formula in float64 (written out, not the module's code) at the float32 inputs the kernel gets, so a
    comparison measures the kernel's float32 arithmetic only; exponent bounded at EXP_BOUND as documented."""
    T, b, c, T_L = f32(T), float(f32(b)), float(f32(c)), float(f32(T_L))
    x = np.minimum(c * (T_L - T), EXP_BOUND)
    return np.where(T < T_L, b * (np.exp(x) - 1.0), 0.0)


def dragoni_rtol(T, c=C_D, T_L=T_LIQ):
    """Tolerance of the float32 law: rounding x = c (T_L - T) gives a relative x eps/2 on exp(x) (T_L - T itself
    is exact for T within a factor 2 of T_L, Sterbenz); exp, log and the products of Kahan's expm1 a few eps/2.
    Bound: 4 eps32 (1 + x), twice the sum of these."""
    x = np.minimum(float(f32(c)) * np.maximum(float(f32(T_L)) - f32(T), 0.0), EXP_BOUND)
    return 4.0 * EPS32 * (1.0 + x)


def test_dragoni1989_yield_stress_law_values_and_liquidus():
    """tau_y(T) against the formula in numpy: exact zero at and above the liquidus, the formula to
    4 eps32 (1 + x) below it (x = c (T_L - T), see dragoni_rtol), continuous at T_L with slope b c, monotone,
    and the host (float64) evaluation used for isothermal scenes agrees with the kernel."""
    dT = 1.0 / 64.0  # K, exactly representable next to 1393 K in float32 (ulp there 1.2e-4 K)
    above = np.array([T_LIQ + 200.0, T_LIQ + 1.0, T_LIQ + dT, T_LIQ])
    below = np.array([T_LIQ - dT, T_LIQ - 0.5, T_LIQ - 10.0, T_LIQ - 50.0, T_LIQ - 100.0, T_LIQ - 200.0,
                      T_LIQ - 300.0, T_LIQ - 1000.0])  # the last one beyond the exponent bound (x = 80 > 60)
    tau_above = dragoni_device(above)
    assert np.all(tau_above == 0.0), tau_above  # no yield strength at or above the liquidus: exactly 0
    tau = dragoni_device(below)
    ref = dragoni_numpy(below)
    rel = np.abs(tau / ref - 1.0)
    print(f"\ndragoni1989: tau_y(T_L - 100 K) = {tau[4]:.6g} Pa (formula {ref[4]:.6g}); max rel. error "
          f"{rel.max():.2e}, max rel./tolerance {np.max(rel / dragoni_rtol(below)):.3f}")
    np.testing.assert_array_less(rel, dragoni_rtol(below))
    assert ref[4] == pytest.approx(0.01 * (math.exp(8.0) - 1.0), rel=1e-6)  # 29.80 Pa: the numpy reference itself
    # continuity at T_L: tau(T_L - dT) = b (exp(c dT) - 1) = b c dT (1 + c dT / 2 + ...): slope b c within c dT
    slope = tau[0] / dT
    assert abs(slope / (B_D * C_D) - 1.0) < C_D * dT, slope
    # monotone (non-increasing in T) across the liquidus
    Ts = np.linspace(T_LIQ - 400.0, T_LIQ + 50.0, 451)
    taus = dragoni_device(Ts)
    assert np.all(np.diff(taus) <= 0.0) and taus[-1] == 0.0 and taus[0] > 0.0
    # the host evaluation (float64) against the float32 kernel, same tolerance; and 0 above the liquidus
    host = np.array([dragoni1989_yield_stress_host(float(t), B_D, C_D, T_LIQ) for t in f32(below)])
    np.testing.assert_array_less(np.abs(tau / host - 1.0), dragoni_rtol(below))
    assert all(dragoni1989_yield_stress_host(float(t), B_D, C_D, T_LIQ) == 0.0 for t in above)


def test_papanastasiou_kernel_uses_per_particle_dragoni1989_tau():
    """rheology_papanastasiou1987 with tau_law = TAU_DRAGONI1989 on a tiny particle array with a spread of
    temperatures (0.23 K above the liquidus to 213 K below) uses tau_y(T_i) per particle:
    mu_i = K + tau_y(T_i) (1 - exp(-m gd_i)) / gd_i, against numpy. Tolerance per particle: dragoni_rtol(T_i)
    (the tau_y term) + 8 eps32 for the few float32 operations of the Papanastasiou term (m gd >= 2.5 here, so
    1 - exp(-m gd) has no cancellation). A boundary particle is left untouched; with TAU_CONSTANT the T array
    is ignored (the constant-tau path)."""
    m, K, cap = 50.0, 10.0, 1e30
    T = np.array([1180.0, 1230.0, 1280.0, 1330.0, 1370.0, 1390.0, T_LIQ, 1393.23, 1450.0, 1300.0])
    gd = np.array([0.05, 0.2, 1.0, 3.0, 10.0, 20.0, 0.5, 2.0, 7.0, 1.0])
    kind = np.zeros(len(T), np.int32)
    kind[-1] = 1  # boundary particle: its mu must not be written
    mu0 = np.full(len(T), 123.0)

    def launch(K_const, mu_in, tau_law, tau_const=0.0):
        mu = wp.array(np.asarray(mu_in, np.float32), dtype=float, device=DEVICE)
        wp.launch(rheology_papanastasiou1987, dim=len(T), device=DEVICE,
                  inputs=[wp.array(gd.astype(np.float32), dtype=float, device=DEVICE),
                          wp.array(kind, dtype=wp.int32, device=DEVICE), K_const, tau_const, 1.0, m, cap,
                          wp.array(T.astype(np.float32), dtype=float, device=DEVICE), tau_law, B_D, C_D, T_LIQ],
                  outputs=[mu])
        return mu.numpy().astype(float)

    g = f32(gd)
    plastic = dragoni_numpy(T) * (1.0 - np.exp(-float(f32(m)) * g)) / g
    fl = kind == 0
    tol = dragoni_rtol(T) + 8 * EPS32
    assert np.count_nonzero(dragoni_numpy(T)[fl] == 0.0) == 3 and np.all(dragoni_numpy(T)[:6] > 0.0)
    # constant consistency K
    out = launch(K, mu0, TAU_DRAGONI1989)
    ref = K + plastic
    rel = np.abs(out[fl] / ref[fl] - 1.0)
    print(f"\npapanastasiou + dragoni1989 per particle: mu = {np.round(out[fl], 4)} Pa s; max rel. error "
          f"{rel.max():.2e} (tolerance {tol[fl].min():.1e} .. {tol[fl].max():.1e})")
    np.testing.assert_array_less(rel, tol[fl])
    assert out[-1] == 123.0
    # consistency from the temperature law (mu array, here VFT(T_i)): composes with the T-dependent tau_y
    K_T = vft(T)
    out = launch(0.0, K_T, TAU_DRAGONI1989)
    ref = f32(K_T) + plastic
    np.testing.assert_array_less(np.abs(out[fl] / ref[fl] - 1.0), tol[fl])
    # TAU_CONSTANT with the same T array: tau_y = the constant for every particle (T not read)
    out = launch(K, mu0, TAU_CONSTANT, tau_const=200.0)
    ref = K + 200.0 * (1.0 - np.exp(-float(f32(m)) * g)) / g
    np.testing.assert_allclose(out[fl], ref[fl], rtol=8 * EPS32)


def yield_channel(dp, L, viscosity, **extra):
    """Periodic shear channel without gravity (as in test_strain_rate_of_simple_shear_and_scene_viscosity)."""
    sc = channel(dp, L, 1.0, 0.0, solver={"c0": 1.0}, material={"density": RHO, "viscosity": viscosity}, **extra)
    sc["gravity"] = [0.0, 0.0, 0.0]
    return sc


def sheared_viscosity(scene, S, T_of_z=None):
    """mu and gd of the interior fluid particles after one rate evaluation of v = (S z, 0, 0); T_of_z sets the
    temperature field (heat scenes) before it."""
    model, state, work = build(scene, DEVICE)
    x = state.x.numpy()
    v = np.zeros_like(x)
    v[:, 0] = S * x[:, 2]
    state.v.assign(v.astype(np.float32))
    solver = make_solver(model, state, work)
    if T_of_z is not None:
        T = state.extra["T"].numpy()
        T[: model.n_fluid] = T_of_z(x[: model.n_fluid, 2])
        state.extra["T"].assign(T)
    solver.evaluate_rates(state)
    z = x[: model.n_fluid, 2]
    L = scene.domain.hi[2]
    inner = (z > 3 * scene.solver.dp) & (z < L - 3 * scene.solver.dp)
    gd = work.extra["strain_rate"].numpy()[: model.n_fluid][inner]
    mu = work.mu.numpy()[: model.n_fluid][inner]
    return model, state, mu, gd, z[inner]


def test_dragoni1989_wiring_isothermal_and_with_temperature():
    """Scene wiring. Isothermal (constant law, no [heat]): no temperature field, tau_y evaluated once at
    heat.T_fluid = T_L - 50 K (0.536 Pa). With a temperature law (VFT: heat.temperature active): tau_y(T_i)
    per particle from a temperature field spanning 1320..1420 K across the liquidus. mu is compared with
    mu_T + tau_y (1 - exp(-m gd_i)) / gd_i at the kernel's own strain rate gd_i, so only the tau_y wiring is
    measured: 2e-5 relative (VFT's float32 tolerance, the largest term; test_vft_values_cap_and_continuity)."""
    dp, L, S, m = 0.01, 0.12, 2.0, 10.0
    yield_keys = {"yield_law": "bingham", "yield_stress_law": "dragoni1989", "dragoni_T_liquidus": T_LIQ,
                  "regularisation": m}
    # isothermal: constant consistency, T0 from heat.T_fluid; no heat effect, no T field
    nu = 0.05
    scene = scene_from_dict(yield_channel(dp, L, {"law": "constant", "nu": nu, **yield_keys},
                                          heat={"T_fluid": T_LIQ - 50.0}))
    model, state, mu, gd, _ = sheared_viscosity(scene, S)
    assert "heat.temperature" not in model.plan.names and "T" not in state.fields()
    tau0 = B_D * (math.exp(C_D * 50.0) - 1.0)  # 0.536 Pa
    ref = nu * RHO + tau0 * (1.0 - np.exp(-m * gd)) / gd
    np.testing.assert_allclose(mu, ref, rtol=2e-5)
    # and the tau_y term is really there (not the constant-law default 0): it is 0.27 Pa s of 117.77
    assert np.all(mu - nu * RHO > 0.5 * tau0 / S)
    # temperature field (VFT law -> heat.temperature): per particle tau_y(T_i)
    scene = scene_from_dict(yield_channel(dp, L, {"law": "vft", "nu_max": 46.45, **yield_keys}))
    T_of_z = lambda z: 1250.0 + 2000.0 * z  # noqa: E731  (interior particles: 1320 .. 1420 K)
    model, state, mu, gd, z = sheared_viscosity(scene, S, T_of_z)
    assert "heat.temperature" in model.plan.names
    Tz = f32(T_of_z(z))
    tau = dragoni_numpy(Tz)
    assert tau.max() > 10 * tau[tau > 0].min() and np.any(tau == 0.0)  # a real spread, and above the liquidus
    ref = np.minimum(vft(Tz) + tau * (1.0 - np.exp(-m * gd)) / gd, CAP)
    rel = np.abs(mu / ref - 1.0)
    print(f"\ndragoni1989 in a VFT scene: tau_y {tau.min():.3g}..{tau.max():.3g} Pa, "
          f"max rel. error of mu {rel.max():.2e}")
    np.testing.assert_array_less(rel, 2e-5)
    # the tau_y term is resolved at this tolerance: at the coldest particles it is > 100 x the tolerance of mu
    assert np.max(tau * (1.0 - np.exp(-m * gd)) / gd / ref) > 100 * 2e-5


@pytest.mark.parametrize("viscosity,message", [
    ({"yield_stress_law": "dragoni"}, "material.viscosity.yield_stress_law: expected one of 'constant', 'dragoni1989'"),
    ({"yield_stress_law": "dragoni1989"}, "material.viscosity.dragoni_T_liquidus: yield_stress_law 'dragoni1989' "
                                          "needs the liquidus temperature > 0 (K)"),
    ({"yield_stress_law": "dragoni1989", "dragoni_T_liquidus": T_LIQ, "dragoni_c": -0.08},
     "material.viscosity.dragoni_c: expected a value > 0 (1/K), got -0.08"),
    ({"yield_stress_law": "dragoni1989", "dragoni_T_liquidus": T_LIQ, "yield_law": "none"},
     "material.viscosity.yield_stress_law: 'dragoni1989' needs yield_law"),
], ids=["bad choice", "no liquidus", "negative c", "no yield law"])
def test_dragoni1989_scene_errors_name_the_key(viscosity, message):
    keys = {"law": "constant", "nu": 0.01, "yield_law": "bingham", **viscosity}
    with pytest.raises(SceneError) as err:
        scene_from_dict(yield_channel(0.01, 0.12, keys))
    assert message in str(err.value), str(err.value)


def test_dragoni1989_isothermal_regions_at_different_temperatures_are_rejected():
    """Without a temperature field tau_y is evaluated once: fluid regions at two temperatures are an error naming
    the key (with [heat] they are fine: per particle)."""
    keys = {"law": "constant", "nu": 0.01, "yield_law": "bingham", "yield_stress_law": "dragoni1989",
            "dragoni_T_liquidus": T_LIQ}
    sc = yield_channel(0.01, 0.12, keys)
    w = sc["domain"]["hi"][0]
    sc["fluid"] = [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [w, w, 0.06], "temperature": 1300.0},
                   {"type": "box", "lo": [0.0, 0.0, 0.06], "hi": [w, w, 0.12], "temperature": 1350.0}]
    with pytest.raises(SceneError) as err:
        scene_from_dict(sc)
    assert "material.viscosity.yield_stress_law: 'dragoni1989' in a scene without a temperature field" in str(err.value)
    sc["heat"] = {"conduction": "cleary_monaghan1999"}
    scene_from_dict(sc)  # thermal scene: accepted
