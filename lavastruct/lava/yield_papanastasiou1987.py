"""Yield-stress lava: Bingham / Herschel-Bulkley with the exponential regularisation of
Papanastasiou (1987, J. Rheol. 31:385), as an effective viscosity of the strain-rate norm:

    mu_eff = K gd^(n-1) + tau_y (1 - exp(-m gd)) / gd,   gd = sqrt(2 D:D),  D = (L + L^T)/2

(n = 1: Bingham, K the plastic viscosity; Herschel & Bulkley 1926, Kolloid-Z. 39:291). K is the
viscosity of the temperature law (or the constant one), so the yield term composes with it.
At gd -> 0, mu_eff -> K + tau_y m (finite: the regularised material creeps at rate
~ tau / (tau_y m) below yield). The result is capped by mu_cap. The strain rate D of the
stage is from the SPH velocity gradient L_i = sum_j V_j (v_j - v_i) (x) grad_i W_ij
(Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543, eq. 2.9's difference form; exact for a
constant field), with boundary particles at their no-slip velocity.

tau_y is the constant ``yield_stress`` (tau_law = TAU_CONSTANT) or, with tau_law =
TAU_DRAGONI1989, tau_y(T_i) of each particle's temperature (``yield_stress_dragoni1989.py``).
"""

from __future__ import annotations

import warp as wp

from ..effects import Effect, FieldSpec
from ..sph.kernels import FLUID, SphParams, wendland_f
from ..sph.neighbours import Neighbours, active_any, grid_row, make_neighbour_sum, particle_fields
from ..sph.rows import Rows
from .yield_stress_dragoni1989 import dragoni1989_yield_stress

#: Effect ``rheology.papanastasiou1987`` (step hooks: extension.py YieldViscosity).
EFFECT = Effect("rheology.papanastasiou1987",
                "Papanastasiou 1987, J. Rheol. 31:385 (regularised Bingham / Herschel-Bulkley)",
                ("x", "v", "rho", "mass", "mu"), ("mu",), ("rheology_strain_rate", "rheology_papanastasiou1987"),
                (FieldSpec("strain_rate", "float32", "1/s", "(N,)", "strain-rate norm sqrt(2 D:D)"),),
                runtime="lavastruct.lava.extension:YieldViscosity",
                active=lambda sc: sc.material.viscosity.yield_law != "none")


TAU_CONSTANT = wp.constant(0)  # tau_y the kernel argument
TAU_DRAGONI1989 = wp.constant(1)  # tau_y(T_i), Dragoni (1989)

StrainRateFields = particle_fields("mass", "rho", "v")


@wp.func
def papanastasiou_viscosity(K: float, gd: float, tau_y: float, n: float, m: float, mu_cap: float):
    """mu_eff = min(K gd^(n-1) + tau_y (1 - exp(-m gd))/gd, mu_cap) [Pa s]; gd [1/s]."""
    g = wp.max(gd, 1.0e-12)
    visc = K
    if n != 1.0:
        visc = K * wp.pow(g, n - 1.0)
    x = m * g
    plastic = tau_y * m  # limit of tau_y (1 - exp(-x))/g for x -> 0
    if x > 1.0e-4:
        plastic = tau_y * (1.0 - wp.exp(-x)) / g
    return wp.min(visc + plastic, mu_cap)


@wp.func(inline=True)
def velocity_gradient_pair(P: SphParams, pf: StrainRateFields, vi: wp.vec3, L: wp.mat33, j: int, rij: wp.vec3,
                           r2: float):
    f = wendland_f(wp.sqrt(r2), P.h, P.alpha_f)
    return L + (pf.mass[j] / pf.rho[j]) * wp.outer(pf.v[j] - vi, f * rij)


_velocity_gradient = make_neighbour_sum(velocity_gradient_pair, active_any)


@wp.kernel
def rheology_strain_rate(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                         rho: wp.array(dtype=float), mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                         active: wp.array(dtype=wp.int32), gd: wp.array(dtype=float), rows: Rows):
    """gd_i = sqrt(2 D_i:D_i) from L_i = sum_j (m_j/rho_j) (v_j - v_i) (x) grad_i W_ij [1/s], fluid particles."""
    i = grid_row(nb, rows, wp.tid())  # a row launch (sph/rows.py) over the grid's order
    if i < 0:
        return
    if kind[i] != FLUID or active[i] == 0:
        gd[i] = 0.0
        return
    fields = StrainRateFields(x=x, kind=kind, active=active, mass=mass, rho=rho, v=v)
    L0 = wp.mat33(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    L = _velocity_gradient(nb, P, fields, i, x[i], P.support, v[i], L0)
    D = 0.5 * (L + wp.transpose(L))
    gd[i] = wp.sqrt(2.0 * wp.ddot(D, D))


@wp.kernel
def rheology_papanastasiou1987(gd: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), K_const: float,
                               tau_y: float, n: float, m: float, mu_cap: float, T: wp.array(dtype=float),
                               tau_law: int, tau_b: float, tau_c: float, T_L: float, mu: wp.array(dtype=float)):
    """mu_i = Papanastasiou(K, gd_i, tau); K = K_const if > 0 (constant law) else the mu_i the temperature
    law wrote; tau = tau_y (tau_law TAU_CONSTANT: T is not read and may be None) or
    dragoni1989_yield_stress(T_i, tau_b, tau_c, T_L) (TAU_DRAGONI1989)."""
    i = wp.tid()
    if kind[i] != FLUID:
        return
    K = K_const
    if K <= 0.0:
        K = mu[i]
    tau = tau_y
    if tau_law == TAU_DRAGONI1989:
        tau = dragoni1989_yield_stress(T[i], tau_b, tau_c, T_L)
    mu[i] = papanastasiou_viscosity(K, gd[i], tau, n, m, mu_cap)
