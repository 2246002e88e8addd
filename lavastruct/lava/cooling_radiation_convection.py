"""Cooling of the free surface to air: radiation (Stefan-Boltzmann, grey body of emissivity eps)
plus convection (Newton's law, coefficient h_c):

    q_i = eps sigma (T_i^4 - T_air^4) + h_c (T_i - T_air)   [W/m^2]
    dT_i/dt -= q_i A_i / (m_i c_p)

Free-surface detection and area. The colour (Shepard) sum c_i = sum_j V_j W_ij over every
neighbour, fluid and solid (so a particle on the ground is not exposed), is below its full
lattice value inside one kernel support of a free surface only. A particle is free surface
if c_i < surface_threshold * c_full; at h = 1.3 dp and the default 0.99 this flags exactly the
first particle layer of a flat lattice surface (c = 0.789 c_full there, 0.9965 c_full one layer
deeper) and, on a curved (staircase) surface, the second-layer particles that carry part of
the colour gradient (0.95 misses them: a sphere of radius 6 dp then gets 10% too little area,
0.99 gives -5%, radius 10 dp -0.2%). An interior particle has c = c_full up to the particle
disorder; one flagged by a disorder of more than 1% adds an area proportional to its small
|grad c|. Cost: one neighbour pass per stage, no extra storage.
Solid scan: a colour deficit can also face a solid, where the particles of a dynamic-boundary
wall leave a gap that lowers the kernel sum (to 0.86 c_full measured next to the floor). A
candidate is therefore kept only if no solid particle lies in the ball of radius h centred at
x_i + h n (n = -grad c / |grad c|, the scan region of Marrone et al. 2010, J. Comput. Phys.
229:3652, restricted to solid neighbours so the fluid second layer of a curved surface stays
flagged): one more neighbour pass, for candidates only. Measured in tests/test_lava_flows.py
(cooled collapsing column, 384 particles): the colour test alone flagged 54 of the 138 particles
deeper than 2h within 2 dp of a wall; with the scan, no particle farther than 2h from every hole
larger than the lattice's (0.75 dp) is flagged. Particles next to the cavities of 0.75-1 dp
that the disordered flow opens are flagged (12 of them there, 0.29 dp^2 of area each against
about 1 dp^2 for a surface particle): they do face a void.
Its area is A_i = V_i |grad c_i| / s_lat: |grad c| integrated across an interface is the area
per unit volume (continuum surface force, Brackbill, Kothe & Zemach 1992, J. Comput. Phys.
100:335), and s_lat = dp sum_layers |grad c| over the flagged layers of a flat lattice
surface (0.4724 at h = 1.3 dp with the renormalised gradient) makes it exact there
(``surface_lattice_constants``).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..effects import Effect, FieldSpec
from ..sph.kernels import FLUID, SphParams, wendland_f, wendland_w
from ..sph.neighbours import (Neighbours, active_any, active_solid, grid_row, make_neighbour_sum, pair_within,
                              particle_fields)
from ..sph.rows import Rows
from .heat_cleary_monaghan1999 import particle_volume

#: Effect ``heat.cooling_radiation_convection`` (step hooks: extension.py HeatExtension).
EFFECT = Effect("heat.cooling_radiation_convection",
                "Stefan-Boltzmann radiation + Newton convection; surface area from the colour gradient (Brackbill, "
                "Kothe & Zemach 1992, J. Comput. Phys. 100:335)",
                ("x", "rho", "mass", "T"), ("dTdt",), ("heat_surface_cooling",),
                (FieldSpec("surface_area", "float32", "m^2", "(N,)", "free-surface area of the particle (0 inside)"),),
                active=lambda sc: sc.heat.cooling == "radiation_convection")


SIGMA_SB = 5.670374419e-8  # W/(m^2 K^4), CODATA 2018
_SIGMA_SB = wp.constant(SIGMA_SB)  # the same, for the kernel

ColourFields = particle_fields("mass", "rho")


def surface_lattice_constants(h_factor: float, grad_scale: float, threshold: float) -> tuple[float, float]:
    """(c_full, s_lat) on the cubic lattice of spacing 1 at h = h_factor: the full colour sum
    sum_j W_ij (incl. self) and, for a flat free surface z = 0 over z < 0, sum over the layers
    flagged as surface (c < threshold c_full) of |grad c| (gradient renormalised by grad_scale)."""
    h = h_factor
    a = 21.0 / (16.0 * math.pi * h**3)
    n = int(math.ceil(2 * h)) + 1
    g = np.arange(-n, n + 1, dtype=float)
    X, Y = np.meshgrid(g, g, indexing="ij")
    X, Y = X.ravel(), Y.ravel()

    def sums(zi, zs):
        c = 0.0
        gz = 0.0
        for zj in zs:
            dz = zi - zj
            r = np.sqrt(X**2 + Y**2 + dz**2)
            q = r / h
            m = q < 2.0
            c += float(np.sum(a * (1 - q[m] / 2) ** 4 * (2 * q[m] + 1)))
            gz += float(np.sum(-5.0 * a * grad_scale * (1 - q[m] / 2) ** 3 / h**2 * dz))
        return c, abs(gz)

    depth = int(math.ceil(2 * h)) + 2
    full = np.arange(-2 * depth, 2 * depth + 1) + 0.5
    c_full, _ = sums(0.5, full)
    s_lat = 0.0
    below = -(np.arange(0, 3 * depth) + 0.5)
    for layer in range(depth):
        c, gz = sums(below[layer], below)
        if c < threshold * c_full:
            s_lat += gz
    return c_full, s_lat


@wp.func(inline=True)
def found(P: SphParams, pf: ColourFields, a: int, acc: int, j: int, rij: wp.vec3, r2: float):
    """Pair term of the solid scan: 1 once a solid lies in the ball."""
    return 1


_solid_scan = make_neighbour_sum(found, active_solid, pair_within)


@wp.func
def solid_ahead(nb: Neighbours, P: SphParams, pf: ColourFields, xi: wp.vec3, n: wp.vec3, offset: float,
                radius: float):
    """1 if a boundary (solid) particle lies in the ball of radius h centred at x_i + h n, n the
    outward unit normal -grad c / |grad c|: the kernel-sum deficit then faces a solid, not air
    (a scan region in the spirit of Marrone et al. 2010, J. Comput. Phys. 229:3652, restricted
    to solid neighbours so that the fluid second layer of a curved surface stays flagged).
    The scan queries the periodic images of the ball's centre within its radius."""
    return _solid_scan(nb, P, pf, -1, xi + offset * n, radius, 0, int(0))


@wp.struct
class ColourSums:
    """The colour sum c_i = sum_j V_j W_ij (self term included) and its gradient sum_j V_j grad W_ij."""

    c: float
    grad: wp.vec3
    pad: wp.vec2  # unused: keeps the struct above 16 bytes (neighbours.make_neighbour_sum)


@wp.func(inline=True)
def colour_pair(P: SphParams, pf: ColourFields, vol_solid: float, s: ColourSums, j: int, rij: wp.vec3, r2: float):
    r = wp.sqrt(r2)
    Vj = particle_volume(j, pf.mass, pf.rho, pf.kind, vol_solid)
    s.c += Vj * wendland_w(r, P.h, P.alpha_d)
    s.grad += Vj * wendland_f(r, P.h, P.alpha_f) * rij
    return s


_colour_sums = make_neighbour_sum(colour_pair, active_any)


@wp.kernel
def heat_surface_cooling(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float),
                         mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                         active: wp.array(dtype=wp.int32), T: wp.array(dtype=float), cp_fluid: float,
                         vol_solid: float, c_cut: float, inv_s_lat: float, emissivity: float, h_c: float,
                         T_air: float, accumulate: int, area: wp.array(dtype=float), dTdt: wp.array(dtype=float),
                         rows: Rows):
    """Free-surface flag and area A_i (written to ``area``), and dTdt_i -= q_i A_i / (m_i c_p)
    (added to the conduction rate when accumulate, else written)."""
    i = grid_row(nb, rows, wp.tid())  # a row launch (sph/rows.py) over the grid's order
    if i < 0:
        return
    if kind[i] != FLUID or active[i] == 0:
        area[i] = 0.0
        if accumulate == 0:
            dTdt[i] = 0.0
        return
    xi = x[i]
    Vi = mass[i] / rho[i]
    fields = ColourFields(x=x, kind=kind, active=active, mass=mass, rho=rho)
    s = ColourSums()
    s.c = Vi * wendland_w(0.0, P.h, P.alpha_d)
    s = _colour_sums(nb, P, fields, i, xi, P.support, vol_solid, s)
    A = float(0.0)
    grad = s.grad
    gl = wp.length(grad)
    if s.c < c_cut and gl > 0.0:
        if solid_ahead(nb, P, fields, xi, -grad / gl, P.h, P.h) == 0:
            A = Vi * gl * inv_s_lat
    area[i] = A
    Ti = T[i]
    T2 = Ti * Ti
    Ta2 = T_air * T_air
    qs = emissivity * _SIGMA_SB * (T2 * T2 - Ta2 * Ta2) + h_c * (Ti - T_air)
    rate = -qs * A / (mass[i] * cp_fluid)
    if accumulate != 0:
        dTdt[i] = dTdt[i] + rate
    else:
        dTdt[i] = rate
