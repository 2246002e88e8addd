"""The two-level preconditioner of the implicit viscous solves (``solver.linear.preconditioner = "two_level"``).

Jacobi alone leaves the smooth error of (I - theta dt V) u = b to the Krylov loop: the smallest eigenvalue
of D^-1 A is about 1 / (1 + theta dt sum_j c_ij), so the iterations grow like the square root of dt nu / h^2
(BiCGSTAB, one corrector system of the crucible at the cap: 18 at dp 0.016, 43 at dp 0.008). A coarse space
of aggregates removes that part: M^-1 = D^-1 + P (A_c^-1 - D_c^-1) P^T, A_c = P^T A P, D_c = P^T D P
(kernels, derivation and references: sph/two_level.py).
Measured on the crucible at the cap, dp 0.008, CPU: 21.6 BiCGSTAB iterations a step instead of 63.7 with 1,443
aggregates, 31.9 with 239 (benchmarks/RESULTS.md, session 2026-12-18 night).

How it is kept out of the step (no host work inside a step, CUDA-graph safe):

- Aggregates are the cells of side H = ``coarse_cell`` h of the unknown fluid rows at a refresh (H grown until
  there are at most ``coarse_max`` of them); ``agg`` int32 (N,) holds each row's aggregate (-1: not an
  unknown). It is a per-particle array, so a re-sort of the fluid (solve/reorder.py) permutes it with the rows.
- A_c is assembled on the device from the ELL rows of the latest solve (a corrector, theta = 1, its dt),
  copied to the host and inverted there (float64) at a refresh: begun at the end of a chunk, every
  ``coarse_every`` steps (the first after the first chunk: until its install A_c^-1 is zero and the
  preconditioner is Jacobi), and installed at the first chunk end ``coarse_lag`` steps later (auto: 400 on
  CUDA, where a worker thread inverts while the device steps on; 0 on the CPU: at once; a run's first
  refresh is installed at once too). The chunk end that
  installs it follows from step counts alone, so the run does not depend on how long the inversion took.
  Between refreshes the particles move and the operator changes, and A_c^-1 is that of the
  refresh: the preconditioner is fixed within every solve (so BiCGSTAB is unchanged) and a little staler each
  step, which costs iterations, never accuracy (every solve still meets its tolerance). D_c is summed at
  every solve from that solve's own D, so M^-1 stays symmetric positive definite with a stale A_c^-1
  (sph/two_level.py), and CG stays valid. How stale is too stale: on the crucible at the cap (dp 0.016, 400
  steps) and on the viscous dam break (dp 0.02, 2,000 steps, the collapse) a refresh every 10, every 100
  steps or once gave the same iterations to 0.01 a solve; the refresh itself costs two dense inversions of
  n_c^2 on the host (1.07 s for n_c = 1,443 on a 2-core CPU), hence the default of 500 steps.
- The coarse operator of the predictor (theta = 1/2) follows from the corrector's: every term of A but the
  mass is proportional to theta dt, so A_c(theta) = M_c + theta (A_c(1) - M_c), M_c = P^T M P.
- A refresh runs only after a semi-implicit chunk (with solver.scheme = "auto" an explicit chunk leaves rows
  that a re-sort may since have renumbered).
- Every launch has fixed dimensions (n_c read from the device), so the graphs recorded before a refresh
  stay valid after it.

Memory (model.memory_estimate counts it): 2 coarse inverses of coarse_max^2 float32, one float64 assembly
buffer of the same size, 8 B a particle (agg, agg_next) and 4 B a boundary particle (mirror_of): 64 MB at
coarse_max = 2048 (at most that on the CPU too, where auto follows the fluid: 1 MB at 260 aggregates).
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..build.particles import cell_indices
from ..sph import two_level as K2
from ..sph.kernels import FLUID

log = logging.getLogger("lavastruct")

#: coarse_max = 0 (auto). The crucible at the cap, dp 0.008 (20,832 fluid rows), BiCGSTAB iterations a step and
#: CPU ms a step (2 cores; benchmarks/RESULTS.md, session 2026-12-18 night): Jacobi 63.7 / 798; two-level with
#: 1,443 aggregates (2h cells) 21.6 / 782, with 239: 31.9 / 560. At dp 0.004 (165,642 fluid rows; session
#: 2026-12-21) 256 / 512 / 1,024 / 2,048 aggregates: 59.3 / 50.6 / 46.3 / 37.9 iterations, 9.63 / 8.30 / 7.53 /
#: 7.45 s a step. On the CPU the dense coarse product (n_c^2 a component) is paid against the fine rows' work,
#: so the CPU's size follows the fluid: one aggregate per CPU_ROWS_PER_AGGREGATE unknowns (260 at dp 0.008, 2,048 at
#: 0.004), within [CPU_MIN, AUTO_MAX["cuda"]]. On a GPU the product is one bandwidth-bound launch (16 MB at 2048)
#: and launches count, so the fewest iterations should win there (benchmarks/gpu_session.sh precond measures 2048
#: against 512).
AUTO_MAX = {"cuda": 2048}
CPU_ROWS_PER_AGGREGATE = 80
CPU_MIN = 256


def auto_coarse_max(n_fluid: int, cuda: bool) -> int:
    """The most aggregates of solver.linear.coarse_max = 0 (auto): CUDA's 2048; on the CPU n_fluid / 80 within
    [256, 2048] (below 256 the product costs next to nothing)."""
    if cuda:
        return AUTO_MAX["cuda"]
    return int(min(max(n_fluid // CPU_ROWS_PER_AGGREGATE, CPU_MIN), AUTO_MAX["cuda"]))


#: coarse_lag = -1 (auto): steps from a refresh's assembly to the install of its inverse. On CUDA the host inverts
#: while the device steps on: one float64 inversion of 2,048^2 took 0.52 s on a 2-core CPU (numpy), so two take
#: about a second there and a few tenths on a GPU machine's 16 cores, some hundred steps at the 3 ms a step the
#: issue-12 target needs; 400 steps leave room for a slow host and stay under coarse_every (a stale inverse cost
#: no iterations over 400 and 2,000 steps, above). On the CPU the host's cores are the device's: it waits. The
#: first refresh of a run (no coarse operator live yet) is installed at once whatever the lag: waiting for it
#: costs less than hundreds of steps on Jacobi.
AUTO_LAG = {"cuda": 400, "cpu": 0}


def occupied_cells(x0: np.ndarray, cell: float) -> tuple[int, np.ndarray]:
    """The number of cells of width ``cell`` [m] that hold points x0 (M, 3) [m] (all >= 0) and each point's cell
    (int64 (M,)), numbered in the cells' lexicographic order: np.unique(cell_indices(x0, cell), axis=0,
    return_inverse=True), from one int64 key a cell (mixed radix over the three indices, which orders keys as the
    rows), 1-D unique being far cheaper than unique rows: 0.47 s against 8.5 s a call at 1.4M points on a 2-core
    CPU (a refresh at 2.75M particles, 1.4M of them fluid, took 8 s on the GPU machine's host)."""
    c = cell_indices(x0, cell)
    m = c.max(axis=0) + 1
    key = (c[:, 0] * m[1] + c[:, 1]) * m[2] + c[:, 2]
    uniq, inv = np.unique(key, return_inverse=True)
    return int(uniq.shape[0]), inv.reshape(-1)


def invert_coarse(ac: np.ndarray, mc: np.ndarray, theta_last: float, symmetric: bool):
    """The transposed inverses of A_c(theta) = M_c + (theta / theta_last)(A_c - M_c) for theta = 1/2 and 1
    (float64; ``ac`` the coarse operator assembled at theta_last, ``mc`` the coarse mass, diagonal). Returns
    (inverses or None, why not, host seconds); pure numpy, so it may run in a worker thread."""
    t0 = time.perf_counter()
    if symmetric:  # CG: A is symmetric there; its coarse operator to rounding: keep M^-1 symmetric
        ac = 0.5 * (ac + ac.T)
    inverses = []
    try:
        for th in (0.5, 1.0):
            ainv = np.linalg.inv(mc + (th / theta_last) * (ac - mc))
            if not np.isfinite(ainv).all():
                raise np.linalg.LinAlgError("non-finite inverse")
            inverses.append(np.ascontiguousarray(ainv.T))  # stored transposed: entry (I, J) at [J, I]
    except np.linalg.LinAlgError as e:
        return None, f"the coarse operator of {ac.shape[0]} aggregates is singular: {e}", time.perf_counter() - t0
    return inverses, "", time.perf_counter() - t0


@dataclass
class _Pending:
    """A refresh between its assembly (at ``step``) and the install of its inverses."""

    step: int
    nc: int
    cell: float
    future: object = None   # concurrent.futures.Future of invert_coarse, or None when ``result`` is set
    result: tuple | None = None

    def get(self):
        if self.result is None:
            self.result = self.future.result()
            self.future = None
        return self.result


class TwoLevel:
    """The coarse part of the preconditioner of one ViscousSolver (``linear``)."""

    def __init__(self, linear, cfg):
        m = linear.model
        dev = m.device
        self.linear, self.model = linear, m
        self.cell = float(cfg.coarse_cell) * m.h  # [m]
        cuda = wp.get_device(dev).is_cuda
        #: most aggregates (solver.linear.coarse_max; auto: auto_coarse_max)
        self.nc_max = int(cfg.coarse_max) or auto_coarse_max(m.n_fluid, cuda)
        self.every = int(cfg.coarse_every)
        lag = int(cfg.coarse_lag)
        #: steps from a refresh's assembly to the install of its inverses (solver.linear.coarse_lag; auto: AUTO_LAG)
        self.lag = AUTO_LAG["cuda" if cuda else "cpu"] if lag < 0 else lag
        #: int32 (N,) aggregate of each row (-1: not an unknown fluid row)
        self.agg = wp.full(m.n, -1, dtype=wp.int32, device=dev)
        #: int32 (N,) the aggregates of the refresh whose inverses are being computed (-1: none); per particle, so
        #: a re-sort between the assembly and the install permutes it with the rows (solve/reorder.py)
        self.agg_next = wp.full(m.n, -1, dtype=wp.int32, device=dev)
        self._pending: _Pending | None = None
        self._pool: ThreadPoolExecutor | None = None
        #: int32 (n_boundary,) the wall mirror row of each wall particle at the last assembly (-1: dry)
        self.mirror_of = wp.full(max(m.n_boundary, 1), -1, dtype=wp.int32, device=dev)
        #: float32 (nc_max, nc_max) A_c^-1 [1/kg], transposed (ainv[J, I] is entry (I, J)), for theta = 1/2
        #: and 1; two-dimensional, so that no length can be taken for a per-particle array's (solve/reorder.py)
        self.ainv = {0.5: wp.zeros((self.nc_max, self.nc_max), dtype=float, device=dev),
                     1.0: wp.zeros((self.nc_max, self.nc_max), dtype=float, device=dev)}
        #: float64 (nc_max, nc_max) [kg] the assembly buffer of A_c
        self._ac = wp.zeros((self.nc_max, self.nc_max), dtype=wp.float64, device=dev)
        self.nc = wp.zeros(1, dtype=wp.int32, device=dev)
        #: vec3 (nc_max, 1) P^T v [kg m/s] and (A_c^-1 - D_c^-1) P^T v [m/s]; float32 (nc_max, 1) D_c [kg] of the
        #: latest assembly (coarse_diag); two-dimensional like ainv (sph/two_level.py)
        self.rc = wp.zeros((self.nc_max, 1), dtype=wp.vec3, device=dev)
        self.yc = wp.zeros((self.nc_max, 1), dtype=wp.vec3, device=dev)
        self.dc = wp.zeros((self.nc_max, 1), dtype=float, device=dev)
        #: columns a thread of coarse_product sums (CUDA: many threads a row, 32 columns each: each column is a
        #: load in the thread's chain, and at 128 columns the product ran at the memory latency, 26 us a launch
        #: of 1,443 aggregates on an H100 against 14 us at 32 (profile_step.py, benchmarks/RESULTS.md,
        #: 2026-12-21); CPU: one thread a row)
        self.chunk = 32 if cuda else self.nc_max
        self.parts = -(-self.nc_max // self.chunk)
        #: host counters: step the last refresh began (-1: never; one that failed included), refreshes installed,
        #: coarse size, cell [m]
        self.refreshed_at = -1
        self.refreshes = 0
        #: host wall time [s] the chunk ends spent on refreshes so far (the device idle meanwhile: assembly,
        #: transfers, and the inversions or the wait for them), and the inversions' own host time [s] (in a
        #: worker thread while the device steps on where lag > 0)
        self.refresh_seconds = 0.0
        self.invert_seconds = 0.0
        self.n_coarse = 0
        self.h_coarse = self.cell
        #: theta of the latest assembly of the ELL rows (set by ViscousSolver.solve; None: no solve yet)
        self.theta = None

    # -- in the solve (launches only) ---------------------------------------------------------
    def prepare(self, theta: float):
        """After the solve's assembly: D_c of its Jacobi diagonal (coarse_diag); records theta for a refresh."""
        m, lin = self.model, self.linear
        self.theta = float(theta)  # the latest assembly's (a refresh reads its rows)
        self.dc.zero_()
        wp.launch(K2.coarse_diag, dim=lin.n_rows, device=m.device, inputs=[self.agg, m.kind, lin.active, lin.dinv],
                  outputs=[self.dc])

    def apply(self, v, z, theta: float, rz=None):
        """z += P (A_c^-1 - D_c^-1)(theta) P^T v (z holds D^-1 v: sph/two_level.py); ``rz`` (CG): the
        reduction slots that get the coarse part of v . M^-1 v."""
        m, lin = self.model, self.linear
        wp.launch(K2.coarse_restrict, dim=lin.n_rows, device=m.device,
                  inputs=[self.agg, m.kind, lin.active, v, self.yc], outputs=[self.rc])
        self.finish(z, theta, rz)

    def finish(self, z, theta: float, rz=None):
        """apply's work after the restriction (rc = P^T v, yc = 0: coarse_restrict or the fused BiCGSTAB's
        bicg_p_restrict / bicg_s_restrict): the coarse product and z += P yc."""
        m, lin = self.model, self.linear
        th = 0.5 if theta < 0.75 else 1.0
        # split over CPU threads by coarse row (each row its own sum, one thread: the atomic add is a store)
        lin.rows.launch(K2.coarse_product, self.nc_max * self.parts,
                        inputs=[self.ainv[th], self.dc, self.nc, self.nc_max, self.chunk, self.rc], outputs=[self.yc])
        lin.rows.launch(K2.coarse_prolong, lin.n_rows,
                        inputs=[self.agg, m.kind, lin.active, self.yc, 0 if rz is None else 1],
                        outputs=[self.rc, z, lin.acc if rz is None else rz], vector=True)

    # -- between chunks (host) ------------------------------------------------------------------
    def due(self, steps: int) -> bool:
        """A refresh may start: a solve has run, none is in flight, coarse_every steps since the last began."""
        if self.theta is None or self._pending is not None:
            return False
        return self.refreshed_at < 0 or steps - self.refreshed_at >= self.every

    def at_chunk_end(self, state, steps: int, semi_implicit: bool):
        """The refresh's host work at the end of a chunk (``steps`` done so far). After a semi-implicit chunk
        (its last solve's rows are numbered as the fluid is now) a due refresh begins: new aggregates from the
        positions of ``state``, A_c assembled from the latest rows on the device and copied to the host, its
        inversion started (in a worker thread where lag > 0). The inverses of a refresh begun ``lag`` or more
        steps ago are installed first (waiting for them if need be) together with its aggregates, so with
        lag >= coarse_every a refresh is always in flight and they begin every lag steps (rounded up to a
        chunk end). The first refresh of a run (no coarse operator live) is installed at once. Which chunk end
        installs them depends on step counts only, so a run is the same however long the inversion takes, and
        a checkpoint holds a refresh in flight (checkpoint_arrays)."""
        def ripe():  # the first refresh (nothing live) at once
            lag = self.lag if self.n_coarse else 0
            return self._pending is not None and steps >= self._pending.step + lag

        if not (ripe() or (semi_implicit and self.due(steps))):
            return
        wp.synchronize_device(self.model.device)  # the chunk's own device time is not the refresh's
        t0 = time.perf_counter()
        try:
            if ripe():
                self._install()
            if semi_implicit and self.due(steps):
                self._begin(state, steps)
                if ripe():  # lag 0, or the first refresh
                    self._install()
        finally:
            self.refresh_seconds += time.perf_counter() - t0

    def settle(self):
        """Install a refresh in flight now, whatever the lag (benchmarks: a timed window that starts with the
        preconditioner of its warm-up live)."""
        if self._pending is not None:
            t0 = time.perf_counter()
            self._install()
            self.refresh_seconds += time.perf_counter() - t0

    def _begin(self, state, steps: int):
        """Aggregates and A_c of a refresh; its inversion started. On a failure (no unknowns, too many cells) no
        refresh begins and the preconditioner stays as it was (the next chunk end tries again)."""
        m, lin = self.model, self.linear
        n = m.n_fluid
        x = state.x.numpy()[:n]
        unknown = (m.kind.numpy()[:n] == FLUID) & (state.active.numpy()[:n] != 0)
        idx = np.nonzero(unknown)[0]
        if idx.size == 0 or not np.isfinite(x[idx]).all():
            return
        cell = self.cell
        x0 = x[idx] - x[idx].min(axis=0)  # cells counted from the fluid's corner (build/particles.py cell_indices)
        for _ in range(64):
            nc, inv = occupied_cells(x0, cell)
            if nc <= self.nc_max:
                break
            cell *= 1.05 * (nc / self.nc_max) ** (1.0 / 3.0)
        if nc > self.nc_max:
            log.warning("two-level preconditioner: %d aggregates after growing the cells, more than %d; kept the "
                        "previous coarse operator", nc, self.nc_max)
            return
        agg = np.full(m.n, -1, np.int32)
        agg[idx] = inv.astype(np.int32)
        # the rows of the latest assembly, summed by the new aggregates (into agg_next: the live agg changes only
        # with the inverses that match it)
        self.agg_next.assign(agg)
        self.mirror_of.fill_(-1)
        if lin.implicit_walls:
            wp.launch(K2.coarse_mirror_index, dim=max(m.n_boundary, 1), device=m.device,
                      inputs=[lin.wet_rows, lin.n_wet, m.n_fluid], outputs=[self.mirror_of])
        self._ac.zero_()
        wp.launch(K2.coarse_assemble, dim=n, device=m.device,
                  inputs=[self.agg_next, lin.cols, lin.vals, lin.count, lin.k_max, lin.wcols, lin.wvals, lin.wcount,
                          lin.k_wall, lin.ss, self.mirror_of, lin.bcols, lin.bvals, lin.bcount, lin.k_b, lin.ss_b,
                          m.n_fluid, lin.wall_diag, m.mass, m.kind, state.active],
                  outputs=[self._ac])
        ac = self._ac.numpy()[:nc, :nc].copy()
        mc = np.diag(np.bincount(agg[idx], weights=m.mass.numpy()[idx].astype(np.float64), minlength=nc))
        args = (ac, mc, self.theta, lin.method == "cg")
        self.refreshed_at = int(steps)
        if self.lag == 0:
            self._pending = _Pending(steps, nc, cell, result=invert_coarse(*args))
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lavastruct-coarse")
            self._pending = _Pending(steps, nc, cell, future=self._pool.submit(invert_coarse, *args))

    def _install(self):
        """The pending refresh's aggregates and inverses made live (all or nothing)."""
        pend, self._pending = self._pending, None
        inverses, why, seconds = pend.get()
        self.invert_seconds += seconds
        if inverses is None:  # a preconditioner, not the answer: keep the previous one
            log.warning("two-level preconditioner: the refresh begun at step %d installs nothing (%s); kept the "
                        "previous coarse operator", pend.step, why)
            return
        wp.copy(self.agg, self.agg_next)
        self._set_inverses(pend.nc, inverses)
        self.refreshes += 1
        self.n_coarse = pend.nc
        self.h_coarse = pend.cell

    def _set_inverses(self, nc: int, inverses):
        """Upload the transposed inverses (theta = 1/2, then 1; (nc, nc) each) into the padded device arrays and
        the coarse size."""
        for th, a in zip((0.5, 1.0), inverses):
            full = np.zeros((self.nc_max, self.nc_max), np.float32)
            full[:nc, :nc] = a
            self.ainv[th].assign(full)
        self.nc.assign(np.array([nc], np.int32))

    # -- checkpoints -------------------------------------------------------------------------------
    def checkpoint_arrays(self) -> dict:
        """The live aggregates and inverses, and those of a refresh in flight (its inversion waited for): a run
        resumed from them installs it at the chunk end the uninterrupted run does."""
        nc = self.n_coarse
        pend = self._pending
        # a refresh in flight: its step, size (0: its inversion failed, it will install nothing but holds off the
        # next one until its install step, as in the uninterrupted run) and cell
        inverses = None if pend is None else pend.get()[0]
        p_step, p_nc = (-1, 0) if pend is None else (pend.step, 0 if inverses is None else pend.nc)
        out = dict(coarse_counters=np.array([self.refreshed_at, self.refreshes, nc,
                                             -1 if self.theta is None else self.theta, self.h_coarse,
                                             p_step, p_nc, 0.0 if pend is None else pend.cell], np.float64))
        if nc:
            out["coarse_agg"] = self.agg.numpy()
            for th, name in ((0.5, "coarse_ainv_half"), (1.0, "coarse_ainv_one")):
                out[name] = self.ainv[th].numpy()[:nc, :nc].copy()
        if p_nc:  # float32, as installed (_set_inverses)
            out["coarse_next_agg"] = self.agg_next.numpy()
            out["coarse_next_ainv_half"], out["coarse_next_ainv_one"] = (a.astype(np.float32) for a in inverses)
        return out

    def _checked(self, arrays: dict, prefix: str, nc: int, path: str):
        """(agg, [inverse at 1/2, at 1]) of a checkpoint, refused (SceneError) when they do not fit this scene."""
        from ..errors import SceneError

        agg = arrays.get(f"{prefix}agg")
        inv = [arrays.get(f"{prefix}ainv_{k}") for k in ("half", "one")]
        ok = agg is not None and agg.shape == (self.model.n,) and all(a is not None and a.shape == (nc, nc)
                                                                        for a in inv)
        if ok:
            nf = self.model.n_fluid
            ok = bool(np.all(agg[nf:] == -1) and agg.min() >= -1 and agg.max() < nc)
        if not ok:
            raise SceneError(f"{path}: the two-level preconditioner's arrays ({prefix}agg, {prefix}ainv_*) do not "
                             f"fit this scene ({self.model.n} particles, {nc} aggregates); cannot resume")
        return agg.astype(np.int32), inv

    def restore(self, arrays: dict, path=""):
        """Load ``checkpoint_arrays``' output. A checkpoint without them (Jacobi, or before the first refresh)
        leaves the preconditioner as built; one of more aggregates than this device's coarse_max (a CUDA run
        resumed on the CPU) starts again from Jacobi with a refresh due (a warning); arrays that do not fit this
        scene are refused."""
        c = arrays.get("coarse_counters")
        if c is None:
            return
        nc = int(c[2])
        pending = c.size >= 8 and c[5] >= 0
        p_nc = int(c[6]) if pending else 0
        big = max(nc, p_nc)
        if big > self.nc_max:
            log.warning("%s: the checkpoint's two-level preconditioner has %d aggregates, more than this run's "
                        "coarse_max %d: it starts again from Jacobi and refreshes after the first chunk", path, big,
                        self.nc_max)
            return
        live = self._checked(arrays, "coarse_", nc, path) if nc else None
        nxt = self._checked(arrays, "coarse_next_", p_nc, path) if p_nc else None
        self.refreshed_at, self.refreshes = int(c[0]), int(c[1])
        self.theta = None if c[3] < 0 else float(c[3])
        self.h_coarse = float(c[4])
        self.n_coarse = nc
        if live is not None:
            self.agg.assign(live[0])
            self._set_inverses(nc, live[1])
        self._pending = None
        self.agg_next.fill_(-1)
        if nxt is not None:
            self.agg_next.assign(nxt[0])
            self._pending = _Pending(int(c[5]), p_nc, float(c[7]), result=(nxt[1], "", 0.0))
        elif pending:  # one whose inversion failed before the checkpoint
            why = "its inversion failed before the checkpoint"
            self._pending = _Pending(int(c[5]), 0, float(c[7]), result=(None, why, 0.0))
