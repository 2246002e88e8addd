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
  copied to the host and inverted there (float64) at a refresh: at the end of a chunk, every
  ``coarse_every`` steps (the first after the first chunk: until then A_c^-1 is zero and the preconditioner
  is Jacobi). Between refreshes the particles move and the operator changes, and A_c^-1 is that of the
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
buffer of the same size, 4 B a particle (agg) and 4 B a boundary particle (mirror_of): 64 MB at
coarse_max = 2048 (256, the CPU's: 1 MB).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import warp as wp

from ..build.particles import cell_indices
from ..sph import two_level as K2
from ..sph.kernels import FLUID

log = logging.getLogger("lavastruct")

#: coarse_max = 0 (auto). The crucible at the cap, dp 0.008 (20,832 fluid rows), BiCGSTAB iterations a step and
#: CPU ms a step (2 cores; benchmarks/RESULTS.md, session 2026-12-18 night): Jacobi 63.7 / 798; two-level with
#: 1,443 aggregates (2h cells) 21.6 / 782, with 239: 31.9 / 560. On the CPU the dense coarse product (n_c^2 a
#: component) costs about what the iterations it saves cost at n_c ~ 1,400; on a GPU it is one bandwidth-bound
#: launch (16 MB at 2048) and the launches an iteration count, so the fewest iterations should win there
#: (benchmarks/gpu_session.sh precond measures 2048 against 512).
AUTO_MAX = {"cuda": 2048, "cpu": 256}


class TwoLevel:
    """The coarse part of the preconditioner of one ViscousSolver (``linear``)."""

    def __init__(self, linear, cfg):
        m = linear.model
        dev = m.device
        self.linear, self.model = linear, m
        self.cell = float(cfg.coarse_cell) * m.h  # [m]
        cuda = wp.get_device(dev).is_cuda
        #: most aggregates (solver.linear.coarse_max; auto: AUTO_MAX of the device)
        self.nc_max = int(cfg.coarse_max) or AUTO_MAX["cuda" if cuda else "cpu"]
        self.every = int(cfg.coarse_every)
        #: int32 (N,) aggregate of each row (-1: not an unknown fluid row)
        self.agg = wp.full(m.n, -1, dtype=wp.int32, device=dev)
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
        #: columns a thread of coarse_product sums (CUDA: many threads a row; CPU: one)
        self.chunk = 128 if cuda else self.nc_max
        self.parts = -(-self.nc_max // self.chunk)
        #: host counters: step of the last refresh (-1: never), refreshes, coarse size, cell [m]
        self.refreshed_at = -1
        self.refreshes = 0
        #: host wall time [s] of the refreshes so far (device work included: the host reads wait for it)
        self.refresh_seconds = 0.0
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
        if self.theta is None:
            return False
        return self.refreshed_at < 0 or steps - self.refreshed_at >= self.every

    def refresh(self, state, steps: int):
        """New aggregates from the positions of ``state`` and A_c^-1 from the latest assembled rows (host). On a
        failure (no unknowns, too many cells, a singular or non-finite coarse operator) the preconditioner stays
        as it was, aggregates and inverses together."""
        t0 = time.perf_counter()
        try:
            self._refresh(state, steps)
        finally:
            self.refresh_seconds += time.perf_counter() - t0

    def _refresh(self, state, steps: int):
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
            uniq, inv = np.unique(cell_indices(x0, cell), axis=0, return_inverse=True)
            if uniq.shape[0] <= self.nc_max:
                break
            cell *= 1.05 * (uniq.shape[0] / self.nc_max) ** (1.0 / 3.0)
        nc = int(uniq.shape[0])
        if nc > self.nc_max:
            log.warning("two-level preconditioner: %d aggregates after growing the cells, more than %d; kept the "
                        "previous coarse operator", nc, self.nc_max)
            return
        agg = np.full(m.n, -1, np.int32)
        agg[idx] = inv.reshape(-1).astype(np.int32)
        # the rows of the latest assembly, summed by the new aggregates (into a scratch copy of agg: the live one
        # changes only with the inverses that match it)
        agg_dev = wp.array(agg, dtype=wp.int32, device=m.device)
        self.mirror_of.fill_(-1)
        if lin.implicit_walls:
            wp.launch(K2.coarse_mirror_index, dim=max(m.n_boundary, 1), device=m.device,
                      inputs=[lin.wet_rows, lin.n_wet, m.n_fluid], outputs=[self.mirror_of])
        self._ac.zero_()
        wp.launch(K2.coarse_assemble, dim=n, device=m.device,
                  inputs=[agg_dev, lin.cols, lin.vals, lin.count, lin.k_max, lin.wcols, lin.wvals, lin.wcount,
                          lin.k_wall, lin.ss, self.mirror_of, lin.bcols, lin.bvals, lin.bcount, lin.k_b, lin.ss_b,
                          m.n_fluid, lin.wall_diag, m.mass, m.kind, state.active],
                  outputs=[self._ac])
        ac = self._ac.numpy()[:nc, :nc]
        if lin.method == "cg":  # A is symmetric there; its coarse operator to rounding: keep M^-1 symmetric
            ac = 0.5 * (ac + ac.T)
        mc = np.diag(np.bincount(agg[idx], weights=m.mass.numpy()[idx].astype(np.float64), minlength=nc))
        inverses = []
        try:
            for th in (0.5, 1.0):
                ainv = np.linalg.inv(mc + (th / self.theta) * (ac - mc))
                if not np.isfinite(ainv).all():
                    raise np.linalg.LinAlgError("non-finite inverse")
                inverses.append(ainv.T)  # stored transposed: entry (I, J) at [J, I]
        except np.linalg.LinAlgError as e:  # a preconditioner, not the answer: keep the previous one
            log.warning("two-level preconditioner: the coarse operator (%d aggregates) is singular (%s); kept "
                        "the previous one", nc, e)
            return
        wp.copy(self.agg, agg_dev)
        self._set_inverses(nc, inverses)
        self.refreshed_at = int(steps)
        self.refreshes += 1
        self.n_coarse = nc
        self.h_coarse = cell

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
        nc = self.n_coarse
        out = dict(coarse_counters=np.array([self.refreshed_at, self.refreshes, nc,
                                             -1 if self.theta is None else self.theta, self.h_coarse], np.float64))
        if nc:
            out["coarse_agg"] = self.agg.numpy()
            for th, name in ((0.5, "coarse_ainv_half"), (1.0, "coarse_ainv_one")):
                out[name] = self.ainv[th].numpy()[:nc, :nc].copy()
        return out

    def restore(self, arrays: dict, path=""):
        """Load ``checkpoint_arrays``' output. A checkpoint without them (Jacobi, or before the first refresh)
        leaves the preconditioner as built; one of more aggregates than this device's coarse_max (a CUDA run
        resumed on the CPU) starts again from Jacobi with a refresh due (a warning); arrays that do not fit this
        scene are refused."""
        from ..errors import SceneError

        c = arrays.get("coarse_counters")
        if c is None:
            return
        nc = int(c[2])
        if nc > self.nc_max:
            log.warning("%s: the checkpoint's two-level preconditioner has %d aggregates, more than this run's "
                        "coarse_max %d: it starts again from Jacobi and refreshes after the first chunk", path, nc,
                        self.nc_max)
            return
        if nc:
            agg = arrays.get("coarse_agg")
            inv = [arrays.get(k) for k in ("coarse_ainv_half", "coarse_ainv_one")]
            ok = agg is not None and agg.shape == (self.model.n,) and all(a is not None and a.shape == (nc, nc)
                                                                            for a in inv)
            if ok:
                nf = self.model.n_fluid
                ok = bool(np.all(agg[nf:] == -1) and agg.min() >= -1 and agg.max() < nc)
            if not ok:
                raise SceneError(f"{path}: the two-level preconditioner's arrays (coarse_agg, coarse_ainv_*) do not "
                                 f"fit this scene ({self.model.n} particles, {nc} aggregates); cannot resume")
        self.refreshed_at, self.refreshes = int(c[0]), int(c[1])
        self.theta = None if c[3] < 0 else float(c[3])
        self.h_coarse = float(c[4])
        self.n_coarse = nc
        if nc:
            self.agg.assign(agg.astype(np.int32))
            self._set_inverses(nc, inv)
