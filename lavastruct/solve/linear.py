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

from ..sph import viscous_implicit as K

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

    Owns its work arrays (allocated once); ``solve`` only launches kernels.
    """

    def __init__(self, model, active, cfg):
        dev = model.device
        n = model.n
        self.model = model
        self.active = active
        self.operator = cfg.operator
        if cfg.preset == "custom":
            self.tol, self.stagnation = cfg.tolerance, False
        else:
            self.tol, self.stagnation = PRESETS[cfg.preset]
        self.max_iter = cfg.max_iterations
        self.k_max = neighbour_slots(model.h / model.dp) if self.operator == "assembled" else 1
        self.cols = wp.zeros(n * self.k_max, dtype=wp.int32, device=dev)
        self.vals = wp.zeros(n * self.k_max, dtype=float, device=dev)
        self.count = wp.zeros(n, dtype=wp.int32, device=dev)
        self.wall_diag = wp.zeros(n, dtype=float, device=dev)
        self.wall_rhs = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.dinv = wp.zeros(n, dtype=float, device=dev)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=dev)
        self.r = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.z = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.p = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.ap = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.acc = wp.zeros((4, K.N_SLOTS), dtype=wp.vec3d, device=dev)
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

    # -- one product y = A u ---------------------------------------------------------------
    def _apply(self, grid, x, rho, mu, dt, theta, u, y):
        m = self.model
        if self.operator == "assembled":
            wp.launch(K.apply_assembled, dim=m.n, device=m.device,
                      inputs=[self.cols, self.vals, self.count, self.k_max, self.wall_diag, m.mass, m.kind,
                              self.active, u], outputs=[y, self.acc])
        else:
            wp.launch(K.apply_matrix_free, dim=m.n, device=m.device,
                      inputs=[grid.id, m.params, x, rho, m.mass, m.kind, self.active, mu, dt, theta,
                              self.wall_diag, u], outputs=[y, self.acc])

    def solve(self, grid, x, rho, mu, v_known, dt, theta, b, u):
        """Solve in place: ``u`` holds the initial guess on entry and the solution on exit.

        grid: HashGrid built on ``x``; x [m], rho [kg/m^3], mu [Pa s] of the stage the operator
        is evaluated at; v_known [m/s] wall velocities (read at boundary particles); dt [s]
        device array; theta [-] fraction of dt (1/2 predictor, 1 corrector); b [m/s] right-hand side.
        """
        m = self.model
        dev = m.device
        store = 1 if self.operator == "assembled" else 0
        wp.launch(K.assemble_viscous, dim=m.n, device=dev,
                  inputs=[grid.id, m.params, x, rho, m.mass, m.kind, self.active, mu, v_known, dt, theta, store,
                          self.k_max],
                  outputs=[self.cols, self.vals, self.count, self.wall_diag, self.wall_rhs, self.dinv, self.overflow])
        self._apply(grid, x, rho, mu, dt, theta, u, self.ap)
        self.acc.zero_()
        wp.launch(K.cg_init, dim=m.n, device=dev,
                  inputs=[b, self.wall_rhs, m.mass, self.dinv, m.kind, self.active, self.ap],
                  outputs=[self.r, self.z, self.p, self.acc])
        wp.launch(K.cg_start, dim=1, device=dev, inputs=[self.acc, self.rz, self.bb],
                  outputs=[self.iters, self.cond, self.best])

        def body():
            self._apply(grid, x, rho, mu, dt, theta, self.p, self.ap)
            wp.launch(K.cg_alpha, dim=1, device=dev, inputs=[self.acc, self.rz], outputs=[self.alpha])
            wp.launch(K.cg_update_xr, dim=m.n, device=dev,
                      inputs=[self.alpha, self.p, self.ap, self.dinv, m.kind, self.active],
                      outputs=[u, self.r, self.z, self.acc])
            wp.launch(K.cg_beta, dim=1, device=dev,
                      inputs=[self.acc, self.rz, self.bb, self.beta, self.tol, self.max_iter,
                              1 if self.stagnation else 0],
                      outputs=[self.iters, self.cond, self.rel, self.best])
            wp.launch(K.cg_update_p, dim=m.n, device=dev, inputs=[self.beta, self.z, m.kind, self.active],
                      outputs=[self.p])

        wp.capture_while(self.cond, body)
        wp.launch(K.cg_record, dim=1, device=dev,
                  inputs=[self.iters, self.rel, self.tol, 1 if self.stagnation else 0], outputs=[self.stats])

    def read_stats(self) -> dict:
        s = self.stats.numpy()
        solves = max(s[0], 1.0)
        return dict(solves=int(s[0]), iterations=int(s[1]), mean_iterations=float(s[1] / solves),
                    max_iterations=int(s[2]), not_converged=int(s[3]), last_residual=float(s[4]),
                    max_residual=float(s[5]), ell_overflow=int(self.overflow.numpy()[0]), tolerance=self.tol)
