"""Kernels of the two-level (aggregation) preconditioner of the implicit viscous solves (solve/coarse.py).

The fluid unknowns are grouped into aggregates (cells of side H, solve/coarse.py); P (N_f x n_c) is the
piecewise-constant prolongation (P_iI = 1 when row i is in aggregate I; the kernels call aggregates ci, cj),
A_c = P^T A P the Galerkin coarse operator, D_c = P^T D P the aggregates' sums of the Jacobi diagonal
(coarse_diag, every solve), and the preconditioner

    M^-1 r = D^-1 r + P (A_c^-1 - D_c^-1) P^T r

the coarse space of Nicolaides 1987 (SIAM J. Numer. Anal. 24:355, "Deflation of conjugate gradients with
applications to boundary value problems": piecewise constant on subdomains) added to Jacobi. With A_c^-1
alone this is the additive two-level Schwarz preconditioner with one-row local solves (Toselli & Widlund
2005, "Domain Decomposition Methods - Algorithms and Theory", Springer, ch. 2); it corrects the smooth error
twice where A is close to its mass (little viscosity: D^-1 already inverts it), which doubled the
iterations of lava_drop. The multiplicative form D^-1 + P A_c^-1 P^T (I - A D^-1) does not, at one more
product an application; - D_c^-1 is that form with A D^-1 replaced by its value on the coarse space,
P^T A D^-1 P = A_c D_c^-1 where D is constant on each aggregate (so the coarse part vanishes for A = M and
is A_c^-1 where theta dt nu / h^2 is large), at no cost in the loop. With D_c from the same D as the D^-1
part, M^-1 is symmetric positive definite for any symmetric positive definite A_c (per aggregate,
(sum_i x_i)^2 <= (sum_i x_i^2 / d_i)(sum_i d_i), so D^-1 - P D_c^-1 P^T is semi-definite and P^T x != 0 on its
null space), so CG stays valid when A_c^-1 is that of an earlier refresh. A_c^-1 is dense, of the coarse size
n_c (at most solver.linear.coarse_max), inverted on the host when the coarse operator is refreshed; D_c is
summed on the device from the solve's own D at every solve.

The coarse vectors rc, yc and dc are two-dimensional (nc_max, 1), as the inverse is (nc_max, nc_max): no coarse
array can be taken for a per-particle one, whatever the particle count (solve/reorder.py permutes the 1-D arrays
of N rows).

Units: the Krylov vectors are velocities [m/s] times masses [kg] (the residual of m (I - theta dt V) u = m b);
A [kg], A_c^-1 [1/kg]. The coarse vectors are vec3 (one per velocity component, as the fine ones).
"""

from __future__ import annotations

import warp as wp

from .kernels import FLUID
from .rows import Rows, row_of
from .viscous_implicit import Q_RZ, bicg_alpha_fused, bicg_p_row, bicg_s_row, cw, ell_row_stride, is_unknown, v3


@wp.kernel
def coarse_mirror_index(wet_rows: wp.array(dtype=wp.int32), n_wet: wp.array(dtype=wp.int32), n_fluid: int,
                 mirror_of: wp.array(dtype=wp.int32)):
    """mirror_of[b - n_fluid] = t for the wet wall particle b = wet_rows[t] (t < n_wet); mirror_of is -1 first."""
    t = wp.tid()
    if t < n_wet[0]:
        mirror_of[wet_rows[t] - n_fluid] = t


@wp.kernel
def coarse_assemble(agg: wp.array(dtype=wp.int32), cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=float),
                    count: wp.array(dtype=wp.int32), k_max: int, wcols: wp.array(dtype=wp.int32),
                    wvals: wp.array(dtype=float), wcount: wp.array(dtype=wp.int32), k_wall: int, ss: int,
                    mirror_of: wp.array(dtype=wp.int32), bcols: wp.array(dtype=wp.int32),
                    bvals: wp.array(dtype=float), bcount: wp.array(dtype=wp.int32), k_b: int, ss_b: int,
                    n_fluid: int, wall_diag: wp.array(dtype=float), mass: wp.array(dtype=float),
                    kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                    ac: wp.array2d(dtype=wp.float64)):
    """ac[ci, cj] += sum over rows i of aggregate ci and their entries of column j in aggregate cj of
    A_ij, A the operator apply_assembled applies (sph/viscous_implicit.py):
    A_ii = m_i (1 + wall_diag_i + sum_e vals_e), A_ij = -m_i vals_e (fluid neighbour j), and through the
    implicit wall mirror A_if += m_i wvals_ib bvals_bf (wall particle b, fluid f of its mirror row).
    A launch over the fluid rows, once per refresh (float64 atomics)."""
    i = wp.tid()
    if not is_unknown(i, kind, active):
        return
    ci = agg[i]
    if ci < 0:
        return
    mi = wp.float64(mass[i])
    base = i * ell_row_stride(k_max, ss)
    diag = wp.float64(1.0) + wp.float64(wall_diag[i])
    for e in range(count[i]):
        k = base + e * ss
        v = wp.float64(vals[k])
        diag += v
        cj = agg[cols[k]]
        if cj >= 0:
            wp.atomic_add(ac, ci, cj, -mi * v)
    wp.atomic_add(ac, ci, ci, mi * diag)
    if k_wall > 0:
        wb = i * ell_row_stride(k_wall, ss)
        for n in range(wcount[i]):
            b = wcols[wb + n * ss]
            c = mi * wp.float64(wvals[wb + n * ss])
            t = mirror_of[b - n_fluid]
            if t >= 0:
                tb = t * ell_row_stride(k_b, ss_b)
                for e in range(bcount[t]):
                    f = bcols[tb + e * ss_b]
                    cj = agg[f]
                    if cj >= 0 and kind[f] == FLUID:
                        wp.atomic_add(ac, ci, cj, c * wp.float64(bvals[tb + e * ss_b]))


@wp.kernel
def coarse_diag(agg: wp.array(dtype=wp.int32), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                dinv: wp.array(dtype=float), dc: wp.array2d(dtype=float)):
    """dc = P^T D 1 [kg], the sums of the Jacobi diagonal D = 1 / dinv over the aggregates, for the solve whose
    rows were just assembled (dc zero on entry). One launch over the fluid rows, not split (float atomics)."""
    i = wp.tid()
    ci = agg[i]
    if ci >= 0 and is_unknown(i, kind, active):
        if dinv[i] > 0.0:
            wp.atomic_add(dc, ci, 0, 1.0 / dinv[i])


@wp.kernel
def coarse_restrict(agg: wp.array(dtype=wp.int32), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                    v: wp.array(dtype=wp.vec3), yc: wp.array2d(dtype=wp.vec3), rc: wp.array2d(dtype=wp.vec3)):
    """rc = P^T v over the unknown rows (rc zero on entry: coarse_prolong leaves it so); yc zeroed for
    coarse_product (its last reader, coarse_prolong, has run). One launch over the fluid rows, not split over
    CPU threads (the adds of different rows meet in one aggregate)."""
    i = wp.tid()
    restrict_row(i, v[i], agg, kind, active, yc, rc)


@wp.func
def restrict_row(i: int, vi: wp.vec3, agg: wp.array(dtype=wp.int32), kind: wp.array(dtype=wp.int32),
                 active: wp.array(dtype=wp.int32), yc: wp.array2d(dtype=wp.vec3), rc: wp.array2d(dtype=wp.vec3)):
    """coarse_restrict's work for row i whose vector entry is vi."""
    if i < yc.shape[0]:
        yc[i, 0] = wp.vec3(0.0, 0.0, 0.0)
    ci = agg[i]
    if ci >= 0 and is_unknown(i, kind, active):
        wp.atomic_add(rc, ci, 0, vi)


@wp.kernel
def bicg_p_restrict(sc: wp.array(dtype=wp.vec3d), r: wp.array(dtype=wp.vec3), vv: wp.array(dtype=wp.vec3),
                    dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                    agg: wp.array(dtype=wp.int32), p: wp.array(dtype=wp.vec3), phat: wp.array(dtype=wp.vec3),
                    yc: wp.array2d(dtype=wp.vec3), rc: wp.array2d(dtype=wp.vec3)):
    """The fused BiCGSTAB's (CUDA) bicg_p and coarse_restrict of p in one launch: p = r + beta (p - omega v),
    phat = D^-1 p, rc = P^T p (sph/viscous_implicit.py bicg_p; yc zeroed). One launch over the fluid rows, not
    split over CPU threads (atomic adds)."""
    i = wp.tid()
    restrict_row(i, bicg_p_row(i, sc, r, vv, dinv, kind, active, p, phat), agg, kind, active, yc, rc)


@wp.kernel
def bicg_s_restrict(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d), r: wp.array(dtype=wp.vec3),
                    vv: wp.array(dtype=wp.vec3), dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                    active: wp.array(dtype=wp.int32), agg: wp.array(dtype=wp.int32), s_: wp.array(dtype=wp.vec3),
                    shat: wp.array(dtype=wp.vec3), yc: wp.array2d(dtype=wp.vec3), rc: wp.array2d(dtype=wp.vec3)):
    """bicg_s_fused (alpha from acc's slots, kept in sc[2] by thread 0; s = r - alpha v, shat = D^-1 s) and
    coarse_restrict of s in one launch (CUDA's fused BiCGSTAB)."""
    i = wp.tid()
    bicg_s_row(i, v3(bicg_alpha_fused(i, acc, sc)), r, vv, dinv, kind, active, s_, shat)
    restrict_row(i, s_[i], agg, kind, active, yc, rc)


@wp.kernel
def coarse_product(ainv: wp.array2d(dtype=float), dc: wp.array2d(dtype=float), nc: wp.array(dtype=wp.int32),
                   nc_max: int, chunk: int, rc: wp.array2d(dtype=wp.vec3), yc: wp.array2d(dtype=wp.vec3),
                   rows: Rows):
    """yc += (A_c^-1 - D_c^-1) rc: thread t takes coarse row ci = t % nc_max over the columns [c chunk,
    (c + 1) chunk), c = t / nc_max (the thread of the first chunk also takes - rc / dc); ainv[cj, ci] holds
    entry (ci, cj) of A_c^-1 (column-major: the threads of a warp, consecutive rows, read consecutive
    entries). Rows and columns from nc[0] on are zero padding and are skipped. A row launch (sph/rows.py)
    over nc_max x (nc_max / chunk) threads (CPU: chunk = nc_max, one thread a row)."""
    t = row_of(rows, wp.tid())
    if t < 0:
        return
    ci = t % nc_max
    c = t / nc_max
    n = nc[0]
    if ci >= n:
        return
    j0 = c * chunk
    j1 = wp.min(j0 + chunk, n)
    if j0 >= j1:
        return
    s = wp.vec3(0.0, 0.0, 0.0)
    for cj in range(j0, j1):
        s += ainv[cj, ci] * rc[cj, 0]
    if c == 0 and dc[ci, 0] > 0.0:
        s -= rc[ci, 0] / dc[ci, 0]
    wp.atomic_add(yc, ci, 0, s)


@wp.kernel
def coarse_prolong(agg: wp.array(dtype=wp.int32), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                   yc: wp.array2d(dtype=wp.vec3), with_rz: int, rc: wp.array2d(dtype=wp.vec3),
                   z: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d), rows: Rows):
    """z += P yc on the unknown rows (z holds D^-1 v on entry: the Jacobi part; a row that stopped being an
    unknown since the refresh keeps its zero); rc zeroed for the next restriction (no kernel reads it after
    coarse_product). with_rz != 0 (CG): adds (P^T v) . ((A_c^-1 - D_c^-1) P^T v), the coarse part of
    v . M^-1 v, to the r.z slots (thread i takes coarse entry i, whose slot i % 64 its part owns). A row launch
    (sph/rows.py) over the fluid rows."""
    i = row_of(rows, wp.tid())
    if i < 0:
        return
    if i < rc.shape[0]:
        if with_rz != 0:
            wp.atomic_add(acc, Q_RZ, i % 64, cw(rc[i, 0], yc[i, 0]))
        rc[i, 0] = wp.vec3(0.0, 0.0, 0.0)
    ci = agg[i]
    if ci >= 0 and is_unknown(i, kind, active):
        z[i] = z[i] + yc[ci, 0]
