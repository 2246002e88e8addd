"""Arrhenius viscosity law mu = mu_ref exp(E_a / R (1/T - 1/T_ref)) (the exponential temperature
dependence of Arrhenius 1889 applied to lava viscosity, e.g. Dragoni 1989, J. Volcanol.
Geotherm. Res. 37:39; Giordano et al. 2008 for its use with melts), R = 8.314462618 J/(mol K),
capped like the VFT law: mu = min(mu_Arrhenius, mu_cap)."""

from __future__ import annotations

import warp as wp

from ..effects import Effect
from ..sph.kernels import FLUID

#: Effect ``rheology.arrhenius`` (step hooks: extension.py TemperatureViscosity).
EFFECT = Effect("rheology.arrhenius", "Arrhenius form, e.g. Dragoni 1989, J. Volcanol. Geotherm. Res. 37:39",
                ("T",), ("mu",), ("rheology_arrhenius",),
                runtime="lavastruct.lava.extension:TemperatureViscosity",
                active=lambda sc: sc.material.viscosity.law == "arrhenius")


R_GAS = 8.314462618  # J/(mol K), CODATA 2018


@wp.func
def arrhenius_viscosity(T: float, mu_ref: float, E_over_R: float, T_ref: float, mu_cap: float):
    """mu = min(mu_ref exp(E/R (1/T - 1/T_ref)), mu_cap) [Pa s]; exponent bounded at 60."""
    if T <= 0.0:
        return mu_cap
    e = wp.min(E_over_R * (1.0 / T - 1.0 / T_ref), 60.0)
    return wp.min(mu_ref * wp.exp(e), mu_cap)


@wp.kernel
def rheology_arrhenius(T: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), mu_ref: float, E_over_R: float,
                       T_ref: float, mu_cap: float, mu: wp.array(dtype=float)):
    """mu_i = Arrhenius(T_i) for fluid particles."""
    i = wp.tid()
    if kind[i] == FLUID:
        mu[i] = arrhenius_viscosity(T[i], mu_ref, E_over_R, T_ref, mu_cap)
