"""Jacobi-preconditioned conjugate gradient for the implicit viscous systems, on Warp arrays.

The three velocity components are solved at once (one matrix, a vec3 per particle, separate
alpha/beta per component). The loop is ``wp.capture_while`` on a device-side condition, so a
step that contains solves can be captured in a CUDA graph: no host synchronisation; on the
CPU the same loop reads the condition each iteration.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..effects import implicit_walls
from ..sph import two_level as K2
from ..sph import viscous_implicit as K
from ..sph.rows import row_blocks
from .threads import Private, RowLauncher, host_count

EPS32 = float(np.finfo(np.float32).eps)

#: preset -> (relative tolerance, stop on stagnation)
PRESETS = {
    # the smallest reachable residual: iterate until 10 iterations gain < 1% (float32 floor)
    "optimal": (1.0e-12, True),
    # the source's "customized" threshold: machine epsilon of float32
    "customized": (EPS32, False),
}


def neighbour_slots(h_factor: float) -> int:
    """ELL width: lattice points within the 2h support, with margin for compression."""
    r = 2.0 * h_factor
    n = int(math.ceil(r))
    g = np.arange(-n, n + 1)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    inside = int(np.count_nonzero(X**2 + Y**2 + Z**2 < r * r))
    return int(math.ceil(1.5 * inside / 8.0) * 8)


class ViscousSolver:
    """Solves (I - theta dt V) u = b for the fluid unknowns, V the Morris operator.

    Wall particles enter either with a known (lagged) velocity — the matrix is symmetric
    positive definite and CG solves it — or, with ``implicit_walls`` (assembled operator and a
    no-slip model), with their mirrored velocity as a function of the unknowns: the matrix is
    then non-symmetric and BiCGSTAB solves it. Owns its work arrays (allocated once);
    ``solve`` only launches kernels.
    """

    def __init__(self, model, cfg, wet=None, rows=None):
        dev = model.device
        n = model.n
        self.model = model
        #: launches of the row kernels (solve/threads.py): split over CPU threads, one launch on CUDA
        self.rows = rows if rows is not None else RowLauncher(dev)
        self.cuda = wp.get_device(dev).is_cuda
        #: the Krylov reductions of the products and of CG's x, r update summed over thread blocks before their
        #: atomic adds (sph/viscous_implicit.py apply_assembled_blocks, cg_update_xr_blocks; CUDA), else one add a
        #: row (the CPU, whose launches run in parts)
        self.blocks = self.cuda
        #: the rows the unknown-only kernels are launched over: the fluid rows [0, n_fluid) (the model's
        #: layout, fluid first), so the Krylov loop's cost follows the fluid, not the boundary; the boundary
        #: rows of the Krylov vectors are never written and stay zero from allocation
        self.n_rows = model.n_fluid
        #: int32 (N,) the active flags of the State being solved (set by ``solve``)
        self.active = None
        #: int32 (N,) 1 for a particle with fluid within its support at the solve's stage (solver's
        #: fluid.mark_wet); dry wall particles skip the mirror's neighbour loop. None: all wet
        self.wet = wet if wet is not None else wp.ones(model.n, dtype=wp.int32, device=dev)
        self.operator = cfg.operator
        if cfg.preset == "custom":
            self.tol, self.stagnation = cfg.tolerance, False
        else:
            self.tol, self.stagnation = PRESETS[cfg.preset]
        self.max_iter = cfg.max_iterations
        noslip = model.scene.solver.noslip
        self.implicit_walls = implicit_walls(model.scene)  # the effect table's rule (lavastruct/effects.py)
        self.method = "bicgstab" if self.implicit_walls else "cg"
        self.noslip_code = {"none": 0, "adami2012": 1, "morris1997": 2}[noslip]
        slots = neighbour_slots(model.h / model.dp)
        self.k_max = slots if self.operator == "assembled" else 1
        self.k_wall = slots if self.implicit_walls else 0
        self.k_b = slots if self.implicit_walls else 0
        #: index step between the slots of an ELL row (sph/viscous_implicit.py ell_row_stride): 1 on the CPU (a
        #: row contiguous, read in order by its one thread), N on CUDA (slot e of every row together, so that a
        #: warp's consecutive rows read one contiguous run per slot)
        self.ss = n if wp.get_device(dev).is_cuda else 1
        z = lambda k, dt: wp.zeros(max(k, 1), dtype=dt, device=dev)  # noqa: E731
        self.cols, self.vals = z(n * self.k_max, wp.int32), z(n * self.k_max, float)
        self.wcols, self.wvals, self.wcount = z(n * self.k_wall, wp.int32), z(n * self.k_wall, float), z(n, wp.int32)
        #: the implicit wall mirror's rows, one per wet wall particle (row t for wet_rows[t]): n_boundary rows,
        #: slot stride ss_b (1 on the CPU, n_boundary on CUDA)
        nbr = max(model.n_boundary, 1)
        self.ss_b = nbr if wp.get_device(dev).is_cuda else 1
        self.bcols, self.bvals = z(nbr * self.k_b, wp.int32), z(nbr * self.k_b, float)
        self.bcount = z(nbr if self.implicit_walls else 1, wp.int32)
        #: int32 (n_boundary,) the wet wall rows of the last assembly, the first n_wet of them (implicit walls)
        self.wet_rows = z(model.n_boundary if self.implicit_walls else 1, wp.int32)
        self.n_wet = z(1, wp.int32)
        #: number the wet wall rows by a prefix sum of the wet mask over the boundary rows (wet_slot, int32
        #: (n_boundary,)) instead of an atomic count, so that wall_mirror_assemble can split over CPU threads
        #: (solve/threads.py); CUDA keeps the count, one launch without the scan
        self.compact_wet = self.implicit_walls and not wp.get_device(dev).is_cuda and model.n_boundary > 0
        self.wet_slot = z(model.n_boundary if self.compact_wet else 1, wp.int32)
        self._wet_boundary = self.wet[model.n_fluid:] if self.compact_wet else None
        self.known = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.sb = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.count = wp.zeros(n, dtype=wp.int32, device=dev)
        self.wall_diag = wp.zeros(n, dtype=float, device=dev)
        self.wall_rhs = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.dinv = wp.zeros(n, dtype=float, device=dev)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=dev)
        self.r = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.z = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.p = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.ap = wp.zeros(n, dtype=wp.vec3, device=dev)
        if self.method == "bicgstab":
            self.rhat, self.vv, self.s_, self.t_, self.phat, self.shat = (
                wp.zeros(n, dtype=wp.vec3, device=dev) for _ in range(6))
            self.sc = wp.zeros(4, dtype=wp.vec3d, device=dev)
        self.acc = wp.zeros((K.N_Q, K.N_SLOTS), dtype=wp.vec3d, device=dev)
        #: BiCGSTAB with its scalar steps folded into the vector kernels (sph/viscous_implicit.py bicg_*_fused:
        #: 8 launches an iteration instead of 10), on CUDA, where a one-thread launch costs a full one; the second
        #: product of an iteration then accumulates into acc_t
        self.fused = self.method == "bicgstab" and wp.get_device(dev).is_cuda
        self.acc_t = wp.zeros((K.N_Q, K.N_SLOTS) if self.method == "bicgstab" else (1, 1), dtype=wp.vec3d,
                              device=dev)
        self.rz = wp.zeros(1, dtype=wp.vec3d, device=dev)
        self.bb = wp.zeros(1, dtype=wp.vec3d, device=dev)
        self.alpha = wp.zeros(1, dtype=wp.vec3d, device=dev)
        self.beta = wp.zeros(1, dtype=wp.vec3d, device=dev)
        self.iters = wp.zeros(1, dtype=wp.int32, device=dev)
        self.cond = wp.zeros(1, dtype=wp.int32, device=dev)
        self.rel = wp.zeros(1, dtype=wp.float64, device=dev)
        self.best = wp.zeros(2, dtype=wp.float64, device=dev)
        #: [solves, iterations, max iterations, not converged, last rel. residual, max rel. residual]
        self.stats = wp.zeros(6, dtype=wp.float64, device=dev)
        #: per-solve (iterations, relative residual), a ring of 2 solves x 4 sync intervals
        self.history = wp.zeros((8 * model.scene.solver.sync_interval + 8, 2), dtype=wp.float64, device=dev)
        self._read = 0
        #: the coarse part of the preconditioner (solve/coarse.py; None: Jacobi alone)
        self.coarse = None
        if cfg.preconditioner == "two_level":
            from .coarse import TwoLevel

            self.coarse = TwoLevel(self, cfg)

    def mirror_apply(self, u, sb):
        """sb = s_b(u) = sum_f w_bf u_f of the wet wall particles (the implicit mirror of the last assembly)."""
        m = self.model
        # over the wet rows only where their count is free to read (CPU: the dry threads cost 40% of a product
        # of dam_break_viscous), else over every boundary row, bounded on the device
        n_wet = host_count(self.n_wet)
        # rounded up to 512 rows (the kernel bounds t < n_wet itself), so that the recorded launches of a few
        # row counts serve a whole run (solve/threads.py)
        nb = max(m.n_boundary, 1)
        self.rows.launch(K.wall_mirror_apply, nb if n_wet is None else min(nb, -(-n_wet // 512) * 512),
                         inputs=[self.wet_rows, self.n_wet, self.bcols, self.bvals, self.bcount, self.k_b, self.ss_b,
                                 u],
                         outputs=[sb])

    # -- one product y = A u, accumulating w . y and y . y ------------------------------------
    def _apply(self, nb, x, rho, mu, dt, theta, u, w, y, acc=None):
        """y = A u, accumulating w . y and y . y into ``acc`` (default self.acc)."""
        m = self.model
        acc = self.acc if acc is None else acc
        if self.operator == "assembled":
            if self.implicit_walls:
                self.mirror_apply(u, self.sb)
            args = [self.cols, self.vals, self.count, self.k_max, self.wcols, self.wvals, self.wcount, self.k_wall,
                    self.ss, self.sb, self.wall_diag, m.mass, m.kind, self.active, u, w]
            if self.blocks:  # CUDA: the reductions summed over blocks first (one launch, whole blocks)
                wp.launch(K.apply_assembled_blocks, dim=row_blocks(self.n_rows, True), device=m.device,
                          inputs=args, outputs=[y, acc, self.n_rows])
            else:
                self.rows.launch(K.apply_assembled, self.n_rows, inputs=args, outputs=[y, acc])
        else:
            wp.launch(K.apply_matrix_free, dim=m.n, device=m.device,
                      inputs=[nb, m.params, x, rho, m.mass, m.kind, self.active, mu, dt, theta,
                              self.wall_diag, u, w], outputs=[y, acc])

    def solve(self, nb, x, rho, mu, v_known, active, dt, theta, b, u):
        """Solve in place: ``u`` holds the initial guess on entry and the solution on exit.

        nb: the stage's neighbour search (sph/neighbours.py Neighbours: the HashGrid built on ``x`` and its
        list); x [m], rho [kg/m^3], mu [Pa s] of the stage the operator
        is evaluated at; v_known [m/s] the stage's wall-particle velocities (used when walls are
        lagged); active int32 (N,) of the step's state_in; dt [s] device array; theta [-] fraction
        of dt (1/2 predictor, 1 corrector); b [m/s] right-hand side.
        """
        m = self.model
        self.active = active
        dev = m.device
        store = 1 if self.operator == "assembled" else 0
        if self.implicit_walls:
            args = [nb, m.params, x, m.kind, self.active, m.v_wall, m.wall_nd, self.noslip_code, self.k_b, self.ss_b]
            if self.compact_wet:
                wp.utils.array_scan(self._wet_boundary, self.wet_slot, inclusive=False)
                self.rows.launch(K.wall_mirror_assemble, m.n, inputs=args,
                                 outputs=[self.bcols, self.bvals, self.bcount, self.known,
                                          Private(self.overflow, "sum"), self.wet, self.wet_rows, self.n_wet, 1,
                                          self.wet_slot, m.n_fluid])
            else:
                self.n_wet.zero_()
                wp.launch(K.wall_mirror_assemble, dim=m.n, device=dev, inputs=args,
                          outputs=[self.bcols, self.bvals, self.bcount, self.known, self.overflow, self.wet,
                                   self.wet_rows, self.n_wet, 0, self.wet_slot, m.n_fluid, self.rows.rows(m.n)])
            v_known = self.known
        self.rows.launch(K.assemble_viscous, m.n,
                         inputs=[nb, m.params, x, rho, m.mass, m.kind, self.active, mu, v_known, dt, theta, store,
                                 self.k_max, self.k_wall, self.ss],
                         outputs=[self.cols, self.vals, self.count, self.wcols, self.wvals, self.wcount,
                                  self.wall_diag, self.wall_rhs, self.dinv, Private(self.overflow, "sum")])
        if self.coarse is not None:
            self.coarse.prepare(theta)  # D_c of this assembly; its theta for a refresh
        self._apply(nb, x, rho, mu, dt, theta, u, u, self.ap)
        self.acc.zero_()
        stag = 1 if self.stagnation else 0
        if self.method == "cg":
            self._cg(nb, x, rho, mu, dt, theta, b, u, stag)
        else:
            self._bicgstab(nb, x, rho, mu, dt, theta, b, u, stag)
        wp.launch(K.cg_record, dim=1, device=dev, inputs=[self.iters, self.rel, self.tol, stag],
                  outputs=[self.stats, self.history])

    def _cg(self, nb, x, rho, mu, dt, theta, b, u, stag):
        m, dev = self.model, self.model.device
        wp.launch(K.cg_init, dim=self.n_rows, device=dev,
                  inputs=[b, self.wall_rhs, m.mass, self.dinv, m.kind, self.active, self.ap],
                  outputs=[self.r, self.z, self.p, self.acc])
        cz = self.coarse
        if cz is not None:  # z = M^-1 r with the coarse part; p = z
            cz.apply(self.r, self.z, theta, rz=self.acc)
            wp.copy(self.p, self.z, count=self.n_rows)
        wp.launch(K.cg_start, dim=1, device=dev, inputs=[self.acc, self.rz, self.bb],
                  outputs=[self.iters, self.cond, self.best])

        def body():
            self._apply(nb, x, rho, mu, dt, theta, self.p, self.p, self.ap)
            wp.launch(K.cg_alpha, dim=1, device=dev, inputs=[self.acc, self.rz], outputs=[self.alpha])
            xr_args = [self.alpha, self.p, self.ap, self.dinv, m.kind, self.active, u, self.r, self.z, self.acc]
            if self.blocks:  # CUDA: the reductions summed over blocks first (sph/viscous_implicit.py)
                wp.launch(K.cg_update_xr_blocks, dim=row_blocks(self.n_rows, True), device=dev,
                          inputs=xr_args + [self.n_rows])
            else:
                wp.launch(K.cg_update_xr, dim=self.n_rows, device=dev, inputs=xr_args)
            if cz is not None:
                cz.apply(self.r, self.z, theta, rz=self.acc)
            wp.launch(K.cg_beta, dim=1, device=dev,
                      inputs=[self.acc, self.rz, self.bb, self.beta, self.tol, self.max_iter, stag],
                      outputs=[self.iters, self.cond, self.rel, self.best])
            wp.launch(K.cg_update_p, dim=self.n_rows, device=dev, inputs=[self.beta, self.z, m.kind, self.active],
                      outputs=[self.p])

        wp.capture_while(self.cond, body)

    def _bicgstab(self, nb, x, rho, mu, dt, theta, b, u, stag):
        m, dev = self.model, self.model.device
        self.rows.launch(K.bicg_init, self.n_rows, inputs=[b, self.wall_rhs, m.mass, m.kind, self.active, self.ap],
                         outputs=[self.r, self.rhat, self.p, self.vv, self.acc], vector=True)
        wp.launch(K.bicg_start, dim=1, device=dev, inputs=[self.acc, self.sc, self.bb],
                  outputs=[self.iters, self.cond, self.best])

        cz = self.coarse

        def body_fused():
            if cz is None:
                self.rows.launch(K.bicg_p, self.n_rows,
                                 inputs=[self.sc, self.r, self.vv, self.dinv, m.kind, self.active],
                                 outputs=[self.p, self.phat], vector=True)
            else:  # the restriction in the vector kernel: 10 launches an iteration instead of 12
                wp.launch(K2.bicg_p_restrict, dim=self.n_rows, device=dev,
                          inputs=[self.sc, self.r, self.vv, self.dinv, m.kind, self.active, cz.agg],
                          outputs=[self.p, self.phat, cz.yc, cz.rc])
                cz.finish(self.phat, theta)
            self._apply(nb, x, rho, mu, dt, theta, self.phat, self.rhat, self.vv)
            if cz is None:
                wp.launch(K.bicg_s_fused, dim=self.n_rows, device=dev,
                          inputs=[self.acc, self.sc, self.r, self.vv, self.dinv, m.kind, self.active],
                          outputs=[self.s_, self.shat])
            else:
                wp.launch(K2.bicg_s_restrict, dim=self.n_rows, device=dev,
                          inputs=[self.acc, self.sc, self.r, self.vv, self.dinv, m.kind, self.active, cz.agg],
                          outputs=[self.s_, self.shat, cz.yc, cz.rc])
                cz.finish(self.shat, theta)
            self._apply(nb, x, rho, mu, dt, theta, self.shat, self.s_, self.t_, self.acc_t)
            wp.launch(K.bicg_xr_fused, dim=row_blocks(self.n_rows, self.cuda), device=dev,
                      inputs=[self.acc_t, self.sc, self.phat, self.shat, self.s_, self.t_, self.rhat, m.kind,
                              self.active], outputs=[u, self.r, self.acc, self.n_rows])
            wp.launch(K.bicg_check_fused, dim=K.N_SLOTS, device=dev,
                      inputs=[self.acc, self.acc_t, self.sc, self.bb, self.tol, self.max_iter, stag],
                      outputs=[self.iters, self.cond, self.rel, self.best])

        def body():
            self.rows.launch(K.bicg_p, self.n_rows, inputs=[self.sc, self.r, self.vv, self.dinv, m.kind, self.active],
                             outputs=[self.p, self.phat], vector=True)
            if cz is not None:
                cz.apply(self.p, self.phat, theta)
            self._apply(nb, x, rho, mu, dt, theta, self.phat, self.rhat, self.vv)
            wp.launch(K.bicg_alpha, dim=1, device=dev, inputs=[self.acc, self.sc])
            self.rows.launch(K.bicg_s, self.n_rows, inputs=[self.sc, self.r, self.vv, self.dinv, m.kind, self.active],
                             outputs=[self.s_, self.shat], vector=True)
            if cz is not None:
                cz.apply(self.s_, self.shat, theta)
            self._apply(nb, x, rho, mu, dt, theta, self.shat, self.s_, self.t_)
            wp.launch(K.bicg_omega, dim=1, device=dev, inputs=[self.acc, self.sc])
            self.rows.launch(K.bicg_xr, self.n_rows,
                             inputs=[self.sc, self.phat, self.shat, self.s_, self.t_, self.rhat, m.kind, self.active],
                             outputs=[u, self.r, self.acc], vector=True)
            wp.launch(K.bicg_check, dim=1, device=dev,
                      inputs=[self.acc, self.sc, self.bb, self.tol, self.max_iter, stag],
                      outputs=[self.iters, self.cond, self.rel, self.best])

        wp.capture_while(self.cond, body_fused if self.fused else body)

    def read_history(self) -> np.ndarray:
        """(k, 2) iterations and relative residual of each solve since the last call (host read)."""
        done = int(self.stats.numpy()[0])
        h = self.history.numpy()
        rows = h.shape[0]
        new = range(max(self._read, done - rows), done)
        self._read = done
        return np.array([h[k % rows] for k in new]).reshape(-1, 2)

    def read_stats(self) -> dict:
        s = self.stats.numpy()
        solves = max(s[0], 1.0)
        return dict(solves=int(s[0]), iterations=int(s[1]), mean_iterations=float(s[1] / solves),
                    max_iterations=int(s[2]), not_converged=int(s[3]), last_residual=float(s[4]),
                    max_residual=float(s[5]), ell_overflow=int(self.overflow.numpy()[0]), tolerance=self.tol,
                    method=self.method)
