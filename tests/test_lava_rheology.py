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
from lavastruct.lava.yield_papanastasiou1987 import rheology_papanastasiou1987
from lavastruct.model import build
from lavastruct.scene import scene_from_dict
from lavastruct.solve.integrators import make_solver

A, B, C = -5.94, 5500.0, 610.0
RHO = 2350.0
CAP = 46.45 * RHO  # nu_max = 46.45 m^2/s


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
    out = run_pointwise(rheology_papanastasiou1987, gd, K, tau, 1.0, m, 1e30)
    np.testing.assert_allclose(out, ref, rtol=1e-4)
    assert out[0] == pytest.approx(K + tau * m, rel=1e-4)  # finite at rest
    # Herschel-Bulkley n = 0.5, consistency from the temperature law (mu array), cap respected
    n = 0.5
    out = run_pointwise(rheology_papanastasiou1987, gd, 0.0, tau, n, m, 1e30, mu_in=np.full(len(gd), K))
    np.testing.assert_allclose(out, K * gd ** (n - 1) + tau * (1 - np.exp(-m * gd)) / gd, rtol=1e-4)
    out = run_pointwise(rheology_papanastasiou1987, gd, K, tau, 1.0, m, 500.0)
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
    scene = scene_from_dict(sc)
    model, state = build(scene, DEVICE)
    x = state.x.numpy()
    v = np.zeros_like(x)
    v[:, 0] = S * x[:, 2]
    state.v.assign(v.astype(np.float32))
    solver = make_solver(model, state)
    solver._rates(state.x, state.v, state.rho, state.p, 1, 1)
    gd = state.extra["strain_rate"].numpy()[: model.n_fluid]
    z = x[: model.n_fluid, 2]
    inner = (z > 3 * dp) & (z < L - 3 * dp)
    np.testing.assert_allclose(gd[inner], S, rtol=1e-3)
    # T = 1323 K everywhere: mu = VFT(1323) + tau (1 - exp(-m S))/S
    mu = state.mu.numpy()[: model.n_fluid][inner]
    np.testing.assert_allclose(mu, vft(1323.0) + 100.0 * (1 - math.exp(-10.0 * S)) / S, rtol=1e-4)
