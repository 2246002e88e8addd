"""Vogel-Fulcher-Tammann viscosity (Vogel 1921, Phys. Z. 22:645; Fulcher 1925, J. Am. Ceram. Soc.
8:339; Tammann & Hesse 1926, Z. anorg. allg. Chem. 156:245), base-10 form as used for silicate
melts (e.g. Giordano, Russell & Dingwell 2008, Earth Planet. Sci. Lett. 271:123, eq. 1):

    log10(mu) = A + B / (T - C),   mu [Pa s], T [K]

GPUSPH lava test (Zago et al., poster "Semi-implicit 3D SPH on GPU for lava flows"): A = -5.94,
B = 5500 K, C = 610 K; at T0 = 1323 K, mu = 59.4 Pa s, nu = mu / 2350 = 0.0253 m^2/s. The
source prints mu = 10 exp(A + B/(T - C)); both give nu(T0) ~ 0.025 m^2/s, but only the base-10
form reaches the 1e4 m^2/s range the source discusses (shared/notes/references.md).

The viscosity is capped, mu = min(mu_VFT, mu_cap) (the source's nu_max x rho0), which keeps it
continuous at the cap; at or below T = C (divergence) it is the cap. The exponent is bounded
at 30 so float32 never overflows.
"""

from __future__ import annotations

import warp as wp

from ..effects import Effect
from ..sph.kernels import FLUID

#: Effect ``rheology.vft`` (step hooks: extension.py TemperatureViscosity).
EFFECT = Effect("rheology.vft", "Vogel 1921, Fulcher 1925, Tammann & Hesse 1926; GPUSPH lava test (Zago et al.)",
                ("T",), ("mu",), ("rheology_vft",), runtime="lavastruct.lava.extension:TemperatureViscosity",
                active=lambda sc: sc.material.viscosity.law == "vft")


@wp.func
def vft_viscosity(T: float, A: float, B: float, C: float, mu_cap: float):
    """mu = min(10^(A + B/(T - C)), mu_cap) [Pa s]; mu_cap for T <= C."""
    d = T - C
    if d <= 0.0:
        return mu_cap
    e = wp.min(A + B / d, 30.0)
    return wp.min(wp.pow(10.0, e), mu_cap)


@wp.kernel
def rheology_vft(T: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), A: float, B: float, C: float,
                 mu_cap: float, mu: wp.array(dtype=float)):
    """mu_i = VFT(T_i) for fluid particles (boundary entries are not read by the viscous terms)."""
    i = wp.tid()
    if kind[i] == FLUID:
        mu[i] = vft_viscosity(T[i], A, B, C, mu_cap)
