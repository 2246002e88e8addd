"""Neighbour iteration of every SPH pair kernel, written once: periodic images, the pair geometry
and its support test, and the periodic wrap / minimum image of positions.

Every pair kernel sums over its neighbours with the loop ``make_neighbour_sum`` makes from the
kernel's pair term: over the periodic images of the point (``periodic_image``), the hash-grid
neighbours j of each image that the kernel's filter takes (``active_fluid``, ``active_any``,
``active_solid``, ``solid`` or its own) and that pass the pair test (``interaction_pair`` or
``neighbour_pair``), acc = term(P, pf, a, acc, j, r_ij, r_ij^2). A kernel writes its pair term, the
particle arrays it reads (``pf``, a struct of ``particle_fields``), what else it reads (``a``), and its
per-particle prologue and epilogue.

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
The neighbour list of a stage (``Neighbours``, solver.neighbour_list): the hash-grid query is made once
per particle and stage (``make_neighbour_list``, ``neighbour_list_solid``) and every sum of the stage
reads the list row of its centre instead of querying again. A row holds, in the query's order, every
candidate j within the list radius (support (1 + 1e-4), at least every sum's radius) of each periodic
image k, coded j * 32 + k; a sum then applies its own filter and pair test to the row as it would to
the query's candidates, so it folds the same pairs in the same order: the result is bit-identical to the
query path (tests/test_neighbour_list.py). A centre without a row (count -1: a dry wall particle, a row
longer than the list's width, a sum whose radius exceeds the list's, a point that is not a particle such
as a probe: i = -1) takes the query path. On the CPU a row is contiguous (row stride = width); on CUDA the
slots are interleaved (slot stride = N) so that neighbouring rows share cache lines.

Before this module the first kind tested ``r2 >= sup2 or r2 == 0`` and the second ``r >= support``
on r = |r_ij|; both are the rule above (the second now tests r^2, identical except where sqrt
rounds r^2 just below (2h)^2 to exactly 2h, where W = 0 to float32 precision).
"""

from __future__ import annotations

import functools
from typing import Any

import warp as wp

from .kernels import FLUID, SphParams
from .rows import Rows, row_of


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


# The particle arrays (N,) of a neighbour sum: x [m] (the pair test), kind and active (the filters), and
# those a pair term reads of its neighbours j: mass [kg], rho [kg/m^3], p [Pa], v [m/s] (whichever velocity
# the term uses: the stage's, a Krylov vector, the fluid's new velocity), v_wall [m/s], mu [Pa s], T [K],
# k_th [W/(m K)].
PARTICLE_FIELDS = {"x": wp.array(dtype=wp.vec3), "kind": wp.array(dtype=wp.int32), "active": wp.array(dtype=wp.int32),
                   "mass": wp.array(dtype=float), "rho": wp.array(dtype=float), "p": wp.array(dtype=float),
                   "v": wp.array(dtype=wp.vec3), "v_wall": wp.array(dtype=wp.vec3), "mu": wp.array(dtype=float),
                   "T": wp.array(dtype=float), "k_th": wp.array(dtype=float)}


@functools.cache
def particle_fields(*names: str):
    """The @wp.struct of the particle arrays a neighbour sum reads: x, kind and active (read by the loop
    and the filters) and the ``names`` of PARTICLE_FIELDS its pair term reads, in that order (a kernel
    builds it with keywords, ``F(x=x, kind=kind, active=active, rho=rho)``). One struct per set of names."""
    fields = {k: PARTICLE_FIELDS[k] for k in ("x", "kind", "active", *names)}
    name = "_".join(("ParticleFields", *names))
    return wp.struct(type(name, (), {"__annotations__": fields, "__module__": __name__, "__qualname__": name,
                                     "__doc__": f"Particle arrays {', '.join(fields)} (neighbours.particle_fields)."}))


@wp.struct
class ShepardSums:
    """Shepard sums over the fluid neighbours f of a point (a wall particle: boundary_state, wall_mirror_assemble,
    heat_wall_temperature; a probe), each kernel summing what it needs: sw = sum w_f, sf = sum a_f w_f of a
    scalar field (p_f, T_f), sv = sum v_f w_f, sdw = sum w_f d_f (d_f: kernels.mirror_height), srw =
    sum rho_f r_if w_f, n = the count; w_f = W_if (V_f W_if for the probes)."""

    sw: float
    sf: float
    sv: wp.vec3
    sdw: float
    srw: wp.vec3
    n: int


@wp.func(inline=True)
def active_fluid(pf: Any, a: Any, j: int):
    """Filter of a sum over the active fluid particles j."""
    return pf.kind[j] == FLUID and pf.active[j] != 0


@wp.func(inline=True)
def active_any(pf: Any, a: Any, j: int):
    """Filter of a sum over every active particle j, fluid and boundary."""
    return pf.active[j] != 0


@wp.func(inline=True)
def active_solid(pf: Any, a: Any, j: int):
    """Filter of a sum over the active boundary (solid) particles j."""
    return pf.active[j] != 0 and pf.kind[j] != FLUID


@wp.func(inline=True)
def solid(pf: Any, a: Any, j: int):
    """Filter of a sum over the boundary (solid) particles j, active or not."""
    return pf.kind[j] != FLUID


#: bits of a list entry that hold the periodic image k (< 27) of the pair: entry = j * 32 + k
IMAGE_CODE = wp.constant(32)


@wp.struct
class Neighbours:
    """The neighbour search of a stage: the hash grid and (on != 0) the list built from it (module docstring).

    grid: wp.HashGrid id, built on the stage's positions; index int32 (N * width,): entry e of row i at
    i * row_stride + e * slot_stride, j * 32 + k; count int32 (N,): the row's length, -1 without a row;
    width: slots per row; radius [m]: the list radius (sums with a radius up to it read the list)."""

    grid: wp.uint64
    index: wp.array(dtype=wp.int32)
    count: wp.array(dtype=wp.int32)
    row_stride: int
    slot_stride: int
    width: int
    radius: float
    on: int


def query_only(grid, device) -> Neighbours:
    """A Neighbours without a list (every sum queries ``grid``): for a pair kernel launched on a grid built
    outside the solvers' stages (tests, diagnostics)."""
    nb = Neighbours()
    nb.grid = grid.id
    nb.index = wp.zeros(1, dtype=wp.int32, device=device)
    nb.count = wp.full(1, -1, dtype=wp.int32, device=device)
    nb.row_stride, nb.slot_stride, nb.width, nb.radius, nb.on = 1, 1, 1, 0.0, 0
    return nb


@wp.func
def grid_row(nb: Neighbours, rows: Rows, t: int):
    """The particle of thread t of a row launch over the hash grid's (cell-sorted) order, or -1 past the part's
    rows (sph/rows.py row_of)."""
    k = row_of(rows, t)
    if k < 0:
        return -1
    return wp.hash_grid_point_id(nb.grid, k)


@wp.func(inline=True)
def list_row(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32), i: int,
             wet: wp.array(dtype=wp.int32), mark: int):
    """Row i of the list: every j within nb.radius of each periodic image of x_i, in the hash grid's order
    (the order of the query path); with mark != 0 also wet[j] = 1 for every boundary j among them (the
    rule of fluid.mark_wet, whose reach is the list radius). Returns the row's length, or -1 when it has
    more than nb.width entries (the centre then takes the query path)."""
    xi = x[i]
    n = int(0)
    base = i * nb.row_stride
    for k in range(P.n_images):
        xq, sh, needed = periodic_image(k, xi, P)
        if not needed:
            continue
        q = wp.hash_grid_query(nb.grid, xq, nb.radius)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            rij, r2, inside = pair_within(xq, x[j], nb.radius)
            if not inside:
                continue
            if mark != 0:
                if kind[j] != FLUID:
                    wet[j] = 1
            if n < nb.width:
                nb.index[base + n * nb.slot_stride] = j * IMAGE_CODE + k
            n += 1
    if n > nb.width:
        n = -1
    return n


@functools.cache
def make_neighbour_list(mark: bool):
    """The list rows of the active fluid particles (kernel "neighbour_list"), with ``mark`` also the wet mask of
    the boundary (fluid.mark_wet's rule, wet zeroed before): the one query of each fluid particle in the stage.
    Rows of inactive fluid particles get count -1; boundary rows are left to ``neighbour_list_solid``."""

    @wp.kernel(module="unique", name="neighbour_list")
    def neighbour_list(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32),
                       active: wp.array(dtype=wp.int32), wet: wp.array(dtype=wp.int32), rows: Rows):
        # a row launch (sph/rows.py) over the grid's order: row i and its count are its own; wet[j] = 1 is the
        # same store from every thread that makes it
        i = grid_row(nb, rows, wp.tid())
        if i < 0:
            return
        if kind[i] != FLUID:
            return
        if active[i] == 0:
            nb.count[i] = -1
            return
        nb.count[i] = list_row(nb, P, x, kind, i, wet, wp.static(1 if mark else 0))

    return neighbour_list


@wp.kernel
def neighbour_list_solid(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32),
                         wet: wp.array(dtype=wp.int32), body_start: int, rows: Rows):
    """The list rows of the boundary particles that sum over neighbours this stage: the wet ones (wet[i] != 0,
    after ``neighbour_list`` marked them; all when the scene does not skip dry ones) and the body particles
    (rows from body_start); the others get count -1 (a kernel that still sums for them queries the grid). A row
    launch (sph/rows.py) over the grid's order."""
    i = grid_row(nb, rows, wp.tid())
    if i < 0:
        return
    if kind[i] == FLUID:
        return
    if wet[i] == 0 and i < body_start:
        nb.count[i] = -1
        return
    nb.count[i] = list_row(nb, P, x, kind, i, wet, 0)


@functools.cache
def make_neighbour_sum(term, accept, pair=interaction_pair):
    """The neighbour loop of a pair kernel (module docstring), a @wp.func

        acc = neighbour_sum(nb, P, pf, i, xi, radius, a, acc)

    over the periodic images x_i + s_k of point xi (particle i, or i = -1 for a point that is no particle) and,
    for each, the neighbours j (list row i of nb, or the hash grid's query) within
    ``radius`` (P.support, or a kernel's own radius) that ``accept(pf, a, j)`` takes and whose pair test
    ``pair(x_i + s_k, pf.x[j], radius)`` holds (``interaction_pair``: 0 < r < radius; ``neighbour_pair``:
    r < radius, r = 0 included; ``pair_within``: r < radius); each such pair folds
    acc = term(P, pf, a, acc, j, r_ij, r_ij^2), r_ij = x_i + s_k - x_j, in the hash grid's order, so the
    float32 sums are those of the loop written out in the kernel. pf: the particle arrays
    (a struct of ``particle_fields``); a: what else the kernel's filter and term read (a @wp.struct of arrays and
    per-particle values, or a single value); acc: the accumulator (scalar, vector, matrix or @wp.struct),
    returned. ``term`` and ``accept`` are @wp.funcs; a term that only writes (mark_wet) returns acc as is.

    The loop, the filters and the pair terms are inlined (``wp.func(inline=True)``): a struct argument
    of a call the compiler keeps is copied at every call (see ``neighbour_pair``). A @wp.struct accumulator
    is kept above 16 bytes (a ``pad`` field where needed): the x86-64 calling convention passes a struct of
    16 bytes or less in registers, 8 bytes at a time, and through those pieces the compiler kept the
    loop-carried sums in memory even with the calls inlined (measured on the CPU: +3% on fluid_rates,
    +2.5% on heat_wall_temperature, +6% on heat_surface_cooling, none with the pad). One function per
    (term, accept, pair)."""

    @wp.func(inline=True)
    def fold(P: SphParams, pf: Any, a: Any, acc: Any, j: int, xq: wp.vec3, radius: float):
        """acc with candidate j of query point xq folded in, if the filter takes it and it passes the pair test."""
        if accept(pf, a, j):
            rij, r2, inside = pair(xq, pf.x[j], radius)
            if inside:
                acc = term(P, pf, a, acc, j, rij, r2)
        return acc

    @wp.func(inline=True)
    def neighbour_sum(nb: Neighbours, P: SphParams, pf: Any, i: int, xi: wp.vec3, radius: float, a: Any, acc: Any):
        c = int(-1)
        if nb.on != 0 and i >= 0 and radius <= nb.radius:
            c = nb.count[i]
        if c >= 0:
            # the list row of centre i (module docstring): the query path's candidates, same order
            base = i * nb.row_stride
            for e in range(c):
                code = nb.index[base + e * nb.slot_stride]
                jn = code / IMAGE_CODE
                xq, sh, needed = periodic_image(code - jn * IMAGE_CODE, xi, P)
                acc = fold(P, pf, a, acc, jn, xq, radius)
        else:
            for k in range(P.n_images):
                xq, sh, needed = periodic_image(k, xi, P)
                if not needed:
                    continue
                q = wp.hash_grid_query(nb.grid, xq, radius)
                j = int(0)
                while wp.hash_grid_query_next(q, j):
                    acc = fold(P, pf, a, acc, j, xq, radius)
        return acc

    return neighbour_sum
