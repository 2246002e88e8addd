"""The implicit viscous operator of the semi-implicit scheme (Zago et al. 2018).

Each velocity component u solves (I - theta dt V) u = b, with V the Morris operator
(V u)_i = -sum_j K_ij (u_i - u_j), K_ij from :func:`morris_coefficient`. Scaled by the
particle mass, m_i K_ij is symmetric in i and j, so for the fluid unknowns

  y_i = m_i [ u_i + theta dt sum_{j fluid} K_ij (u_i - u_j) + theta dt sum_{j wall} K_ij u_i ]

is symmetric positive definite (diagonally dominant); wall neighbours, whose velocity is
known, go to the diagonal and to the right-hand side m_i [ b_i + theta dt sum_{j wall} K_ij u_j ].
The form u_i + sum c_ij (u_i - u_j) keeps float32 accuracy (not D u - sum c_ij u_j).

The three components share the matrix, so one product applies it to a vec3 per particle.

Arrays: cols int32 (N*K,) neighbour index; vals float32 (N*K,) theta dt K_ij [-];
count int32 (N,); wall_diag float32 (N,) theta dt sum_wall K_ij [-]; wall_rhs vec3 (N,)
theta dt sum_wall K_ij u_j [m/s]; dinv float32 (N,) Jacobi preconditioner [1/kg];
acc vec3d (4, S) partial sums of the CG reductions (S slots, fewer atomic collisions).
"""

from __future__ import annotations

import warp as wp

from .kernels import FLUID, SphParams, mirror_height, mirror_ratio, morris_coefficient, pair_viscosity, wendland_f, \
    wendland_w
from .neighbours import (Neighbours, ShepardSums, active_any, active_fluid, grid_row,
                         make_neighbour_sum, neighbour_pair, particle_fields)
from .rows import Rows, row_of

N_SLOTS = 64
Q_PAP = wp.constant(0)
Q_RZ = wp.constant(1)
Q_RR = wp.constant(2)
Q_BB = wp.constant(3)
Q_YY = wp.constant(4)
Q_RHR = wp.constant(5)
N_Q = 6

ViscousFields = particle_fields("mass", "rho", "v", "mu")
WallMirrorFields = particle_fields()


@wp.func
def is_unknown(i: int, kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32)):
    return kind[i] == FLUID and active[i] != 0


@wp.func
def ell_row_stride(width: int, ss: int):
    """Index step from one ELL row to the next: ``width`` in the row-contiguous layout (slot stride ss = 1,
    the CPU's: a thread reads its row in order), 1 in the interleaved one (ss = N rows, CUDA's: the threads
    of a warp, consecutive rows, read one slot of their rows from one contiguous run). Entry e of row r
    is at r * ell_row_stride(width, ss) + e * ss in either."""
    if ss == 1:
        return width
    return 1


@wp.func(inline=True)
def row_append(cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=float), overflow: wp.array(dtype=wp.int32),
               row: int, width: int, ss: int, n: int, j: int, c: float):
    """Entry n of an ELL row of ``width`` slots (slot stride ss: ell_row_stride) = (j, c), or one more
    overflow when the row is full; n + 1."""
    if n < width:
        k = row * ell_row_stride(width, ss) + n * ss
        cols[k] = j
        vals[k] = c
    else:
        wp.atomic_add(overflow, 0, 1)
    return n + 1


@wp.struct
class AssembleArgs:
    """What assemble_viscous' pair term writes and reads besides the particle fields: the ELL rows (fluid
    neighbours) and the wall rows of row i (store, k_max, k_wall, the slot stride ss: see the kernel), and
    theta dt, rho_i, mu_i."""

    cols: wp.array(dtype=wp.int32)
    vals: wp.array(dtype=float)
    wcols: wp.array(dtype=wp.int32)
    wvals: wp.array(dtype=float)
    overflow: wp.array(dtype=wp.int32)
    i: int
    store: int
    k_max: int
    k_wall: int
    ss: int
    tdt: float
    rhoi: float
    mui: float


@wp.struct
class AssembleSums:
    """Row i of assemble_viscous: its fluid and wall entries counted (n, nw), sum_j c_ij (diag),
    sum_wall c_ij (wd) and sum_wall c_ij u_j (wr)."""

    n: int
    nw: int
    diag: float
    wd: float
    wr: wp.vec3


@wp.func(inline=True)
def assemble_pair(P: SphParams, pf: ViscousFields, a: AssembleArgs, s: AssembleSums, j: int, rij: wp.vec3, r2: float):
    f = wendland_f(wp.sqrt(r2), P.h, P.alpha_f)
    muj = a.mui
    if pf.kind[j] == FLUID:
        muj = pf.mu[j]
    c = a.tdt * morris_coefficient(pair_viscosity(a.mui, muj, P), pf.mass[j], a.rhoi, pf.rho[j], f, r2, P.eta2)
    s.diag += c
    if pf.kind[j] == FLUID:
        if a.store != 0:
            s.n = row_append(a.cols, a.vals, a.overflow, a.i, a.k_max, a.ss, s.n, j, c)
        else:
            s.n += 1
    else:
        s.wd += c
        s.wr += c * pf.v[j]
        if a.k_wall > 0:
            s.nw = row_append(a.wcols, a.wvals, a.overflow, a.i, a.k_wall, a.ss, s.nw, j, c)
    return s


_assemble_sums = make_neighbour_sum(assemble_pair, active_any)


@wp.kernel
def assemble_viscous(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float),
                     mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                     mu: wp.array(dtype=float), v: wp.array(dtype=wp.vec3), dt: wp.array(dtype=float), theta: float,
                     store: int, k_max: int, k_wall: int, ss: int, cols: wp.array(dtype=wp.int32),
                     vals: wp.array(dtype=float),
                     count: wp.array(dtype=wp.int32), wcols: wp.array(dtype=wp.int32),
                     wvals: wp.array(dtype=float), wcount: wp.array(dtype=wp.int32), wall_diag: wp.array(dtype=float),
                     wall_rhs: wp.array(dtype=wp.vec3), dinv: wp.array(dtype=float),
                     overflow: wp.array(dtype=wp.int32), rows: Rows):
    """Rows of the operator for fluid particle i (ELL layout with k_max slots if store != 0, slot stride ss:
    ell_row_stride),
    its wall terms and its Jacobi preconditioner 1 / (m_i (1 + theta dt sum_j K_ij)).

    ``v`` holds the known part of each wall particle's velocity: the stage's wall velocity
    (lagged walls) or (1 + r_b) v_wall (implicit mirrored walls, then k_wall > 0 and the wall
    coefficients are stored in wcols/wvals so the operator can add sum_b c_ib s_b(u)). A row launch
    (sph/rows.py) over the grid's order; ``overflow`` is a private count (solve/threads.py Private)."""
    i = grid_row(nb, rows, wp.tid())
    if i < 0:
        return
    if not is_unknown(i, kind, active):
        count[i] = 0
        wall_diag[i] = 0.0
        wall_rhs[i] = wp.vec3(0.0, 0.0, 0.0)
        dinv[i] = 0.0
        return
    fields = ViscousFields(x=x, kind=kind, active=active, mass=mass, rho=rho, v=v, mu=mu)
    args = AssembleArgs(cols=cols, vals=vals, wcols=wcols, wvals=wvals, overflow=overflow, i=i, store=store,
                        k_max=k_max, k_wall=k_wall, ss=ss, tdt=theta * dt[0], rhoi=rho[i], mui=mu[i])
    s = _assemble_sums(nb, P, fields, i, x[i], P.support, args, AssembleSums())
    count[i] = wp.min(s.n, k_max)
    if k_wall > 0:
        wcount[i] = wp.min(s.nw, k_wall)
    wall_diag[i] = s.wd
    wall_rhs[i] = s.wr
    dinv[i] = 1.0 / (mass[i] * (1.0 + s.diag))


@wp.func
def cw(a: wp.vec3, b: wp.vec3):
    """Componentwise product in float64 (converted first: the squares of kg m/s residuals of
    microscale cases, ~1e-37, would underflow float32)."""
    return wp.vec3d(wp.float64(a[0]) * wp.float64(b[0]), wp.float64(a[1]) * wp.float64(b[1]),
                    wp.float64(a[2]) * wp.float64(b[2]))


@wp.func
def accumulate_apply(acc: wp.array2d(dtype=wp.vec3d), i: int, w: wp.vec3, y: wp.vec3):
    """acc[Q_PAP] += w . y and acc[Q_YY] += y . y, per component."""
    wp.atomic_add(acc, Q_PAP, i % 64, cw(w, y))
    wp.atomic_add(acc, Q_YY, i % 64, cw(y, y))


#: the float64 zero vector of a thread without a term to add (block_accumulate)
ZERO3D = wp.constant(wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0)))


@wp.func
def block_accumulate(acc: wp.array2d(dtype=wp.vec3d), qa: int, qb: int, i: int, a: wp.vec3d, b: wp.vec3d):
    """acc[qa] += a and acc[qb] += b over the threads of a block first: the block's sums (wp.tile_sum), added by
    its first thread to slot (i / block_dim) % 64. Every thread of the block must call it, so the launch covers
    whole blocks (sph/rows.py row_blocks) and a thread past the last row passes i = -1 and zeros. On CUDA one
    float64 atomic add a block of 256 rows instead of one a row: at 166k rows the adds onto 64 slots took about
    110 us a reduction on an H200, more than the product itself (profile_step.py, benchmarks/RESULTS.md
    2026-12-21). A CPU block is one thread (slot i % 64, as accumulate_apply), but a kernel with tiles must not
    run in parts over CPU threads (solve/threads.py): the CPU's tile memory is one arena the parts would share;
    the CPU launches these kernels whole (the fused BiCGSTAB, forced in tests) or not at all."""
    ta = wp.tile_sum(wp.tile(a, preserve_type=True))
    tb = wp.tile_sum(wp.tile(b, preserve_type=True))
    bd = wp.block_dim()
    if i >= 0 and i % bd == 0:
        k = (i / bd) % 64
        wp.atomic_add(acc, qa, k, ta[0])
        wp.atomic_add(acc, qb, k, tb[0])


@wp.func
def block_row(t: int, n: int):
    """The row of thread t of a launch over row_blocks(n) threads: t, or -1 for a thread of the last block past the
    last row (it still takes part in the block's sums: block_accumulate)."""
    if t >= n:
        return -1
    return t


@wp.struct
class WallMirrorArgs:
    """What wall_mirror_assemble's pair term reads and writes besides the particle fields: the mirror row
    ``row`` of wall particle b (the weights W_bf of its fluid neighbours, normalised after the loop; k_b slots,
    slot stride ss), and b's normal and depth (wall_nd[b])."""

    bcols: wp.array(dtype=wp.int32)
    bvals: wp.array(dtype=float)
    overflow: wp.array(dtype=wp.int32)
    row: int
    k_b: int
    ss: int
    nd: wp.vec4


@wp.func(inline=True)
def wall_mirror_pair(P: SphParams, pf: WallMirrorFields, a: WallMirrorArgs, s: ShepardSums, j: int, rbj: wp.vec3,
                     r2: float):
    w = wendland_w(wp.sqrt(r2), P.h, P.alpha_d)
    s.sw += w
    s.sdw += w * mirror_height(wp.vec3(a.nd[0], a.nd[1], a.nd[2]), a.nd[3], rbj)
    s.n = row_append(a.bcols, a.bvals, a.overflow, a.row, a.k_b, a.ss, s.n, j, w)
    return s


_wall_mirror_sums = make_neighbour_sum(wall_mirror_pair, active_fluid, neighbour_pair)


@wp.kernel
def wall_mirror_assemble(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32),
                         active: wp.array(dtype=wp.int32), v_wall: wp.array(dtype=wp.vec3),
                         wall_nd: wp.array(dtype=wp.vec4), noslip: int, k_b: int, ss: int,
                         bcols: wp.array(dtype=wp.int32),
                         bvals: wp.array(dtype=float), bcount: wp.array(dtype=wp.int32),
                         known: wp.array(dtype=wp.vec3), overflow: wp.array(dtype=wp.int32),
                         wet: wp.array(dtype=wp.int32), wet_rows: wp.array(dtype=wp.int32),
                         n_wet: wp.array(dtype=wp.int32), compacted: int, wet_slot: wp.array(dtype=wp.int32),
                         n_fluid: int, rows: Rows):
    """Implicit no-slip walls: wall particle b's velocity is v_b = known_b - s_b(u) with
    s_b = sum_f w_bf u_f over fluid neighbours, w_bf = r_b W_bf / sum W, known_b = (1 + r_b) v_wall;
    r_b = 1 (Adami et al. 2012, eq. 23) or d_b / d~ capped at 4 (Morris et al. 1997, mirror),
    the same weights and ratio (kernels.mirror_ratio) as ``fluid.boundary_state``. Makes the operator
    non-symmetric (BiCGSTAB). A dry wall particle (``wet`` 0: no fluid within the support, fluid.mark_wet
    of the same stage) takes the no-neighbour values directly: no entry, known_b = v_wall. The wet ones are
    listed in wet_rows[:n_wet] (n_wet zeroed before; in the order the threads reach them), the rows
    ``wall_mirror_apply`` computes: every wall particle within the support of a fluid particle is among them.
    The mirror row of the t-th wet particle is row t (bcount[t], bcols/bvals at t: ell_row_stride with the
    mirror's slot stride ss, n_boundary on CUDA): the product reads its rows in order, one after the other,
    and the arrays hold n_boundary rows, not N.
    Two ways to number the wet rows: in the order the threads reach them (an atomic count, n_wet zeroed before:
    CUDA), or with ``compacted`` from wet_slot, the exclusive prefix sum of wet over the boundary rows
    [n_fluid, N) (CPU: race-free, so this is a row launch, sph/rows.py, split over threads; the last particle's
    thread writes n_wet). Each s_b is its own sum, so the numbering changes no result."""
    b = grid_row(nb, rows, wp.tid())
    if b < 0:
        return
    if compacted != 0 and b == x.shape[0] - 1:
        n_wet[0] = wet_slot[b - n_fluid] + wet[b]
    if kind[b] == FLUID:
        return
    if wet[b] == 0:
        known[b] = v_wall[b]
        return
    t = int(0)
    if compacted != 0:
        t = wet_slot[b - n_fluid]
    else:
        t = wp.atomic_add(n_wet, 0, 1)
    wet_rows[t] = b
    nd = wall_nd[b]
    args = WallMirrorArgs(bcols=bcols, bvals=bvals, overflow=overflow, row=t, k_b=k_b, ss=ss, nd=nd)
    s = _wall_mirror_sums(nb, P, WallMirrorFields(x=x, kind=kind, active=active), b, x[b], P.support, args,
                          ShepardSums())
    sw = s.sw
    n = wp.min(s.n, k_b)
    bcount[t] = n
    ratio = float(1.0)
    if noslip == 2:
        ratio = mirror_ratio(nd[3], sw, s.sdw)
    if sw > 0.0:
        base = t * ell_row_stride(k_b, ss)
        for e in range(n):
            bvals[base + e * ss] = bvals[base + e * ss] * ratio / sw
        known[b] = (1.0 + ratio) * v_wall[b]
    else:
        bcount[t] = 0
        known[b] = v_wall[b]


@wp.func
def ell_row_sum(vals: wp.array(dtype=float), cols: wp.array(dtype=wp.int32), u: wp.array(dtype=wp.vec3),
                ui: wp.vec3, base: int, ss: int, c: int):
    """sum_e vals[k_e] (ui - u[cols[k_e]]) over the c entries of the ELL row at ``base`` (slot stride ss), in four
    partial sums: the float32 additions of one sum are a chain the compiler may not reorder, so one
    accumulator runs at the add latency; four run 1.3x faster on the CPU (measured on dam_break_viscous, 70
    entries a row)."""
    s0 = wp.vec3(0.0, 0.0, 0.0)
    s1 = wp.vec3(0.0, 0.0, 0.0)
    s2 = wp.vec3(0.0, 0.0, 0.0)
    s3 = wp.vec3(0.0, 0.0, 0.0)
    quads = c / 4
    for q in range(quads):
        k = base + 4 * q * ss
        s0 += vals[k] * (ui - u[cols[k]])
        s1 += vals[k + ss] * (ui - u[cols[k + ss]])
        s2 += vals[k + 2 * ss] * (ui - u[cols[k + 2 * ss]])
        s3 += vals[k + 3 * ss] * (ui - u[cols[k + 3 * ss]])
    for e in range(4 * quads, c):
        k = base + e * ss
        s0 += vals[k] * (ui - u[cols[k]])
    return (s0 + s1) + (s2 + s3)


@wp.kernel
def wall_mirror_apply(wet_rows: wp.array(dtype=wp.int32), n_wet: wp.array(dtype=wp.int32),
                      bcols: wp.array(dtype=wp.int32), bvals: wp.array(dtype=float), bcount: wp.array(dtype=wp.int32),
                      k_b: int, ss: int, u: wp.array(dtype=wp.vec3), sb: wp.array(dtype=wp.vec3), rows: Rows):
    """s_b = sum_f w_bf u_f for the wet wall particles b = wet_rows[t], t < n_wet, from mirror row t
    (wall_mirror_assemble), launched over the boundary rows on CUDA (a dry row, which no fluid row reads, costs
    one comparison) and over n_wet rounded up on the CPU (ViscousSolver.mirror_apply). Each s_b is its own sum,
    so the order of wet_rows changes nothing. A row launch (sph/rows.py) over t."""
    t = row_of(rows, wp.tid())
    if t < 0 or t >= n_wet[0]:
        return
    b = wet_rows[t]
    # sum_f w_bf u_f = -sum_f w_bf (0 - u_f), negation being exact in every rounding
    sb[b] = -ell_row_sum(bvals, bcols, u, wp.vec3(0.0, 0.0, 0.0), t * ell_row_stride(k_b, ss), ss, bcount[t])


@wp.kernel
def apply_assembled(cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=float), count: wp.array(dtype=wp.int32),
                    k_max: int, wcols: wp.array(dtype=wp.int32), wvals: wp.array(dtype=float),
                    wcount: wp.array(dtype=wp.int32), k_wall: int, ss: int, sb: wp.array(dtype=wp.vec3),
                    wall_diag: wp.array(dtype=float), mass: wp.array(dtype=float),
                    kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), u: wp.array(dtype=wp.vec3),
                    w: wp.array(dtype=wp.vec3), y: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d),
                    rows: Rows):
    """y = A u from the stored rows (slot stride ss: ell_row_stride) (+ sum_b c_ib s_b for implicit walls);
    accumulates w . y and y . y. A row launch (sph/rows.py)."""
    i = row_of(rows, wp.tid())
    if i < 0:
        return
    if not is_unknown(i, kind, active):
        y[i] = wp.vec3(0.0, 0.0, 0.0)
        return
    yi = assembled_row(cols, vals, count, k_max, wcols, wvals, wcount, k_wall, ss, sb, wall_diag, mass, u, i)
    y[i] = yi
    accumulate_apply(acc, i, w[i], yi)


@wp.kernel
def apply_assembled_blocks(cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=float),
                           count: wp.array(dtype=wp.int32), k_max: int, wcols: wp.array(dtype=wp.int32),
                           wvals: wp.array(dtype=float), wcount: wp.array(dtype=wp.int32), k_wall: int, ss: int,
                           sb: wp.array(dtype=wp.vec3), wall_diag: wp.array(dtype=float),
                           mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                           active: wp.array(dtype=wp.int32), u: wp.array(dtype=wp.vec3), w: wp.array(dtype=wp.vec3),
                           y: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d), n: int):
    """apply_assembled over rows [0, n) with its reductions summed over blocks (block_accumulate; CUDA): launched
    over row_blocks(n) threads."""
    i = block_row(wp.tid(), n)
    yi = wp.vec3(0.0, 0.0, 0.0)
    wi = wp.vec3(0.0, 0.0, 0.0)
    if i >= 0:
        if is_unknown(i, kind, active):
            yi = assembled_row(cols, vals, count, k_max, wcols, wvals, wcount, k_wall, ss, sb, wall_diag, mass, u, i)
            wi = w[i]
        y[i] = yi
    block_accumulate(acc, Q_PAP, Q_YY, i, cw(wi, yi), cw(yi, yi))


@wp.func
def assembled_row(cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=float), count: wp.array(dtype=wp.int32),
                  k_max: int, wcols: wp.array(dtype=wp.int32), wvals: wp.array(dtype=float),
                  wcount: wp.array(dtype=wp.int32), k_wall: int, ss: int, sb: wp.array(dtype=wp.vec3),
                  wall_diag: wp.array(dtype=float), mass: wp.array(dtype=float), u: wp.array(dtype=wp.vec3), i: int):
    """(A u)_i of unknown row i from its stored rows (apply_assembled)."""
    ui = u[i]
    s = ui * (1.0 + wall_diag[i]) + ell_row_sum(vals, cols, u, ui, i * ell_row_stride(k_max, ss), ss, count[i])
    if k_wall > 0:
        # + sum_e c_e s_b(e) in ell_row_sum's four partial sums (as - sum_e c_e (0 - s_b), negation exact): a
        # row by a wall holds tens of wall entries, and one at a time they were the longest chain of dependent
        # loads of a GPU thread (column, then s_b)
        s -= ell_row_sum(wvals, wcols, sb, wp.vec3(0.0, 0.0, 0.0), i * ell_row_stride(k_wall, ss), ss, wcount[i])
    return mass[i] * s


@wp.struct
class MatrixFreeArgs:
    """Particle i in apply_matrix_free's pair term (fields v = u): theta dt, rho_i, mu_i, u_i."""

    tdt: float
    rhoi: float
    mui: float
    ui: wp.vec3


@wp.func(inline=True)
def matrix_free_pair(P: SphParams, pf: ViscousFields, a: MatrixFreeArgs, s: wp.vec3, j: int, rij: wp.vec3,
                     r2: float):
    f = wendland_f(wp.sqrt(r2), P.h, P.alpha_f)
    c = a.tdt * morris_coefficient(pair_viscosity(a.mui, pf.mu[j], P), pf.mass[j], a.rhoi, pf.rho[j], f, r2, P.eta2)
    return s + c * (a.ui - pf.v[j])


_matrix_free_sum = make_neighbour_sum(matrix_free_pair, active_fluid)


@wp.kernel
def apply_matrix_free(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float),
                      mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                      mu: wp.array(dtype=float), dt: wp.array(dtype=float), theta: float,
                      wall_diag: wp.array(dtype=float), u: wp.array(dtype=wp.vec3), w: wp.array(dtype=wp.vec3),
                      y: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d)):
    """y = A u with the coefficients recomputed in the neighbour loop (no stored rows; walls lagged)."""
    tid = wp.tid()
    i = wp.hash_grid_point_id(nb.grid, tid)
    if not is_unknown(i, kind, active):
        y[i] = wp.vec3(0.0, 0.0, 0.0)
        return
    ui = u[i]
    fields = ViscousFields(x=x, kind=kind, active=active, mass=mass, rho=rho, v=u, mu=mu)
    args = MatrixFreeArgs(tdt=theta * dt[0], rhoi=rho[i], mui=mu[i], ui=ui)
    s = _matrix_free_sum(nb, P, fields, i, x[i], P.support, args, ui * (1.0 + wall_diag[i]))
    yi = mass[i] * s
    y[i] = yi
    accumulate_apply(acc, i, w[i], yi)


@wp.kernel
def cg_init(b: wp.array(dtype=wp.vec3), wall_rhs: wp.array(dtype=wp.vec3), mass: wp.array(dtype=float),
            dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
            ax: wp.array(dtype=wp.vec3), r: wp.array(dtype=wp.vec3), z: wp.array(dtype=wp.vec3),
            p: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d)):
    """r = m (b + wall_rhs) - A x0, z = D^-1 r, p = z; accumulates r.z and |rhs|^2."""
    i = wp.tid()
    if not is_unknown(i, kind, active):
        r[i] = wp.vec3(0.0, 0.0, 0.0)
        z[i] = wp.vec3(0.0, 0.0, 0.0)
        p[i] = wp.vec3(0.0, 0.0, 0.0)
        return
    bi = mass[i] * (b[i] + wall_rhs[i])
    ri = bi - ax[i]
    zi = dinv[i] * ri
    r[i] = ri
    z[i] = zi
    p[i] = zi
    s = i % 64
    wp.atomic_add(acc, Q_RZ, s, cw(ri, zi))
    wp.atomic_add(acc, Q_BB, s, cw(bi, bi))


@wp.func
def cg_xr_row(i: int, alpha: wp.array(dtype=wp.vec3d), p: wp.array(dtype=wp.vec3), ap: wp.array(dtype=wp.vec3),
              dinv: wp.array(dtype=float), x: wp.array(dtype=wp.vec3), r: wp.array(dtype=wp.vec3),
              z: wp.array(dtype=wp.vec3)):
    """Unknown row i of x += alpha p, r -= alpha A p, z = D^-1 r (per component); returns r_i (z_i = dinv_i r_i)."""
    al = alpha[0]
    a = wp.vec3(float(al[0]), float(al[1]), float(al[2]))
    x[i] = x[i] + wp.cw_mul(a, p[i])
    ri = r[i] - wp.cw_mul(a, ap[i])
    r[i] = ri
    z[i] = dinv[i] * ri
    return ri


@wp.kernel
def cg_update_xr(alpha: wp.array(dtype=wp.vec3d), p: wp.array(dtype=wp.vec3), ap: wp.array(dtype=wp.vec3),
                 dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                 x: wp.array(dtype=wp.vec3), r: wp.array(dtype=wp.vec3), z: wp.array(dtype=wp.vec3),
                 acc: wp.array2d(dtype=wp.vec3d)):
    """x += alpha p, r -= alpha A p, z = D^-1 r (per component); accumulates r.z and r.r."""
    i = wp.tid()
    if not is_unknown(i, kind, active):
        return
    ri = cg_xr_row(i, alpha, p, ap, dinv, x, r, z)
    s = i % 64
    wp.atomic_add(acc, Q_RZ, s, cw(ri, dinv[i] * ri))
    wp.atomic_add(acc, Q_RR, s, cw(ri, ri))


@wp.kernel
def cg_update_xr_blocks(alpha: wp.array(dtype=wp.vec3d), p: wp.array(dtype=wp.vec3), ap: wp.array(dtype=wp.vec3),
                        dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                        active: wp.array(dtype=wp.int32), x: wp.array(dtype=wp.vec3), r: wp.array(dtype=wp.vec3),
                        z: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d), n: int):
    """cg_update_xr over rows [0, n) with its reductions summed over blocks (block_accumulate; CUDA): launched
    over row_blocks(n) threads."""
    i = block_row(wp.tid(), n)
    a = ZERO3D
    b = ZERO3D
    if i >= 0:
        if is_unknown(i, kind, active):
            ri = cg_xr_row(i, alpha, p, ap, dinv, x, r, z)
            a = cw(ri, dinv[i] * ri)
            b = cw(ri, ri)
    block_accumulate(acc, Q_RZ, Q_RR, i, a, b)


@wp.kernel
def cg_update_p(beta: wp.array(dtype=wp.vec3d), z: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32),
                active: wp.array(dtype=wp.int32), p: wp.array(dtype=wp.vec3)):
    """p = z + beta p (per component)."""
    i = wp.tid()
    if not is_unknown(i, kind, active):
        return
    bt = beta[0]
    p[i] = z[i] + wp.cw_mul(wp.vec3(float(bt[0]), float(bt[1]), float(bt[2])), p[i])


@wp.func
def slot_read(acc: wp.array2d(dtype=wp.vec3d), q: int):
    """The sum of row q's 64 slots, in slot order, left in place (what every thread of a fused BiCGSTAB kernel
    reads on CUDA)."""
    s = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    for k in range(64):
        s += acc[q, k]
    return s


@wp.func
def slot_zero(acc: wp.array2d(dtype=wp.vec3d), q: int):
    """Row q's 64 slots set to 0, ready for the next accumulation."""
    for k in range(64):
        acc[q, k] = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))


@wp.func
def slot_sum(acc: wp.array2d(dtype=wp.vec3d), q: int):
    """slot_read, then slot_zero: the reduction's value, its slots cleared."""
    s = slot_read(acc, q)
    slot_zero(acc, q)
    return s


@wp.func
def solve_done(worst: wp.float64, it: int, tol: float, max_iter: int, stagnation: int,
               best: wp.array(dtype=wp.float64)):
    """1 when the worst component's relative residual reaches tol, at max_iter, or (stagnation)
    when 10 more iterations improved the best residual by less than 1%."""
    done = int(0)
    if worst <= wp.float64(tol) or it >= max_iter:
        done = 1
    if stagnation != 0:
        if worst < best[0]:
            best[0] = worst
        if it % 10 == 0:
            if best[0] > wp.float64(0.99) * best[1]:
                done = 1
            best[1] = best[0]
    return done


@wp.kernel
def cg_start(acc: wp.array2d(dtype=wp.vec3d), rz: wp.array(dtype=wp.vec3d), bb: wp.array(dtype=wp.vec3d),
             iters: wp.array(dtype=wp.int32), cond: wp.array(dtype=wp.int32), best: wp.array(dtype=wp.float64)):
    """Sums the initial reductions; the loop runs while cond != 0."""
    rz[0] = slot_sum(acc, Q_RZ)
    bb[0] = slot_sum(acc, Q_BB)
    iters[0] = 0
    cond[0] = 1
    best[0] = wp.float64(1.0e300)
    best[1] = wp.float64(1.0e300)


@wp.kernel
def cg_alpha(acc: wp.array2d(dtype=wp.vec3d), rz: wp.array(dtype=wp.vec3d), alpha: wp.array(dtype=wp.vec3d)):
    pap = slot_sum(acc, Q_PAP)
    slot_sum(acc, Q_YY)  # not used by CG; cleared
    a = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    r = rz[0]
    for c in range(3):
        if pap[c] > wp.float64(0.0):
            a[c] = r[c] / pap[c]
    alpha[0] = a


@wp.kernel
def cg_beta(acc: wp.array2d(dtype=wp.vec3d), rz: wp.array(dtype=wp.vec3d), bb: wp.array(dtype=wp.vec3d),
            beta: wp.array(dtype=wp.vec3d), tol: float, max_iter: int, stagnation: int,
            iters: wp.array(dtype=wp.int32), cond: wp.array(dtype=wp.int32), rel: wp.array(dtype=wp.float64),
            best: wp.array(dtype=wp.float64)):
    """beta = r.z_new / r.z; stop when max_c |r_c|/|b_c| <= tol, at max_iter, or (stagnation != 0)
    when 10 more iterations improved the best residual by less than 1%."""
    rz_new = slot_sum(acc, Q_RZ)
    rr = slot_sum(acc, Q_RR)
    old = rz[0]
    b = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    worst = wp.float64(0.0)
    bv = bb[0]
    for c in range(3):
        if old[c] > wp.float64(0.0):
            b[c] = rz_new[c] / old[c]
        if bv[c] > wp.float64(0.0):
            worst = wp.max(worst, wp.sqrt(rr[c] / bv[c]))
    beta[0] = b
    rz[0] = rz_new
    it = iters[0] + 1
    iters[0] = it
    rel[0] = worst
    if solve_done(worst, it, tol, max_iter, stagnation, best) != 0:
        cond[0] = 0


@wp.kernel
def cg_record(iters: wp.array(dtype=wp.int32), rel: wp.array(dtype=wp.float64), tol: float, stagnation: int,
              stats: wp.array(dtype=wp.float64), history: wp.array2d(dtype=wp.float64)):
    """Run totals read at sync points: [solves, iterations, max iterations, not converged,
    last relative residual, max relative residual]; history[k % rows] = (iterations, residual)
    of solve k, read (and written to the run's diagnostics) at every sync."""
    it = iters[0]
    r = rel[0]
    k = int(stats[0]) % history.shape[0]
    history[k, 0] = wp.float64(it)
    history[k, 1] = r
    stats[0] = stats[0] + wp.float64(1.0)
    stats[1] = stats[1] + wp.float64(it)
    stats[2] = wp.max(stats[2], wp.float64(it))
    if r > wp.float64(tol) and (stagnation == 0 or r > wp.float64(1.0e-4)):
        stats[3] = stats[3] + wp.float64(1.0)
    stats[4] = r
    stats[5] = wp.max(stats[5], r)


# --- BiCGSTAB (van der Vorst 1992, SIAM J. Sci. Stat. Comput. 13:631, Alg. 3.1 with right Jacobi
# preconditioning), three components at once; used when implicit walls make A non-symmetric ---

@wp.func
def v3(a: wp.vec3d):
    return wp.vec3(float(a[0]), float(a[1]), float(a[2]))


@wp.kernel
def bicg_init(b: wp.array(dtype=wp.vec3), wall_rhs: wp.array(dtype=wp.vec3), mass: wp.array(dtype=float),
              kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), ax: wp.array(dtype=wp.vec3),
              r: wp.array(dtype=wp.vec3), rhat: wp.array(dtype=wp.vec3), p: wp.array(dtype=wp.vec3),
              vv: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d), rows: Rows):
    """r = rhat = m (b + wall_rhs) - A x0; p = v = 0; accumulates rhat.r and |rhs|^2. A row launch."""
    i = row_of(rows, wp.tid())
    if i < 0:
        return
    z = wp.vec3(0.0, 0.0, 0.0)
    p[i] = z
    vv[i] = z
    if not is_unknown(i, kind, active):
        r[i] = z
        rhat[i] = z
        return
    bi = mass[i] * (b[i] + wall_rhs[i])
    ri = bi - ax[i]
    r[i] = ri
    rhat[i] = ri
    wp.atomic_add(acc, Q_RHR, i % 64, cw(ri, ri))
    wp.atomic_add(acc, Q_BB, i % 64, cw(bi, bi))


@wp.kernel
def bicg_start(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d), bb: wp.array(dtype=wp.vec3d),
               iters: wp.array(dtype=wp.int32), cond: wp.array(dtype=wp.int32), best: wp.array(dtype=wp.float64)):
    """sc = [rho_new, rho_old, alpha, omega] (beta is formed from them where it is used: bicg_p)."""
    one = wp.vec3d(wp.float64(1.0), wp.float64(1.0), wp.float64(1.0))
    sc[0] = slot_sum(acc, Q_RHR)
    sc[1] = one
    sc[2] = one
    sc[3] = one
    bb[0] = slot_sum(acc, Q_BB)
    iters[0] = 0
    cond[0] = 1
    best[0] = wp.float64(1.0e300)
    best[1] = wp.float64(1.0e300)


@wp.func
def safe_div(a: wp.float64, b: wp.float64):
    if b == wp.float64(0.0):
        return wp.float64(0.0)
    return a / b


@wp.func
def bicg_beta(sc: wp.array(dtype=wp.vec3d)):
    """beta = (rho_new / rho_old) (alpha / omega), from sc = [rho_new, rho_old, alpha, omega]."""
    rn = sc[0]
    ro = sc[1]
    al = sc[2]
    om = sc[3]
    bt = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    for c in range(3):
        bt[c] = safe_div(rn[c], ro[c]) * safe_div(al[c], om[c])
    return bt


@wp.func
def bicg_p_row(i: int, sc: wp.array(dtype=wp.vec3d), r: wp.array(dtype=wp.vec3), vv: wp.array(dtype=wp.vec3),
               dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
               p: wp.array(dtype=wp.vec3), phat: wp.array(dtype=wp.vec3)):
    """Row i of p = r + beta (p - omega v), phat = D^-1 p; returns the new p_i (zero, p_i kept, where row i is
    not an unknown)."""
    if not is_unknown(i, kind, active):
        phat[i] = wp.vec3(0.0, 0.0, 0.0)
        return wp.vec3(0.0, 0.0, 0.0)
    pi = r[i] + wp.cw_mul(v3(bicg_beta(sc)), p[i] - wp.cw_mul(v3(sc[3]), vv[i]))
    p[i] = pi
    phat[i] = dinv[i] * pi
    return pi


@wp.kernel
def bicg_p(sc: wp.array(dtype=wp.vec3d), r: wp.array(dtype=wp.vec3), vv: wp.array(dtype=wp.vec3),
           dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
           p: wp.array(dtype=wp.vec3), phat: wp.array(dtype=wp.vec3), rows: Rows):
    """p = r + beta (p - omega v); phat = D^-1 p. Every thread forms beta from the four scalars itself (the
    same float64 operations, so the same value): no one-thread launch before this one in each iteration.
    A row launch (sph/rows.py)."""
    i = row_of(rows, wp.tid())
    if i >= 0:
        bicg_p_row(i, sc, r, vv, dinv, kind, active, p, phat)


@wp.func
def ratio3(a: wp.vec3d, b: wp.vec3d):
    """a / b per component (0 where b is 0): alpha = rho_new / (rhat . v), omega = (t . s) / (t . t)."""
    q = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    for c in range(3):
        q[c] = safe_div(a[c], b[c])
    return q


@wp.kernel
def bicg_alpha(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d)):
    """alpha = rho_new / (rhat . v)."""
    rv = slot_sum(acc, Q_PAP)
    slot_sum(acc, Q_YY)
    sc[2] = ratio3(sc[0], rv)


@wp.func
def bicg_s_row(i: int, al: wp.vec3, r: wp.array(dtype=wp.vec3), vv: wp.array(dtype=wp.vec3),
               dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
               s_: wp.array(dtype=wp.vec3), shat: wp.array(dtype=wp.vec3)):
    """Row i of s = r - alpha v; shat = D^-1 s."""
    if not is_unknown(i, kind, active):
        s_[i] = wp.vec3(0.0, 0.0, 0.0)
        shat[i] = wp.vec3(0.0, 0.0, 0.0)
        return
    si = r[i] - wp.cw_mul(al, vv[i])
    s_[i] = si
    shat[i] = dinv[i] * si


@wp.kernel
def bicg_s(sc: wp.array(dtype=wp.vec3d), r: wp.array(dtype=wp.vec3), vv: wp.array(dtype=wp.vec3),
           dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
           s_: wp.array(dtype=wp.vec3), shat: wp.array(dtype=wp.vec3), rows: Rows):
    """s = r - alpha v; shat = D^-1 s. A row launch (sph/rows.py)."""
    i = row_of(rows, wp.tid())
    if i >= 0:
        bicg_s_row(i, v3(sc[2]), r, vv, dinv, kind, active, s_, shat)


@wp.kernel
def bicg_omega(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d)):
    """omega = (t . s) / (t . t)."""
    ts = slot_sum(acc, Q_PAP)
    tt = slot_sum(acc, Q_YY)
    sc[3] = ratio3(ts, tt)


@wp.func
def bicg_xr_update(i: int, al: wp.vec3, om: wp.vec3, phat: wp.array(dtype=wp.vec3), shat: wp.array(dtype=wp.vec3),
                   s_: wp.array(dtype=wp.vec3), t_: wp.array(dtype=wp.vec3), x: wp.array(dtype=wp.vec3),
                   r: wp.array(dtype=wp.vec3)):
    """Unknown row i of x += alpha phat + omega shat; r = s - omega t; returns r_i."""
    x[i] = x[i] + wp.cw_mul(al, phat[i]) + wp.cw_mul(om, shat[i])
    ri = s_[i] - wp.cw_mul(om, t_[i])
    r[i] = ri
    return ri


@wp.kernel
def bicg_xr(sc: wp.array(dtype=wp.vec3d), phat: wp.array(dtype=wp.vec3), shat: wp.array(dtype=wp.vec3),
            s_: wp.array(dtype=wp.vec3), t_: wp.array(dtype=wp.vec3), rhat: wp.array(dtype=wp.vec3),
            kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), x: wp.array(dtype=wp.vec3),
            r: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d), rows: Rows):
    """x += alpha phat + omega shat; r = s - omega t; accumulates rhat.r and r.r. A row launch (sph/rows.py)."""
    i = row_of(rows, wp.tid())
    if i < 0 or not is_unknown(i, kind, active):
        return
    ri = bicg_xr_update(i, v3(sc[2]), v3(sc[3]), phat, shat, s_, t_, x, r)
    wp.atomic_add(acc, Q_RHR, i % 64, cw(rhat[i], ri))
    wp.atomic_add(acc, Q_RR, i % 64, cw(ri, ri))


@wp.func
def bicg_finish(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d), bb: wp.array(dtype=wp.vec3d),
                tol: float, max_iter: int, stagnation: int, iters: wp.array(dtype=wp.int32),
                cond: wp.array(dtype=wp.int32), rel: wp.array(dtype=wp.float64), best: wp.array(dtype=wp.float64)):
    """rho_old = rho_new; rho_new = rhat . r; stop on tolerance, max_iter, breakdown or stagnation."""
    rhr = slot_sum(acc, Q_RHR)
    rr = slot_sum(acc, Q_RR)
    sc[1] = sc[0]
    sc[0] = rhr
    worst = wp.float64(0.0)
    bv = bb[0]
    for c in range(3):
        if bv[c] > wp.float64(0.0):
            worst = wp.max(worst, wp.sqrt(rr[c] / bv[c]))
    it = iters[0] + 1
    iters[0] = it
    rel[0] = worst
    if solve_done(worst, it, tol, max_iter, stagnation, best) != 0:
        cond[0] = 0


@wp.kernel
def bicg_check(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d), bb: wp.array(dtype=wp.vec3d),
               tol: float, max_iter: int, stagnation: int, iters: wp.array(dtype=wp.int32),
               cond: wp.array(dtype=wp.int32), rel: wp.array(dtype=wp.float64), best: wp.array(dtype=wp.float64)):
    """rho_old = rho_new; rho_new = rhat . r; stop on tolerance, max_iter, breakdown or stagnation."""
    bicg_finish(acc, sc, bb, tol, max_iter, stagnation, iters, cond, rel, best)


# --- BiCGSTAB with the scalar steps folded into the vector kernels (CUDA) ---
# On a GPU a one-thread launch costs as much as a full one, and at tens of thousands of fluid rows the loop is
# bound by launches: bicg_s and bicg_xr form alpha and omega themselves, in every thread, from the slots of the
# product before them (slot_read: the same float64 sums, in the same order, as slot_sum, so the same values),
# thread 0 keeping them in sc for the later kernels; the second product accumulates into its own array (acc_t)
# so that the first's slots can stay until bicg_check_fused zeroes both. 8 launches an iteration instead of 10
# (bicg_alpha and bicg_omega gone). On the CPU each thread's 64-slot sums would cost more than the launches
# they save, so the CPU keeps the one-thread kernels; forced on the CPU the fused loop is bit-identical.

@wp.func
def bicg_alpha_fused(i: int, acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d)):
    """alpha = rho_new / (rhat . v) from acc's slots, every thread its own (the same float64 operations, so the
    same value); thread 0 keeps it in sc[2] for bicg_xr."""
    al = ratio3(sc[0], slot_read(acc, Q_PAP))
    if i == 0:
        sc[2] = al
    return al


@wp.kernel
def bicg_s_fused(acc: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d), r: wp.array(dtype=wp.vec3),
                 vv: wp.array(dtype=wp.vec3), dinv: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                 active: wp.array(dtype=wp.int32), s_: wp.array(dtype=wp.vec3), shat: wp.array(dtype=wp.vec3)):
    """alpha = rho_new / (rhat . v) (bicg_alpha's, from acc's slots; thread 0 keeps it in sc[2]); then bicg_s."""
    i = wp.tid()
    bicg_s_row(i, v3(bicg_alpha_fused(i, acc, sc)), r, vv, dinv, kind, active, s_, shat)


@wp.kernel
def bicg_xr_fused(acc_t: wp.array2d(dtype=wp.vec3d), sc: wp.array(dtype=wp.vec3d), phat: wp.array(dtype=wp.vec3),
                  shat: wp.array(dtype=wp.vec3), s_: wp.array(dtype=wp.vec3), t_: wp.array(dtype=wp.vec3),
                  rhat: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                  x: wp.array(dtype=wp.vec3), r: wp.array(dtype=wp.vec3), acc: wp.array2d(dtype=wp.vec3d), n: int):
    """omega = (t . s) / (t . t) (bicg_omega's, from acc_t's slots; thread 0 keeps it in sc[3]); then bicg_xr over
    rows [0, n), its reductions summed over blocks (block_accumulate: launched over row_blocks(n) threads)."""
    i = wp.tid()
    om = ratio3(slot_read(acc_t, Q_PAP), slot_read(acc_t, Q_YY))
    if i == 0:
        sc[3] = om
    i = block_row(i, n)
    a = ZERO3D
    b = ZERO3D
    if i >= 0:
        if is_unknown(i, kind, active):
            ri = bicg_xr_update(i, v3(sc[2]), v3(om), phat, shat, s_, t_, x, r)
            a = cw(rhat[i], ri)
            b = cw(ri, ri)
    block_accumulate(acc, Q_RHR, Q_RR, i, a, b)


@wp.kernel
def bicg_check_fused(acc: wp.array2d(dtype=wp.vec3d), acc_t: wp.array2d(dtype=wp.vec3d),
                     sc: wp.array(dtype=wp.vec3d), bb: wp.array(dtype=wp.vec3d), tol: float, max_iter: int,
                     stagnation: int, iters: wp.array(dtype=wp.int32), cond: wp.array(dtype=wp.int32),
                     rel: wp.array(dtype=wp.float64), best: wp.array(dtype=wp.float64)):
    """bicg_check, thread 0, after the slots the fused kernels read and left in place are zeroed, slot k by thread
    k of N_SLOTS (no thread reads them: bicg_finish reads the rhat.r and r.r rows). With one thread doing all of
    it the kernel took 21 us a launch on an H100, about a vector kernel's time (profile_step.py, 2026-12-21)."""
    k = wp.tid()
    acc[Q_PAP, k] = ZERO3D
    acc[Q_YY, k] = ZERO3D
    acc_t[Q_PAP, k] = ZERO3D
    acc_t[Q_YY, k] = ZERO3D
    if k == 0:
        bicg_finish(acc, sc, bb, tol, max_iter, stagnation, iters, cond, rel, best)
