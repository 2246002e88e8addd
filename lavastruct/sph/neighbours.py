"""Neighbour iteration of every SPH pair kernel, written once: periodic images, the pair geometry
and its support test, and the periodic wrap / minimum image of positions.

Every pair kernel loops as

    for k in range(P.n_images):
        xq, sh, needed = periodic_image(k, xi, P)
        if not needed:
            continue
        q = wp.hash_grid_query(grid, xq, P.support)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            (kind / active filter of the kernel)
            rij, r2, inside = interaction_pair(xq, x[j], P.support)   # or neighbour_pair
            if not inside:
                continue

Periodic axes are handled by images, not by a minimum-image distance: the hash grid is not
periodic, so each periodic image x_i + s_k of the query point that lies within one support of
the domain (``image_shift``) is queried separately and r_ij = x_i + s_k - x_j.

The support rule (one rule, two sums):
  * a neighbour j is inside the support iff r_ij^2 < (2h)^2 (compared on r^2, no square root
    before the test; the Wendland C2 kernel and its gradient vanish at q = r/h >= 2 anyway);
  * pair-interaction sums (continuity, pressure, viscosity, diffusion, conduction, strain rate,
    the viscous matrix and body loads: terms built on grad W_ij = F(r) r_ij or the Morris
    Laplacian F r^2 / (r^2 + eta^2)) also exclude r = 0 (``interaction_pair``): the self pair
    i = i carries no such term (grad W_ii = 0, K_ii = 0; Molteni's (x_j - x_i) . grad W / r^2 is
    0/0), must take no slot of the viscous matrix, and is added explicitly where a kernel wants
    the self term (the colour sum of heat_surface_cooling);
  * Shepard sums of kernel values W_ij over *other* particles (boundary_state, wall_mirror_assemble,
    heat_wall_temperature, probes: a wall particle or probe point and its fluid neighbours, so j
    is never the centre itself) keep r = 0 (``neighbour_pair``): a fluid particle that coincides
    with the point has the largest weight W(0), and dropping it would make the interpolant jump.
Before this module the first kind tested ``r2 >= sup2 or r2 == 0`` and the second ``r >= support``
on r = |r_ij|; both are the rule above (the second now tests r^2, identical except where sqrt
rounds r^2 just below (2h)^2 to exactly 2h, where W = 0 to float32 precision).
"""

from __future__ import annotations

import warp as wp

from .kernels import SphParams


@wp.func
def image_shift(k: int, x: wp.vec3, P: SphParams):
    """Translation of periodic image k (of P.n_images) of point x; w = 0 if the image is not needed.

    Image k decodes to offsets (k % 3 - 1, k / 3 % 3 - 1, k / 9 - 1) in units of the domain
    length; an image is needed only along periodic axes and only if it lands within one
    kernel support of the domain.
    """
    if P.n_images == 1:
        return wp.vec4(0.0, 0.0, 0.0, 1.0)
    o = wp.vec3i(k % 3 - 1, (k / 3) % 3 - 1, k / 9 - 1)
    s = wp.vec3(0.0, 0.0, 0.0)
    for d in range(3):
        if o[d] != 0:
            if P.periodic[d] == 0:
                return wp.vec4(0.0, 0.0, 0.0, 0.0)
            length = P.hi[d] - P.lo[d]
            s[d] = float(o[d]) * length
            y = x[d] + s[d]
            if y < P.lo[d] - P.support or y > P.hi[d] + P.support:
                return wp.vec4(0.0, 0.0, 0.0, 0.0)
    return wp.vec4(s[0], s[1], s[2], 1.0)


@wp.func
def periodic_image(k: int, xi: wp.vec3, P: SphParams):
    """(x_i + s_k, s_k, needed): the query point of periodic image k of x_i, its shift [m], and
    whether the image is needed (``image_shift``; always image 0 = x_i without periodic axes)."""
    s4 = image_shift(k, xi, P)
    sh = wp.vec3(s4[0], s4[1], s4[2])
    return xi + sh, sh, s4[3] != 0.0


@wp.func
def pair_within(xq: wp.vec3, xj: wp.vec3, radius: float):
    """(r_ij, r_ij^2, r_ij^2 < radius^2) with r_ij = x_q - x_j [m, m^2, -]."""
    rij = xq - xj
    r2 = wp.dot(rij, rij)
    return rij, r2, r2 < radius * radius


@wp.func
def neighbour_pair(xq: wp.vec3, xj: wp.vec3, support: float):
    """(r_ij, r_ij^2, inside) for a Shepard sum of kernel values: inside = r < support = 2h (r = 0 included).
    Takes P.support, not P: a struct argument is copied at every call of a function the compiler does not
    inline (measured +4% on fluid_rates on the CPU)."""
    return pair_within(xq, xj, support)


@wp.func
def interaction_pair(xq: wp.vec3, xj: wp.vec3, support: float):
    """(r_ij, r_ij^2, inside) for a pair-interaction sum: inside = 0 < r < support = 2h (module docstring)."""
    rij = xq - xj
    r2 = wp.dot(rij, rij)
    return rij, r2, r2 < support * support and r2 != 0.0


@wp.func
def wrap_periodic(x: wp.vec3, P: SphParams):
    """x brought back into [lo, hi) along periodic axes (one period at most: particles move less
    than a domain length per step); other axes unchanged."""
    y = x
    for d in range(3):
        if P.periodic[d] != 0:
            length = P.hi[d] - P.lo[d]
            if y[d] < P.lo[d]:
                y[d] = y[d] + length
            elif y[d] >= P.hi[d]:
                y[d] = y[d] - length
    return y


@wp.func
def minimum_image(d: wp.vec3, P: SphParams):
    """The periodic image of a separation d nearest to zero along periodic axes, d - L round(d / L)."""
    y = d
    for a in range(3):
        if P.periodic[a] != 0:
            length = P.hi[a] - P.lo[a]
            y[a] = y[a] - length * wp.round(y[a] / length)
    return y
