"""Scene -> initial particles (numpy), on one global lattice x = lo + (i + 1/2) dp.

Fluid regions are filled on the lattice; boundary particles are the lattice points inside
a solid within ``boundary_layers * dp`` of its surface (so a wall on a lattice face has its
first layer dp/2 inside and the fluid's first layer dp/2 outside); every other lattice point
outside the solids is fluid, so a curved or off-lattice surface leaves no empty band. Densities start
hydrostatic (p = rho0 |g| depth, inverted through the Tait equation) so a column starts at
rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from .solids import Solid, box_sdf, load_mesh, mesh_sdf, solid_from_config

FLUID, BOUNDARY = 0, 1


@dataclass
class Particles:
    """Initial particle data. x [m] (N,3), v [m/s] (N,3), rho [kg/m^3] (N,), kind (N,) 0/1,
    v_wall [m/s] (N,3), region (N,) fluid region index or -1-solid index for boundaries,
    wall_nd (N,4): unit surface normal into the fluid and depth below the surface [m] of
    boundary particles (zeros for fluid)."""

    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    kind: np.ndarray
    v_wall: np.ndarray
    region: np.ndarray
    wall_nd: np.ndarray
    n_fluid: int
    c0: float
    B: float
    fluid_height: float
    body_id: np.ndarray | None = None  # (N,) int32: body index of body particles (the last rows), -1 otherwise
    bodies: list | None = None  # build.bodies.BodyInfo of each [[body]], with its particles

    @property
    def n(self) -> int:
        return len(self.x)


def lattice(lo, hi, dp, margin_lo, margin_hi) -> np.ndarray:
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    axes = []
    for k in range(3):
        i0 = -int(math.ceil(margin_lo[k] / dp - 1e-9))
        i1 = int(math.ceil((hi[k] - lo[k] + margin_hi[k]) / dp - 1e-9))
        axes.append(lo[k] + (np.arange(i0, i1) + 0.5) * dp)
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([a.ravel() for a in g], axis=1)


def _elevation_basis(gravity):
    g = np.asarray(gravity, float)
    gn = np.linalg.norm(g)
    if gn == 0:
        return None, 0.0
    return -g / gn, gn


def build_particles(scene) -> Particles:
    s = scene.solver
    dp = s.dp
    d = scene.domain
    lo, hi = np.asarray(d.lo, float), np.asarray(d.hi, float)
    periodic = np.array([a in d.periodic for a in "xyz"])
    layers = s.boundary_layers
    margin = np.where(periodic, 0.0, layers * dp)
    pts = lattice(lo, hi, dp, margin, margin)
    # periodic axes: the lattice must not duplicate the face hi == lo + L
    inside_periodic = np.all(~periodic | ((pts >= lo) & (pts < hi)), axis=1)
    pts = pts[inside_periodic]

    solids: list[Solid] = [solid_from_config(b, f"boundary[{k}]", dp, layers) for k, b in enumerate(scene.boundary)]
    if solids:
        dists = np.stack([sd.sdf(pts) for sd in solids], axis=1)
        dmin = dists.min(axis=1)
        which = dists.argmin(axis=1)
    else:
        dmin = np.full(len(pts), np.inf)
        which = np.zeros(len(pts), int)

    dfl = dmin  # distance that keeps fluid out: static solids and rigid bodies
    bodies = []
    if getattr(scene, "body", None):
        from .bodies import bodies_sdf, make_bodies, sample_bodies

        bodies = make_bodies(scene)
        sample_bodies(bodies, dp, layers)
        dfl = np.minimum(dmin, bodies_sdf(bodies, pts))

    in_domain = np.all((pts >= lo) & (pts <= hi), axis=1)
    fluid_mask = np.zeros(len(pts), bool)
    region = np.full(len(pts), -1, int)
    fvel = np.zeros((len(pts), 3))
    for k, f in enumerate(scene.fluid):
        if f.type == "box":
            m = np.all((pts > np.asarray(f.lo)) & (pts < np.asarray(f.hi)), axis=1)
        else:
            v, fc = load_mesh(f.file, f.scale, f.translate, f"fluid[{k}].file")
            m = mesh_sdf(v, fc, pts) < 0.0
        # every lattice point outside the solids and bodies is fluid (sdf >= 0): on the shared lattice
        # the wall's points are dp away, and no band of the lattice is left empty at a curved or
        # off-lattice surface (keeping sdf >= dp/2 left a void 0.5 dp thick on average there: a fluid
        # column in a curved tube settled into it, and a sphere's Stokes drag came out 1.3x too weak)
        m &= in_domain & (dfl >= 0.0) & ~fluid_mask
        if not m.any():
            raise SceneError(f"fluid[{k}]: the region holds no particle at dp = {dp} m (outside the domain, inside a "
                             f"solid, or smaller than dp)")
        fluid_mask |= m
        region[m] = k
        fvel[m] = f.velocity
    bnd_mask = (dmin < 0.0) & (dmin >= -layers * dp * (1 + 1e-6))

    xf = pts[fluid_mask]
    xb = pts[bnd_mask]
    nf = len(xf)
    rho0 = scene.material.density
    gamma = scene.material.gamma
    up, gmag = _elevation_basis(scene.gravity)
    elev_f = xf @ up if up is not None else np.zeros(nf)
    height = float(elev_f.max() - elev_f.min() + dp) if nf else 0.0
    vmax0 = float(np.linalg.norm(fvel[fluid_mask], axis=1).max()) if nf else 0.0
    c0 = s.c0 if s.c0 > 0 else 10.0 * max(math.sqrt(2 * gmag * height), s.v_expected, vmax0)
    if c0 <= 0:
        raise SceneError("solver.c0: cannot derive a sound speed (no gravity, no initial velocity): set solver.c0 or "
                         "solver.v_expected (m/s)")
    B = c0 * c0 * rho0 / gamma

    rho_f = np.full(nf, rho0)
    reg_f = region[fluid_mask]
    if up is not None:
        for k, f in enumerate(scene.fluid):
            if not f.hydrostatic:
                continue
            m = reg_f == k
            top = elev_f[m].max() + 0.5 * dp
            p = rho0 * gmag * (top - elev_f[m])
            rho_f[m] = rho0 * (p / B + 1.0) ** (1.0 / gamma)
    rho_b = np.full(len(xb), rho0)
    if up is not None and nf and len(xb) and s.boundary_model == "dynamic":
        rho_b = _hydrostatic_boundary(xf, elev_f, xb, up, dp, rho0, gmag, B, gamma, scene)

    x = np.concatenate([xf, xb]).astype(np.float64)
    v = np.concatenate([fvel[fluid_mask], np.zeros((len(xb), 3))])
    vw = np.zeros((len(x), 3))
    if solids:
        wb = which[bnd_mask]
        vw[nf:] = np.stack([solids[k].velocity for k in wb]) if len(wb) else np.zeros((0, 3))
        v[nf:] = vw[nf:]
    kind = np.concatenate([np.zeros(nf, np.int32), np.ones(len(xb), np.int32)])
    wall_nd = np.zeros((len(x), 4))
    if len(xb):
        eps = 0.1 * dp
        grad = np.zeros((len(xb), 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = eps
            grad[:, k] = (_union_sdf(solids, xb + e) - _union_sdf(solids, xb - e)) / (2 * eps)
        nrm = np.linalg.norm(grad, axis=1, keepdims=True)
        wall_nd[nf:, :3] = grad / np.maximum(nrm, 1e-12)
        wall_nd[nf:, 3] = -dmin[bnd_mask]
    reg = np.concatenate([reg_f, -1 - which[bnd_mask]])
    parts = Particles(x=x, v=v, rho=np.concatenate([rho_f, rho_b]), kind=kind, v_wall=vw, region=reg,
                      wall_nd=wall_nd, n_fluid=nf,
                      c0=c0, B=B, fluid_height=height)
    if s.particle_order == "cells":
        order_by_cells(parts, 2.0 * s.h_factor * dp)
    if bodies:
        from .bodies import append_body_particles

        append_body_particles(parts, bodies, xf, elev_f, up, gmag, scene, len(solids))
    return parts


def morton_keys(cells: np.ndarray) -> np.ndarray:
    """Z-order (Morton) keys of integer cell coordinates (M, 3) >= 0, 21 bits an axis interleaved into one
    uint64 (x in bit 0, y in bit 1, z in bit 2 of each triple): cells near in space get near keys."""
    c = np.asarray(cells, np.uint64) & np.uint64(0x1FFFFF)
    key = np.zeros(len(c), np.uint64)
    for bit in range(21):
        for k in range(3):
            key |= ((c[:, k] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + k)
    return key


#: bits of a cell coordinate in the 63-bit Morton key (morton_keys)
MORTON_BITS = 21


def cell_indices(x: np.ndarray, cell: float) -> np.ndarray:
    """int64 (M, 3) cells floor(x / cell) of positions ``x`` [m], as the device computes them (float32 positions
    times the float32 inverse of the width: solve/reorder.py morton_cell_keys)."""
    return np.floor(np.asarray(x, np.float32) * np.float32(1.0 / cell)).astype(np.int64)


def cell_origin(x: np.ndarray, cell: float) -> np.ndarray:
    """The smallest cell (int64 (3,)) of positions ``x`` (M, 3) [m] in cells of width ``cell`` [m]; zeros for no
    position."""
    if len(x) == 0:
        return np.zeros(3, np.int64)
    return cell_indices(x, cell).min(axis=0)


def cell_keys_host(x: np.ndarray, cell: float, origin) -> np.ndarray:
    """Morton keys of the cells of positions ``x`` (M, 3) [m]: floor(x / cell) - origin per axis, clamped to
    [0, 2^21), computed as solve/reorder.py morton_cell_keys does on the device (float32 positions times the
    float32 inverse of the width), so that the build's order and a re-sort during the run use one key and a
    sort of the built order moves nothing."""
    c = cell_indices(x, cell) - np.asarray(origin, np.int64)
    return morton_keys(np.clip(c, 0, (1 << MORTON_BITS) - 1))


def order_by_cells(parts: Particles, cell: float) -> None:
    """Reorder the fluid block [0, n_fluid) and the boundary block [n_fluid, n) of ``parts`` in place, each
    by the Z-order of its particles' cells of width ``cell`` [m] (the support 2h, the hash grid's cell), ties
    in lattice order (a stable sort). The neighbours of a particle then sit in a few runs of nearby indices, so
    the gathers of every pair kernel read fewer cache lines than in the lattice's (x, y, z) order, where the
    neighbours one cell away in x are a whole y-z plane of the lattice apart (shared/notes/gpu-floor.md: the
    memory order of the particles sets the cost of a pass). Only the order changes. A pair sum walks the hash
    grid's cells in the grid's order and, inside a cell, the points in index order (Warp's stable sort by cell);
    the sort here is stable, so while the particles of a cell all come from one starting cell the order of
    every pair sum is the lattice order's, and a run on the CPU is bit-identical to one in lattice order. Once
    particles from different starting cells share a cell, that cell's sums may be added in another order and
    the runs differ at float32 rounding (tests/test_particle_order.py). The fluid's order then drifts as it
    flows; the run sorts it again by the same key every solver.resort_every steps (solve/reorder.py)."""
    if parts.n == 0:
        return
    # cells on the hash grid's own lattice (wp.HashGrid: floor(x / cell width), origin 0), shifted to >= 0: a
    # Z-order leaf is one grid cell, so the threads of a cell (launched in the grid's cell order) read their own
    # particles from one contiguous run; in float32, as the device computes them (cell_keys_host)
    keys = cell_keys_host(parts.x, cell, cell_origin(parts.x, cell))
    nf = parts.n_fluid
    perm = np.concatenate([np.argsort(keys[:nf], kind="stable"), nf + np.argsort(keys[nf:], kind="stable")])
    for name in ("x", "v", "rho", "kind", "v_wall", "region", "wall_nd"):
        setattr(parts, name, getattr(parts, name)[perm])


def neighbour_blocks(parts: Particles, radius: float, block: int = 32) -> float:
    """Mean number of distinct blocks of ``block`` consecutive indices among the neighbours (|x_i - x_j| <
    ``radius`` [m]) of a fluid particle: a proxy for the cache lines a pair kernel's gathers read (a block of
    32 particles is 384 B of float32 positions), which the memory order sets (order_by_cells). Needs scipy (a
    k-d tree), an optional dependency (the test and study extras)."""
    try:
        from scipy.spatial import cKDTree
    except ImportError as e:  # pragma: no cover - scipy is in the test extras
        raise ImportError("neighbour_blocks needs scipy (pip install scipy)") from e
    if parts.n_fluid == 0:
        return 0.0
    pairs = cKDTree(parts.x).query_pairs(radius, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    fluid = i < parts.n_fluid
    distinct = np.unique(i[fluid].astype(np.int64) * (parts.n // block + 1) + j[fluid] // block)
    return len(distinct) / parts.n_fluid


def _union_sdf(solids, pts):
    return np.min(np.stack([sd.sdf(pts) for sd in solids], axis=1), axis=1)


def _hydrostatic_boundary(xf, elev_f, xb, up, dp, rho0, gmag, B, gamma, scene):
    """Dynamic boundary particles under fluid start at the pressure of the fluid column above
    them (column bins of width 2h in the plane normal to gravity); others at rho0."""
    a = np.cross(up, [1.0, 0, 0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(up, [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(up, a)
    w = 2 * scene.solver.h_factor * dp
    kf = np.stack([np.floor(xf @ a / w), np.floor(xf @ b / w)], 1).astype(np.int64)
    kb = np.stack([np.floor(xb @ a / w), np.floor(xb @ b / w)], 1).astype(np.int64)
    keys_f = kf[:, 0] * 1_000_003 + kf[:, 1]
    keys_b = kb[:, 0] * 1_000_003 + kb[:, 1]
    order = np.argsort(keys_f)
    ks = keys_f[order]
    uniq, start = np.unique(ks, return_index=True)
    top = np.maximum.reduceat(elev_f[order], start) + 0.5 * dp
    bottom = np.minimum.reduceat(elev_f[order], start)
    idx = np.searchsorted(uniq, keys_b)
    idx = np.clip(idx, 0, len(uniq) - 1)
    found = uniq[idx] == keys_b
    eb = xb @ up
    under = found & (eb < bottom[idx] + dp)
    p = np.where(under, rho0 * gmag * np.maximum(top[idx] - eb, 0.0), 0.0)
    return rho0 * (p / B + 1.0) ** (1.0 / gamma)


__all__ = ["Particles", "build_particles", "box_sdf", "morton_keys", "cell_keys_host", "cell_origin",
           "neighbour_blocks", "order_by_cells", "MORTON_BITS", "FLUID", "BOUNDARY"]
