"""Probes (``[[probe]]`` tables, effect ``probes``): pressure, velocity and free-surface height
sampled on the device at instant t^n of a step, into a ring buffer the host reads at its syncs.

Formulas
- Point probes (pressure, velocity): Shepard-normalised SPH interpolation over the active fluid
  particles j, the SPH summation interpolant (Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543,
  eq. 2.1) divided by its zeroth moment (Shepard 1968, Proc. 23rd ACM Natl. Conf. 517), which is what
  DualSPHysics' MeasureTool (Crespo et al. 2015, Comput. Phys. Commun. 187:204) and GPUSPH's test
  points compute:
      A(x) = sum_j A_j V_j W(|x - x_j|) / sum_j V_j W(|x - x_j|),   V_j = m_j / rho_j,
  A = p [Pa] or v [m/s]; W the solver's Wendland C2 kernel (``kernels.wendland_w`` with the
  unrenormalised alpha_d, the kernel of the density and Shepard sums). The denominator
      coverage(x) = sum_j V_j W(|x - x_j|)
  is the kernel-weighted fluid fraction: 1 inside the fluid, ~0.5 on a flat wall or a flat free
  surface (half the support is filled), 0 in air. A dry probe (coverage < 0.1) reads 0.
- Height gauges: on the vertical line through (x, y), the levels z_l = z0 + l dz, dz = dp/4, l = 0, 1, ...
  up to the domain top; the free-surface elevation is the highest z_l with coverage(x, y, z_l) >= 0.5 (the
  kernel-sum threshold of MeasureTool's elevation: a flat free surface sits where the support is half
  full), reported as the height h = z - z0 [m] and the elevation z [m]; h = 0 (z = z0) if no level qualifies.

Sampling (no host read in a step: a step stays capturable in a CUDA graph). ``ProbeSampler.after_rates``
at stage 0, with the neighbour grid just built on x^n: ``probe_place`` puts each probe at its position
(a body probe from its body's pose, Newton's ``body_q`` of the coupling extension) and decides on the
device whether it is due (interval = 0: every step; else t^n >= next_t, then next_t = the first multiple
of interval after t^n); ``probe_point`` / ``probe_height_levels`` sum the kernels; ``probe_finish`` writes
row ``count % R`` of the ring and advances ``count``. The host (Simulation.run) reads the rows written since
its last sync with ``read`` and resets ``count``.

Arrays (P probes in scene order, R = solver.sync_interval rows):
  quantity int32 (P,) Q_*; body int32 (P,) body index or -1; pos_local vec3 (P,) [m] world position
  (fixed probe) or position in Newton's body frame (body probe); interval float64 (P,) [s];
  next_t float64 (P,) [s]; xw vec3 (P,) [m] current world position; due int32 (P,) 0/1;
  level int32 (P,) highest wet level of a height gauge (-1 none); count int32 (P,) rows since the last read;
  ring_t float64 (P, R) [s] t^n of the row; ring_value vec3 (P, R): (p [Pa], 0, 0), (vx, vy, vz) [m/s] or
  (h [m], 0, 0); ring_coverage float32 (P, R) [-] (height: at z0); ring_elevation float32 (P, R) [m]
  (height gauges; 0 otherwise).
"""

from __future__ import annotations

import logging

import numpy as np
import warp as wp

from ..effects import Effect
from ..solve.integrators import Extension
from .kernels import SphParams, wendland_w
from .neighbours import (Neighbours, ShepardSums, active_fluid, make_neighbour_sum,
                         neighbour_pair, particle_fields, wrap_periodic)

#: Effect ``probes`` (measurement only: reads the state at t^n, writes nothing the flow sees); step hooks:
#: ProbeSampler below.
EFFECT = Effect("probes", "Shepard-normalised SPH interpolation (Shepard 1968; Monaghan 1992 eq. 2.1) at [[probe]] "
                "points, free-surface height from the kernel-sum threshold 0.5 (as DualSPHysics' MeasureTool, "
                "Crespo et al. 2015, Comput. Phys. Commun. 187:204)",
                ("x", "v", "rho", "p", "mass", "active"), (),
                lambda sc: _probe_kernels(sc),
                runtime="lavastruct.sph.probes:ProbeSampler",
                active=lambda sc: bool(getattr(sc, "probe", None)))


def _probe_kernels(scene) -> tuple[str, ...]:
    """The kernels of the scene's probes: placement, point sums if any point probe, height levels if
    any gauge, the ring row."""
    q = {p.quantity for p in scene.probe}
    return (("probe_place",) + (("probe_point",) if q & {"pressure", "velocity"} else ())
            + (("probe_height_levels",) if "height" in q else ()) + ("probe_finish",))


log = logging.getLogger("lavastruct")

Q_PRESSURE = wp.constant(0)
Q_VELOCITY = wp.constant(1)
Q_HEIGHT = wp.constant(2)
QUANTITIES = {"pressure": 0, "velocity": 1, "height": 2}
UNITS = {"pressure": "Pa", "velocity": "m/s", "height": "m"}

DRY_COVERAGE = wp.constant(0.1)     # below it a point probe reads 0 (dry)
SURFACE_COVERAGE = wp.constant(0.5)  # free surface of a height gauge (MeasureTool's kernel-sum threshold)

vec5 = wp.types.vector(length=5, dtype=wp.float32)
ShepardFields = particle_fields("mass", "rho", "p", "v")


@wp.func(inline=True)
def shepard_pair(P: SphParams, pf: ShepardFields, a: int, s: ShepardSums, j: int, rij: wp.vec3, r2: float):
    vw = pf.mass[j] / pf.rho[j] * wendland_w(wp.sqrt(r2), P.h, P.alpha_d)
    s.sw += vw
    s.sf += pf.p[j] * vw
    s.sv += pf.v[j] * vw
    return s


_shepard_sums = make_neighbour_sum(shepard_pair, active_fluid, neighbour_pair)


@wp.func
def shepard_sums(nb: Neighbours, P: SphParams, xp: wp.vec3, x: wp.array(dtype=wp.vec3),
                 v: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float), p: wp.array(dtype=float),
                 mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32)):
    """(sum V_j W, sum p_j V_j W, sum v_j V_j W) over the active fluid particles within 2h of xp, periodic
    images included (V_j = m_j / rho_j [m^3], W [1/m^3]): the numerators and the denominator of the
    Shepard interpolant (module docstring)."""
    fields = ShepardFields(x=x, kind=kind, active=active, mass=mass, rho=rho, p=p, v=v)
    s = _shepard_sums(nb, P, fields, -1, xp, P.support, 0, ShepardSums())
    return vec5(s.sw, s.sf, s.sv[0], s.sv[1], s.sv[2])


@wp.kernel
def probe_place(P: SphParams, t: wp.array(dtype=wp.float64), body: wp.array(dtype=wp.int32),
                pos_local: wp.array(dtype=wp.vec3), body_q: wp.array(dtype=wp.transform),
                interval: wp.array(dtype=wp.float64), next_t: wp.array(dtype=wp.float64),
                xw: wp.array(dtype=wp.vec3), due: wp.array(dtype=wp.int32), level: wp.array(dtype=wp.int32)):
    """Probe i at t^n: world position (x = X_b pos_local for a body probe, X_b the body's pose, wrapped along
    periodic axes like coupling/kernels.py body_place) and the due flag (every step, or once t^n reached
    next_t; relative tolerance 1e-9 of the interval for the float32 time steps summed into t)."""
    i = wp.tid()
    xp = pos_local[i]
    b = body[i]
    if b >= 0:
        xp = wrap_periodic(wp.transform_point(body_q[b], xp), P)
    xw[i] = xp
    iv = interval[i]
    d_ = int(1)
    if iv > wp.float64(0.0):
        if t[0] < next_t[i] - wp.float64(1.0e-9) * iv:
            d_ = 0
    due[i] = d_
    level[i] = -1


@wp.kernel
def probe_point(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                rho: wp.array(dtype=float), p: wp.array(dtype=float), mass: wp.array(dtype=float),
                kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), quantity: wp.array(dtype=wp.int32),
                xw: wp.array(dtype=wp.vec3), due: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                rows: int, ring_value: wp.array2d(dtype=wp.vec3), ring_coverage: wp.array2d(dtype=float),
                ring_elevation: wp.array2d(dtype=float)):
    """Pressure / velocity probe i (when due): Shepard interpolant p(x) or v(x) and the coverage
    sum_j V_j W into row count % rows; 0 when dry (coverage < 0.1)."""
    i = wp.tid()
    qk = quantity[i]
    if qk == Q_HEIGHT or due[i] == 0:
        return
    s = shepard_sums(nb, P, xw[i], x, v, rho, p, mass, kind, active)
    cov = s[0]
    val = wp.vec3(0.0, 0.0, 0.0)
    if cov >= DRY_COVERAGE:
        if qk == Q_PRESSURE:
            val = wp.vec3(s[1] / cov, 0.0, 0.0)
        else:
            val = wp.vec3(s[2] / cov, s[3] / cov, s[4] / cov)
    row = count[i] % rows
    ring_value[i, row] = val
    ring_coverage[i, row] = cov
    ring_elevation[i, row] = 0.0


@wp.kernel
def probe_height_levels(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                        rho: wp.array(dtype=float), p: wp.array(dtype=float), mass: wp.array(dtype=float),
                        kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                        quantity: wp.array(dtype=wp.int32), xw: wp.array(dtype=wp.vec3), due: wp.array(dtype=wp.int32),
                        dz: float, count: wp.array(dtype=wp.int32), rows: int, level: wp.array(dtype=wp.int32),
                        ring_coverage: wp.array2d(dtype=float)):
    """Height gauge i, level l (one thread each): coverage at z_l = z0 + l dz (dz = dp/4) up to the domain
    top; the highest level with coverage >= 0.5 wins (atomic max). Level 0 stores its coverage (the
    wetness of the gauge's foot) in the ring."""
    i, lev = wp.tid()
    if quantity[i] != Q_HEIGHT or due[i] == 0:
        return
    x0 = xw[i]
    z = x0[2] + float(lev) * dz
    if lev > 0 and z > P.hi[2]:
        return
    s = shepard_sums(nb, P, wp.vec3(x0[0], x0[1], z), x, v, rho, p, mass, kind, active)
    if lev == 0:
        ring_coverage[i, count[i] % rows] = s[0]
    if s[0] >= SURFACE_COVERAGE:
        wp.atomic_max(level, i, lev)


@wp.kernel
def probe_finish(t: wp.array(dtype=wp.float64), quantity: wp.array(dtype=wp.int32), xw: wp.array(dtype=wp.vec3),
                 due: wp.array(dtype=wp.int32), level: wp.array(dtype=wp.int32), dz: float,
                 interval: wp.array(dtype=wp.float64), rows: int, next_t: wp.array(dtype=wp.float64),
                 count: wp.array(dtype=wp.int32), ring_t: wp.array2d(dtype=wp.float64),
                 ring_value: wp.array2d(dtype=wp.vec3), ring_elevation: wp.array2d(dtype=float)):
    """Close the row of a due probe: t^n; a height gauge's h = level dz [m] (0 if no wet level) and
    elevation z0 + h [m]; count += 1; next_t = (floor(t^n / interval) + 1) interval (the next multiple)."""
    i = wp.tid()
    if due[i] == 0:
        return
    row = count[i] % rows
    tn = t[0]
    ring_t[i, row] = tn
    if quantity[i] == Q_HEIGHT:
        h = float(0.0)
        if level[i] >= 0:
            h = float(level[i]) * dz
        xi = xw[i]
        ring_value[i, row] = wp.vec3(h, 0.0, 0.0)
        ring_elevation[i, row] = xi[2] + h
    count[i] = count[i] + 1
    iv = interval[i]
    if iv > wp.float64(0.0):
        next_t[i] = (wp.floor(tn / iv + wp.float64(1.0e-9)) + wp.float64(1.0)) * iv


class ProbeSampler(Extension):
    """The ``probes`` effect: device-side sampling of every [[probe]] at t^n (see the module docstring)."""

    is_probe_sampler = True

    def __init__(self, model, state, work):
        self.model = model
        scene = model.scene
        dev = model.device
        self.probes = list(scene.probe)
        self.names = [pr.name for pr in self.probes]
        self.n = len(self.probes)
        self.rows = int(scene.solver.sync_interval)
        self.dz = 0.25 * model.dp
        by_name = {b.name: b for b in model.bodies}
        quantity, body, local = [], [], []
        for pr in self.probes:
            x0 = np.asarray(pr.position, float)
            quantity.append(QUANTITIES[pr.quantity])
            if pr.body:
                b = by_name[pr.body]
                # Newton's body frame at t = 0 is transform(com0, quat0) (coupling/newton_coupling.py):
                # r = R0^T (x0 - com0), so that x(t) = body_q(t) r
                body.append(b.index)
                local.append((x0 - b.com0) @ b.R0)
            else:
                body.append(-1)
                local.append(x0)
        self.has_body_probes = any(k >= 0 for k in body)
        self.has_height = any(q == 2 for q in quantity)
        self.has_point = any(q != 2 for q in quantity)
        d = scene.domain
        self.levels = int(np.ceil((d.hi[2] - d.lo[2]) / self.dz)) + 1  # enough for any z0 inside the domain

        def i32(a):
            return wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=dev)

        self.quantity, self.body = i32(quantity), i32(body)
        self.pos_local = wp.array(np.asarray(local, np.float32).reshape(-1, 3), dtype=wp.vec3, device=dev)
        self.interval = wp.array(np.array([pr.interval for pr in self.probes], np.float64), dtype=wp.float64,
                                 device=dev)
        self.next_t = wp.zeros(self.n, dtype=wp.float64, device=dev)
        self.xw = wp.zeros(self.n, dtype=wp.vec3, device=dev)
        self.due = wp.zeros(self.n, dtype=wp.int32, device=dev)
        self.level = wp.zeros(self.n, dtype=wp.int32, device=dev)
        self.count = wp.zeros(self.n, dtype=wp.int32, device=dev)
        shape = (self.n, self.rows)
        self.ring_t = wp.zeros(shape, dtype=wp.float64, device=dev)
        self.ring_value = wp.zeros(shape, dtype=wp.vec3, device=dev)
        self.ring_coverage = wp.zeros(shape, dtype=float, device=dev)
        self.ring_elevation = wp.zeros(shape, dtype=float, device=dev)
        self._no_pose = wp.zeros(1, dtype=wp.transform, device=dev)
        self._coupling = None  # the coupling extension, for body probes (found on the first step)
        self.lost = 0  # rows overwritten before a read (more steps between two reads than ring rows)

    def _body_q(self, solver):
        if not self.has_body_probes:
            return self._no_pose
        # the coupling extension (coupling.newton) holds the poses; only read here (found once, not per step)
        if self._coupling is None:
            self._coupling = next(e for e in solver.extensions if hasattr(e, "sync_rows"))
        return self._coupling.s0.body_q

    def after_rates(self, solver, stage: int):
        if stage != 0 or self.n == 0:
            return
        m, st = self.model, solver.state_in  # t^n: the step's state_in
        dev = m.device
        x, v, rho, p = solver.stage_arrays(0)
        wp.launch(probe_place, dim=self.n, device=dev,
                  inputs=[m.params, st.t, self.body, self.pos_local, self._body_q(solver), self.interval, self.next_t],
                  outputs=[self.xw, self.due, self.level])
        common = [solver.nb, m.params, x, v, rho, p, m.mass, m.kind, st.active, self.quantity, self.xw, self.due]
        if self.has_point:
            wp.launch(probe_point, dim=self.n, device=dev, inputs=common + [self.count, self.rows],
                      outputs=[self.ring_value, self.ring_coverage, self.ring_elevation])
        if self.has_height:
            wp.launch(probe_height_levels, dim=(self.n, self.levels), device=dev,
                      inputs=common + [self.dz, self.count, self.rows], outputs=[self.level, self.ring_coverage])
        wp.launch(probe_finish, dim=self.n, device=dev,
                  inputs=[st.t, self.quantity, self.xw, self.due, self.level, self.dz, self.interval, self.rows],
                  outputs=[self.next_t, self.count, self.ring_t, self.ring_value, self.ring_elevation])

    # -- host side (syncs) -------------------------------------------------------------------
    def read(self) -> list[dict]:
        """The rows written since the last read, per probe in scene order, oldest first, and reset the
        counters (host read, only at a sync). Each: t (K,) float64 [s]; value (K,) [Pa | m] or (K, 3) [m/s];
        coverage (K,) float32; elevation (K,) float32 [m] (height gauges only)."""
        count = self.count.numpy()
        t, val = self.ring_t.numpy(), self.ring_value.numpy()
        cov, elev = self.ring_coverage.numpy(), self.ring_elevation.numpy()
        out = []
        for i, pr in enumerate(self.probes):  # a loop over probes, not particles
            c = int(count[i])
            if c > self.rows:
                self.lost += c - self.rows
                log.warning("probe %r: %d samples overwritten before the host read them (ring of %d rows)",
                            pr.name, c - self.rows, self.rows)
                idx = (np.arange(self.rows) + c) % self.rows
            else:
                idx = np.arange(c)
            row = dict(t=t[i, idx], coverage=cov[i, idx])
            row["value"] = val[i, idx] if pr.quantity == "velocity" else val[i, idx, 0]
            if pr.quantity == "height":
                row["elevation"] = elev[i, idx]
            out.append(row)
        self.count.zero_()
        return out


__all__ = ["ProbeSampler", "shepard_sums", "probe_place", "probe_point", "probe_height_levels", "probe_finish",
           "UNITS", "QUANTITIES"]
