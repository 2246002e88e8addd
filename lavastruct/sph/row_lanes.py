"""The assembled products with several threads a row (CUDA: solver.linear.row_lanes; solve/linear.py).

One thread a row leaves a GPU mostly idle at tens of thousands of fluid rows: each thread walks its ~70
entries as a chain of dependent loads (the column, then the column's velocity), so the product runs at the
memory latency, not at its bandwidth. With ``lanes`` threads a row (one block of ``lanes`` threads a row, the
row's slots contiguous: slot stride 1), lane l takes entries l, l + lanes, ... and the block adds the lanes'
partial sums (wp.tile_sum). The arithmetic is that of viscous_implicit.apply_assembled and wall_mirror_apply in
another order of float32 addition (tests/test_row_lanes.py). A module of its own: a kernel launched with a block
size compiles its module for that size, and these are the only kernels launched so.

Units and shapes as in viscous_implicit: u, y vec3 (N,) [m/s] and [kg m/s]; vals float32 [kg/kg = -]
(the rows' coefficients), cols int32 (columns), acc vec3d (N_Q, N_SLOTS) the Krylov reductions.
"""

from __future__ import annotations

import warp as wp

from .viscous_implicit import accumulate_apply, is_unknown


@wp.func
def ell_lane_sum(vals: wp.array(dtype=float), cols: wp.array(dtype=wp.int32), u: wp.array(dtype=wp.vec3),
                 ui: wp.vec3, base: int, lane: int, lanes: int, c: int):
    """sum_e vals[base + e] (ui - u[cols[base + e]]) over the entries e = lane, lane + lanes, ... < c of a
    row-contiguous ELL row (slot stride 1) at ``base``, two at a time (two loads in flight)."""
    s0 = wp.vec3(0.0, 0.0, 0.0)
    s1 = wp.vec3(0.0, 0.0, 0.0)
    e = lane
    while e + lanes < c:
        s0 += vals[base + e] * (ui - u[cols[base + e]])
        s1 += vals[base + e + lanes] * (ui - u[cols[base + e + lanes]])
        e += 2 * lanes
    if e < c:
        s0 += vals[base + e] * (ui - u[cols[base + e]])
    return s0 + s1


@wp.kernel
def apply_assembled_lanes(cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=float),
                          count: wp.array(dtype=wp.int32), k_max: int, wcols: wp.array(dtype=wp.int32),
                          wvals: wp.array(dtype=float), wcount: wp.array(dtype=wp.int32), k_wall: int,
                          sb: wp.array(dtype=wp.vec3), wall_diag: wp.array(dtype=float), mass: wp.array(dtype=float),
                          kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                          u: wp.array(dtype=wp.vec3), w: wp.array(dtype=wp.vec3), y: wp.array(dtype=wp.vec3),
                          acc: wp.array2d(dtype=wp.vec3d), lanes: int):
    """apply_assembled with ``lanes`` threads a row (rows slot-contiguous, ss = 1): launched over n_rows x lanes
    threads in blocks of ``lanes`` (block_dim = lanes: one row a block, so every branch before the block's sum is
    taken by the whole block); lane 0 writes y_i and accumulates w . y and y . y."""
    t = wp.tid()
    i = t / lanes
    lane = t - i * lanes
    if not is_unknown(i, kind, active):
        if lane == 0:
            y[i] = wp.vec3(0.0, 0.0, 0.0)
        return
    ui = u[i]
    s = ell_lane_sum(vals, cols, u, ui, i * k_max, lane, lanes, count[i])
    if k_wall > 0:
        wb = i * k_wall
        e = lane
        nw = wcount[i]
        while e < nw:
            s += wvals[wb + e] * sb[wcols[wb + e]]
            e += lanes
    tot = wp.tile_sum(wp.tile(s, preserve_type=True))
    if lane == 0:
        yi = mass[i] * (ui * (1.0 + wall_diag[i]) + tot[0])
        y[i] = yi
        accumulate_apply(acc, i, w[i], yi)


@wp.kernel
def wall_mirror_apply_lanes(wet_rows: wp.array(dtype=wp.int32), n_wet: wp.array(dtype=wp.int32),
                            bcols: wp.array(dtype=wp.int32), bvals: wp.array(dtype=float),
                            bcount: wp.array(dtype=wp.int32), k_b: int, u: wp.array(dtype=wp.vec3),
                            sb: wp.array(dtype=wp.vec3), lanes: int):
    """wall_mirror_apply with ``lanes`` threads a mirror row (slot stride 1), in blocks of ``lanes``."""
    t = wp.tid()
    r = t / lanes
    if r >= n_wet[0]:
        return
    lane = t - r * lanes
    s = ell_lane_sum(bvals, bcols, u, wp.vec3(0.0, 0.0, 0.0), r * k_b, lane, lanes, bcount[r])
    tot = wp.tile_sum(wp.tile(s, preserve_type=True))
    if lane == 0:
        sb[wet_rows[r]] = -tot[0]
