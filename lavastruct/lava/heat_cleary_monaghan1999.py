"""SPH heat conduction of Cleary & Monaghan (1999, J. Comput. Phys. 148:227):

    dT_i/dt = 1/(rho c)_i  sum_j V_j  4 k_i k_j / (k_i + k_j)  (T_i - T_j)  F_ij r_ij^2 / (r_ij^2 + eta^2)

(F_ij r_ij = grad_i W_ij, F < 0, so heat flows from hot to cold). The harmonic-mean pair
conductivity 4 k_i k_j / (k_i + k_j) = 2 k_ij keeps the flux continuous across materials
(lava / ground, Cleary & Monaghan's point). It is the Morris et al. (1997) Laplacian of
``sph/kernels.py`` with k in place of mu, so it carries the same lattice renormalisation
(P.visc_scale, P.alpha_f). V_j = m_j / rho_j for fluid, dp^3 for solids; (rho c)_i = rho_i c_p
for fluid, the solid's density x c_p for solid particles. Energy is conserved between particles
of any kinds: the pair terms (rho c)_i V_i dT_i/dt are antisymmetric.

Particle modes: 0 fluid, 1 solid at fixed temperature (its rate is zero but it conducts to
its neighbours), 2 conducting solid. Stability (GPUSPH, Zago et al.): dt <= C4 rho c_p h^2 / k;
the kernel writes min_i (rho c)_i h^2 / k_i to dt_terms[3] (C4 applied by compute_dt).
"""

from __future__ import annotations

import warp as wp

from ..effects import Effect
from ..sph.kernels import FLUID, SphParams, mirror_height, mirror_ratio, wendland_f, wendland_w
from ..sph.neighbours import (Neighbours, ShepardSums, active_any, active_fluid, grid_row, make_neighbour_sum,
                              neighbour_pair, particle_fields)
from ..sph.rows import Rows

#: Effect ``heat.conduction_cleary_monaghan1999`` (step hooks: extension.py HeatExtension, after the mirrored
#: temperature of fixed-temperature solids, kernel heat_wall_temperature).
EFFECT = Effect("heat.conduction_cleary_monaghan1999",
                "Cleary & Monaghan 1999, J. Comput. Phys. 148:227 (harmonic-mean conductivity form)",
                ("x", "rho", "mass", "T"), ("dTdt",), ("heat_wall_temperature", "heat_conduction_cleary_monaghan1999"),
                active=lambda sc: sc.heat.conduction == "cleary_monaghan1999")


MODE_FLUID = wp.constant(0)
MODE_FIXED = wp.constant(1)
MODE_CONDUCTING = wp.constant(2)

ConductionFields = particle_fields("mass", "rho", "T", "k_th")
WallTemperatureFields = particle_fields("T")


@wp.func
def particle_volume(j: int, mass: wp.array(dtype=float), rho: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                    vol_solid: float):
    """V_j [m^3]: m_j / rho_j for fluid, dp^3 for solid particles."""
    if kind[j] == FLUID:
        return mass[j] / rho[j]
    return vol_solid


@wp.func
def conduction_pair(k_i: float, k_j: float, T_i: float, T_j: float, V_j: float, f: float, r2: float, eta2: float):
    """V_j 4 k_i k_j / (k_i + k_j) (T_i - T_j) F r^2 / (r^2 + eta^2)  [W/m^3] (Cleary & Monaghan 1999)."""
    s = k_i + k_j
    if s <= 0.0:
        return 0.0
    return V_j * 4.0 * k_i * k_j / s * (T_i - T_j) * f * r2 / (r2 + eta2)


@wp.struct
class ConductionArgs:
    """Particle i in the conduction pair term: its conductivity and temperature; vol_solid (dp^3, the volume
    of a solid particle)."""

    ki: float
    Ti: float
    vol_solid: float


@wp.func(inline=True)
def conduction_term(P: SphParams, pf: ConductionFields, a: ConductionArgs, acc: float, j: int, rij: wp.vec3, r2: float):
    f = wendland_f(wp.sqrt(r2), P.h, P.alpha_f)
    Vj = particle_volume(j, pf.mass, pf.rho, pf.kind, a.vol_solid)
    return acc + conduction_pair(a.ki, pf.k_th[j], a.Ti, pf.T[j], Vj, f, r2, P.eta2)


_conduction_sum = make_neighbour_sum(conduction_term, active_any)


@wp.kernel
def heat_conduction_cleary_monaghan1999(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3),
                                        rho: wp.array(dtype=float), mass: wp.array(dtype=float),
                                        kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                                        mode: wp.array(dtype=wp.int32), T: wp.array(dtype=float),
                                        k_th: wp.array(dtype=float), rhoc_solid: wp.array(dtype=float),
                                        cp_fluid: float, vol_solid: float, want_dt: int,
                                        dTdt: wp.array(dtype=float), dt_terms: wp.array(dtype=float), rows: Rows):
    """dTdt_i from conduction (overwrites dTdt); dt_terms[3] <- min (rho c) h^2 / k at want_dt."""
    i = grid_row(nb, rows, wp.tid())  # a row launch (sph/rows.py) over the grid's order
    if i < 0:
        return
    mi = mode[i]
    if active[i] == 0 or mi == MODE_FIXED:
        dTdt[i] = 0.0
        return
    ki = k_th[i]
    rhoc = rhoc_solid[i]
    if mi == MODE_FLUID:
        rhoc = rho[i] * cp_fluid
    fields = ConductionFields(x=x, kind=kind, active=active, mass=mass, rho=rho, T=T, k_th=k_th)
    args = ConductionArgs(ki=ki, Ti=T[i], vol_solid=vol_solid)
    acc = _conduction_sum(nb, P, fields, i, x[i], P.support, args, float(0.0))
    dTdt[i] = acc * P.visc_scale / rhoc
    if want_dt != 0 and ki > 0.0:
        wp.atomic_min(dt_terms, 3, rhoc * P.h * P.h / ki)


@wp.func(inline=True)
def wall_temperature_pair(P: SphParams, pf: WallTemperatureFields, nd: wp.vec4, s: ShepardSums, j: int,
                          rij: wp.vec3, r2: float):
    w = wendland_w(wp.sqrt(r2), P.h, P.alpha_d)
    s.sw += w
    s.sf += pf.T[j] * w
    s.sdw += w * mirror_height(wp.vec3(nd[0], nd[1], nd[2]), nd[3], rij)
    return s


_wall_temperature_sums = make_neighbour_sum(wall_temperature_pair, active_fluid, neighbour_pair)


@wp.kernel
def heat_wall_temperature(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32),
                          active: wp.array(dtype=wp.int32), mode: wp.array(dtype=wp.int32),
                          wall_nd: wp.array(dtype=wp.vec4), T_fixed: wp.array(dtype=float),
                          wet: wp.array(dtype=wp.int32), T: wp.array(dtype=float), rows: Rows):
    """Temperature a fixed-temperature solid particle i shows the fluid (Dirichlet T = T_w on the
    solid surface): the fluid temperature mirrored through the surface, as Morris, Fox & Zhu
    (1997, sec. 3) do for the no-slip velocity,
        T_i = T_w - (d_i / d~) (T~ - T_w),  T~ = sum_f T_f W / sum_f W,  d~ = sum_f W d_f / sum_f W,
    d_i the depth of i below the surface and d_f the height of fluid particle f above it (ratio
    capped at 4). Without this, solid particles all at T_w put the effective surface half a
    spacing inside the solid (measured: the half-space profile lags the erf solution by
    dp/2, 18% of T0 - Ts at 2.5 s in tests/test_lava_heat.py). T_i = T_w with no fluid nearby.
    Writes only fixed-solid entries, reads only fluid ones. A dry particle (``wet`` 0: no fluid within
    the support, fluid.mark_wet of the same stage) takes T_w directly, without its neighbour loop."""
    i = grid_row(nb, rows, wp.tid())  # a row launch (sph/rows.py) over the grid's order
    if i < 0:
        return
    if mode[i] != MODE_FIXED:
        return
    if wet[i] == 0:
        T[i] = T_fixed[i]
        return
    nd = wall_nd[i]
    s = _wall_temperature_sums(nb, P, WallTemperatureFields(x=x, kind=kind, active=active, T=T), i, x[i], P.support, nd,
                               ShepardSums())
    sw = s.sw
    Tw = T_fixed[i]
    if sw > 0.0:
        T[i] = Tw - mirror_ratio(nd[3], sw, s.sdw) * (s.sf / sw - Tw)
    else:
        T[i] = Tw
