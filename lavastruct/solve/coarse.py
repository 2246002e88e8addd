"""The two-level preconditioner of the implicit viscous solves (``solver.linear.preconditioner = "two_level"``).

Jacobi alone leaves the smooth error of (I - theta dt V) u = b to the Krylov loop: the smallest eigenvalue
of D^-1 A is about 1 / (1 + theta dt sum_j c_ij), so the iterations grow like the square root of dt nu / h^2
(BiCGSTAB, crucible at the cap: 18 per solve at dp 0.016, 43 at dp 0.008). A coarse space of aggregates
removes that part: M^-1 = D^-1 + P (A_c^-1 - D_c^-1) P^T, A_c = P^T A P, D_c = P^T D P (kernels, derivation
and references: sph/two_level.py).
Measured on the crucible at the cap, dp 0.008: 11 iterations instead of 43 for the same corrector system
(benchmarks/RESULTS.md, session 2026-12-18 night).

How it is kept out of the step (no host work inside a step, CUDA-graph safe):

- Aggregates are the cells of side H = ``coarse_cell`` h of the unknown fluid rows at a refresh (H grown until
  there are at most ``coarse_max`` of them); ``agg`` int32 (N,) holds each row's aggregate (-1: not an
  unknown). It is a per-particle array, so a re-sort of the fluid (solve/reorder.py) permutes it with the rows.
- A_c is assembled on the device from the ELL rows of the latest solve (a corrector, theta = 1, its dt),
  copied to the host and inverted there (float64), less D_c^-1, at a refresh: at the start of a chunk, every
  ``coarse_every`` steps (and first after the first step: until then A_c^-1 is zero and the preconditioner is
  Jacobi). Between refreshes the particles move and the operator changes, and A_c^-1 is that of the refresh:
  the preconditioner is fixed within every solve (so BiCGSTAB is unchanged) and a little staler each step,
  which costs iterations, never accuracy (every solve still meets its tolerance).
- The coarse operator of the predictor (theta = 1/2) follows from the corrector's: every term of A but the
  mass is proportional to theta dt, so A_c(theta) = M_c + theta (A_c(1) - M_c), M_c = P^T M P, and D_c alike.
- Every launch has fixed dimensions (n_c read from the device), so the graphs recorded before a refresh
  stay valid after it.

Memory: 2 coarse inverses of coarse_max^2 float32, one float64 assembly buffer of the same size, 4 B a
particle (agg) and 4 B a boundary particle (mirror_of): 48 MB at coarse_max = 2048.
"""

from __future__ import annotations

import logging

import numpy as np
import warp as wp

from ..sph import two_level as K2
from ..sph.kernels import FLUID

log = logging.getLogger("lavastruct")

#: coarse_max = 0 (auto). The crucible at the cap, dp 0.008 (20,832 fluid rows), BiCGSTAB iterations a solve
#: and CPU ms a step (2 cores; benchmarks/RESULTS.md): Jacobi 31.4 / 1159; two-level with 1,443 aggregates
#: (2h cells) 10.4 / 1200, 499: 15.4 / 846, 239: 16.8 / 748. On the CPU the dense coarse product (n_c^2 a
#: component) costs as much as the iterations it saves at n_c ~ 1,400; on a GPU it is one bandwidth-bound
#: launch (16 MB at 2048) and the launches an iteration count, so the fewest iterations win.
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
        #: float32 (nc_max^2,) A_c^-1 - D_c^-1 [1/kg] column-major (leading dimension nc_max), theta = 1/2 and 1
        self.ainv = {0.5: wp.zeros(self.nc_max * self.nc_max, dtype=float, device=dev),
                     1.0: wp.zeros(self.nc_max * self.nc_max, dtype=float, device=dev)}
        self._ac = wp.zeros(self.nc_max * self.nc_max, dtype=wp.float64, device=dev)
        self.nc = wp.zeros(1, dtype=wp.int32, device=dev)
        #: vec3 (nc_max,) P^T v [kg m/s] and A_c^-1 P^T v [m/s]
        self.rc = wp.zeros(self.nc_max, dtype=wp.vec3, device=dev)
        self.yc = wp.zeros(self.nc_max, dtype=wp.vec3, device=dev)
        #: columns a thread of coarse_product sums (CUDA: many threads a row; CPU: one)
        self.chunk = 128 if cuda else self.nc_max
        self.parts = -(-self.nc_max // self.chunk)
        #: host counters: step of the last refresh (-1: never), refreshes, coarse size, cell [m]
        self.refreshed_at = -1
        self.refreshes = 0
        self.n_coarse = 0
        self.h_coarse = self.cell
        #: theta of the latest assembly of the ELL rows (set by ViscousSolver.solve; None: no solve yet)
        self.theta = None

    # -- in the solve (launches only) ---------------------------------------------------------
    def apply(self, v, z, theta: float, rz=None):
        """z += P (A_c^-1 - D_c^-1)(theta) P^T v (z holds D^-1 v: sph/two_level.py); ``rz`` (CG): the
        reduction slots that get the coarse part of v . M^-1 v."""
        m, lin = self.model, self.linear
        th = 0.5 if theta < 0.75 else 1.0
        wp.launch(K2.coarse_restrict, dim=lin.n_rows, device=m.device,
                  inputs=[self.agg, m.kind, lin.active, v, self.yc], outputs=[self.rc])
        # split over CPU threads by coarse row (each row its own sum, one thread: the atomic add is a store)
        lin.rows.launch(K2.coarse_product, self.nc_max * self.parts,
                        inputs=[self.ainv[th], self.nc, self.nc_max, self.chunk, self.rc], outputs=[self.yc])
        lin.rows.launch(K2.coarse_prolong, lin.n_rows,
                        inputs=[self.agg, m.kind, lin.active, self.yc, 0 if rz is None else 1],
                        outputs=[self.rc, z, lin.acc if rz is None else rz], vector=True)

    # -- between chunks (host) ------------------------------------------------------------------
    def due(self, steps: int) -> bool:
        if self.theta is None:
            return False
        return self.refreshed_at < 0 or steps - self.refreshed_at >= self.every

    def refresh(self, state, steps: int):
        """New aggregates from the positions of ``state`` and A_c^-1 from the latest assembled rows (host)."""
        m, lin = self.model, self.linear
        n = m.n_fluid
        x = state.x.numpy()[:n]
        unknown = (m.kind.numpy()[:n] == FLUID) & (state.active.numpy()[:n] != 0)
        agg = np.full(m.n, -1, np.int32)
        idx = np.nonzero(unknown)[0]
        if idx.size == 0:
            return
        cell = self.cell
        for _ in range(64):
            keys = np.floor((x[idx] - x[idx].min(axis=0)) / cell).astype(np.int64)
            uniq, inv = np.unique(keys, axis=0, return_inverse=True)
            if uniq.shape[0] <= self.nc_max:
                break
            cell *= 1.05 * (uniq.shape[0] / self.nc_max) ** (1.0 / 3.0)
        nc = int(uniq.shape[0])
        agg[idx] = inv.reshape(-1).astype(np.int32)
        self.agg.assign(agg)
        self.mirror_of.fill_(-1)
        if lin.implicit_walls:
            wp.launch(K2.coarse_mirror_index, dim=max(m.n_boundary, 1), device=m.device,
                      inputs=[lin.wet_rows, lin.n_wet, m.n_fluid], outputs=[self.mirror_of])
        self._ac.zero_()
        wp.launch(K2.coarse_assemble, dim=n, device=m.device,
                  inputs=[self.agg, lin.cols, lin.vals, lin.count, lin.k_max, lin.wcols, lin.wvals, lin.wcount,
                          lin.k_wall, lin.ss, self.mirror_of, lin.bcols, lin.bvals, lin.bcount, lin.k_b, lin.ss_b,
                          m.n_fluid, lin.wall_diag, m.mass, m.kind, state.active, self.nc_max],
                  outputs=[self._ac])
        ac = self._ac.numpy().reshape(self.nc_max, self.nc_max)[:nc, :nc]
        mass = m.mass.numpy()[:n]
        mc = np.bincount(agg[idx], weights=mass[idx].astype(np.float64), minlength=nc)
        a1 = ac - np.diag(mc)  # the theta dt part of the latest assembly
        dinv = lin.dinv.numpy()[:n]  # 1 / D of the latest assembly (assemble_viscous), D = M + theta dt (...)
        dc = np.bincount(agg[idx], weights=1.0 / dinv[idx].astype(np.float64), minlength=nc)
        out = {}
        try:
            for th in (0.5, 1.0):
                ath = np.diag(mc) + (th / self.theta) * a1
                # A_c^-1 - D_c^-1: the coarse space's share of D^-1 taken out (module docstring)
                inv = np.linalg.inv(ath) - np.diag(1.0 / (mc + (th / self.theta) * (dc - mc)))
                inv_t = inv.T  # column-major: entry (I, J) at J * nc_max + I
                full = np.zeros((self.nc_max, self.nc_max), np.float32)
                full[:nc, :nc] = inv_t
                out[th] = full
        except np.linalg.LinAlgError as e:  # keep the last inverses (or Jacobi): a preconditioner, not the answer
            log.warning("two-level preconditioner: the coarse operator (%d aggregates) is singular (%s); kept "
                        "the previous one", nc, e)
            return
        for th, full in out.items():
            self.ainv[th].assign(full.reshape(-1))
        self.nc.assign(np.array([nc], np.int32))
        self.refreshed_at = int(steps)
        self.refreshes += 1
        self.n_coarse = nc
        self.h_coarse = cell

    # -- checkpoints -------------------------------------------------------------------------------
    def checkpoint_arrays(self) -> dict:
        nc = self.n_coarse
        out = dict(coarse_counters=np.array([self.refreshed_at, self.refreshes, nc,
                                             -1 if self.theta is None else self.theta, self.h_coarse], np.float64))
        if nc:
            out["coarse_agg"] = self.agg.numpy()
            for th, name in ((0.5, "coarse_ainv_half"), (1.0, "coarse_ainv_one")):
                out[name] = self.ainv[th].numpy().reshape(self.nc_max, self.nc_max)[:nc, :nc].copy()
        return out

    def restore(self, arrays: dict, path=""):
        """Load ``checkpoint_arrays``' output; a checkpoint without them (Jacobi, or before the first refresh)
        leaves the preconditioner as built (Jacobi until its first refresh)."""
        from ..errors import SceneError

        c = arrays.get("coarse_counters")
        if c is None:
            return
        nc = int(c[2])
        agg = arrays.get("coarse_agg")
        if nc > self.nc_max or (nc and (agg is None or agg.shape != (self.model.n,) or
                                        arrays.get("coarse_ainv_one", np.zeros(0)).shape != (nc, nc))):
            raise SceneError(f"{path}: the two-level preconditioner's arrays do not fit this scene ({nc} aggregates, "
                             f"at most {self.nc_max}); cannot resume")
        self.refreshed_at, self.refreshes = int(c[0]), int(c[1])
        self.theta = None if c[3] < 0 else float(c[3])
        self.h_coarse = float(c[4])
        self.n_coarse = nc
        if nc:
            self.agg.assign(arrays["coarse_agg"].astype(np.int32))
            for th, name in ((0.5, "coarse_ainv_half"), (1.0, "coarse_ainv_one")):
                full = np.zeros((self.nc_max, self.nc_max), np.float32)
                full[:nc, :nc] = arrays[name]
                self.ainv[th].assign(full.reshape(-1))
            self.nc.assign(np.array([nc], np.int32))
