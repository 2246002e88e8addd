"""Two-way coupling with Newton rigid bodies (effect ``coupling.newton``), staggered.

Every fluid step (hooks of :class:`lavastruct.solve.integrators.Extension`):
  predict   body pose of the half step n*: COM + v dt/2, orientation rotated by w dt/2; body
            particles placed from it into the stage-1 arrays (xh, vh), with the rigid velocity
            v + w x r as v_wall (the boundary pass, the viscous term and the semi-implicit
            right-hand side read it) and their surface normals rotated.
  after_rates(stage 1)
            per body particle the fluid force of the corrector stage: pressure (and, explicit
            scheme, viscous) pair terms equal and opposite to what its fluid neighbours
            received in fluid_rates (kernels.body_loads).
  correct   semi-implicit scheme: add the viscous force of the corrector's implicit solve
            (u^(n+1) of the fluid, the wall velocities and K_ij at n* that the solve used);
            sum per body into force and torque about the COM; relax; write Newton's
            state.body_f ([f, tau], world frame); Newton SolverXPBD advances the bodies by dt in
            ``coupling.substeps`` substeps (contacts with the static shapes and each other); body
            particles placed from the new poses into x, v for the next step; status updated (bit
            mask, lavastruct/motion.py); the interval records of the report accumulated on the
            device (kernels.body_record / wall_record: sums of F dt, T dt, dt, and the step of
            largest |F|), read and reset at each host sync (sync_rows).

Momentum: with relaxation 1 the body receives dt * F(n*) and the fluid -dt * F(n*) in the same
step, so fluid + body momentum changes only by gravity and the reactions of static walls.

Stability of the staggered scheme (added mass): in a weakly compressible fluid the force a
body motion creates within one step is acoustic, not the incompressible added mass: a body
velocity change du raises the pressure on its wetted area A by rho_f c du (acoustic impedance),
so one step feeds back a force rho_f c A du for a time dt, i.e. an added mass
m_a = rho_f c dt A (van Brummelen 2009, J. Appl. Mech. 76:021206: for compressible flow the
added-mass operator scales with dt). The explicit exchange is stable while m_a < 2 m / w, i.e.
with dt = C2 h / c and m = rho_s A L (L the body's thickness normal to A):
    rho_s / rho_f > w C2 h / (2 L)     (relaxation w; C2 = 0.25, h = 1.3 dp: 0.16 w dp / L).
A body four dp thick is stable down to density ratio 0.04; the incompressible added mass
(order rho_f A L_fluid, which makes light bodies unstable in incompressible partitioned
schemes) never enters one step. Under-relaxation w < 1 lowers the bound further and damps
the pressure noise on very light bodies (at the cost of lagging the load by ~1/w steps and
breaking exact momentum exchange); substeps only refine the contact / joint dynamics.

Limits: Newton's step takes dt on the host (``needs_host_dt``). With the dt held over each chunk of
steps between syncs (solver.dt_hold, lavastruct/stepper.py; on by default for coupled scenes on
CUDA) the host value (the solver's ``dt_host``) is that dt and the coupled step is captured in a CUDA
graph; otherwise ``correct`` reads work.dt (one float) per step and the step is not captured. Dummy boundaries
extrapolate wall pressure with gravity only (no body-acceleration term of Adami et al. eq. 27).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..io.layout import Bodies, BodiesWall, Frames
from ..motion import com_poses, thresholds as motion_thresholds
from ..solve.integrators import Extension
from . import kernels as K



#: checkpoint names of Newton's arrays between steps (NewtonCoupling._newton_history)
NEWTON_PREFIX = "newton."


class NewtonCoupling(Extension):
    needs_host_dt = True

    def __init__(self, model, state, work):
        import newton

        self.model, self.work = model, work
        scene = model.scene
        c = scene.coupling
        self.cfg = c
        dev = model.device
        self.bodies = model.bodies
        nb = len(self.bodies)
        self.nb = nb
        self.nbb = model.n_body_particles
        self.start = model.body_start
        self.relax = float(c.relaxation)
        self.substeps = int(c.substeps)

        builder = newton.ModelBuilder(gravity=tuple(float(g) for g in scene.gravity))
        self.joint_of = []
        for b in self.bodies:
            cfg = newton.ModelBuilder.ShapeConfig(density=float(b.density), mu=float(b.cfg.friction),
                                                  restitution=float(b.cfg.restitution))
            X = wp.transform(wp.vec3(*b.com0), wp.quat(*b.quat0))
            j = -1
            if b.mode == "jointed":
                idx = builder.add_link(xform=X, label=b.name)
                j = builder.add_joint_fixed(-1, idx, parent_xform=X, child_xform=wp.transform_identity())
                builder.add_articulation([j])
            else:
                idx = builder.add_body(xform=X, is_kinematic=(b.mode == "fixed"), label=b.name)
            assert idx == b.index
            self.joint_of.append(j)
            if b.shape == "box":
                e = b.half_extents
                builder.add_shape_box(idx, hx=float(e[0]), hy=float(e[1]), hz=float(e[2]), cfg=cfg)
            else:
                mesh = newton.Mesh(b.vertices.astype(np.float32), b.faces.astype(np.int32).flatten())
                # a convex mesh collides as a convex hull (GJK/EPA contact points, two per resting face
                # pair): with the triangle-mesh narrow phase, a dry 3 x 3 stack of resting tiles rocked at
                # 0.01-0.02 rad/s and a top tile jumped 6 mm at t = 0.36 s with no fluid force at all
                # (benchmarks/RESULTS.md, "Wall tiles at rest")
                (builder.add_shape_convex_hull if b.convex else builder.add_shape_mesh)(idx, mesh=mesh, cfg=cfg)
        self.n_static = self._static_shapes(builder, newton) if nb else 0
        self.nm = builder.finalize(device=dev)
        self.s0, self.s1 = self.nm.state(), self.nm.state()
        qd = np.zeros((nb, 6), np.float32)
        qd[:, :3] = [b.cfg.velocity for b in self.bodies]
        self.s0.body_qd.assign(qd)
        self.s1.body_qd.assign(qd)
        self.solver = newton.solvers.SolverXPBD(self.nm, iterations=int(c.iterations),
                                                rigid_contact_relaxation=float(c.contact_relaxation))
        moving = sum(1 for b in self.bodies if b.mode != "fixed")
        self.collide = moving > 0 and (self.n_static > 0 or nb > 1)  # kinematic-only scenes need no contacts
        if self.collide:
            # sticky contact matching keeps a resting contact's points from step to step: a dry 3 x 3 wall of
            # resting tiles drifted 18 um in 2 s and rocked by 0.0004 deg without it, 2.7 um and no
            # measurable tilt with it (benchmarks/RESULTS.md, "Wall tiles at rest")
            self.pipeline = newton.CollisionPipeline(self.nm, contact_matching="sticky")
            self.contacts = self.pipeline.contacts()
        else:
            self.pipeline = self.contacts = None

        com_n = self.nm.body_com.numpy()
        self.mass = np.array([b.mass for b in self.bodies])
        body_of = np.concatenate([np.full(b.n, b.index, np.int32) for b in self.bodies])
        x_rel = np.concatenate([b.x_local - com_n[b.index] for b in self.bodies])
        n_loc = np.concatenate([b.normal_local for b in self.bodies])
        depth = np.concatenate([b.depth for b in self.bodies])

        def v3(a):
            return wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device=dev)

        def i32(a):
            return wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=dev)

        self.body_of, self.x_rel, self.n_loc = i32(body_of), v3(x_rel), v3(n_loc)
        self.depth = wp.array(depth.astype(np.float32), dtype=float, device=dev)
        self.body_force = wp.zeros(self.nbb, dtype=wp.vec3, device=dev)
        z3 = lambda: wp.zeros(nb, dtype=wp.vec3, device=dev)  # noqa: E731
        self.F, self.T_com, self.T_base, self.F_app, self.T_app, self.impulse = z3(), z3(), z3(), z3(), z3(), z3()
        self.p_max = wp.full(nb, -1e30, dtype=float, device=dev)
        self.base_point = v3([b.base_point for b in self.bodies])
        self.com0 = v3([b.com0 for b in self.bodies])
        self.quat0 = wp.array(np.array([b.quat0 for b in self.bodies], np.float32), dtype=wp.quat, device=dev)
        self.dynamic = i32([0 if b.mode == "fixed" else 1 for b in self.bodies])
        self.f_ext = v3([b.cfg.external_force for b in self.bodies])
        self.joint = i32(self.joint_of)
        self.break_force = wp.array(np.array([b.cfg.break_force for b in self.bodies], np.float32), dtype=float,
                                    device=dev)
        self.released = wp.zeros(nb, dtype=wp.int32, device=dev)
        self.status = wp.zeros(nb, dtype=wp.int32, device=dev)
        self.half_pose = wp.zeros(nb, dtype=wp.transform, device=dev)
        self.saved_q = wp.zeros(nb, dtype=wp.transform, device=dev)     # pose at the start of the step
        self.saved_qd = wp.zeros(nb, dtype=wp.spatial_vector, device=dev)
        self._sb = wp.zeros(model.n if model.scene.solver.scheme != "explicit" else 1, dtype=wp.vec3, device=dev)
        g = np.asarray(scene.gravity, float)
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
        self.up = wp.vec3(*up)
        th = motion_thresholds(c.slide_distance, getattr(c, "lift_distance", 0.0), c.topple_angle, model.dp)
        self.thresholds = th                       # lavastruct/motion.py: one rule for run and report
        self.slide, self.lift = float(th.slide_distance), float(th.lift_distance)
        self.cos_topple = float(math.cos(math.radians(th.topple_angle)))
        self._init_records()
        self.joint_enabled = self.nm.joint_enabled if self.nm.joint_enabled is not None else \
            wp.zeros(1, dtype=wp.bool, device=dev)
        # initial placement (pose at t = 0) into the State at t = 0 and the Workspace's stage n*
        self._place(self.s0.body_q, state.x, state.v)
        self._place(self.s0.body_q, work.xh, work.vh)

    def _init_records(self):
        """Device accumulators of the load records between host syncs (reset in sync_rows), per
        body (Nbody,): sum_F, sum_Tc, sum_Tb vec3 float32 [N s], [N m s] (sum of F dt, T_com dt,
        T_base dt), sum_dt float64 [s], peak_F vec3 [N] / peak_mag float32 [N] / peak_t float64
        [s] of the step with the largest |F|; the wall (1,): the same peak of the summed force of
        the tiles (kind "tile": mode != "free"), is_tile int32 (Nbody,)."""
        dev, nb = self.model.device, self.nb
        self.is_tile = wp.array(np.array([1 if b.kind == "tile" else 0 for b in self.bodies], np.int32),
                                dtype=wp.int32, device=dev)
        self.n_tiles = sum(1 for b in self.bodies if b.kind == "tile")
        self.sum_F, self.sum_Tc, self.sum_Tb, self.peak_F = (wp.zeros(nb, dtype=wp.vec3, device=dev)
                                                             for _ in range(4))
        self.sum_dt = wp.zeros(nb, dtype=wp.float64, device=dev)
        self.peak_mag = wp.full(nb, -1.0, dtype=float, device=dev)
        self.peak_t = wp.zeros(nb, dtype=wp.float64, device=dev)
        self.wall_peak_F = wp.zeros(1, dtype=wp.vec3, device=dev)
        self.wall_peak_mag = wp.full(1, -1.0, dtype=float, device=dev)
        self.wall_peak_t = wp.zeros(1, dtype=wp.float64, device=dev)

    def _record(self, t):
        """Every step, right after body_apply (device only: capturable, no host read); t [s] (1,) the time
        the step reaches (state_out.t)."""
        m, w = self.model, self.work
        wp.launch(K.body_record, dim=self.nb, device=m.device,
                  inputs=[self.F, self.T_com, self.T_base, w.dt, t],
                  outputs=[self.sum_F, self.sum_Tc, self.sum_Tb, self.sum_dt, self.peak_F, self.peak_mag,
                           self.peak_t])
        if self.n_tiles:
            wp.launch(K.wall_record, dim=1, device=m.device,
                      inputs=[self.F, self.is_tile, self.nb, w.dt, t],
                      outputs=[self.wall_peak_F, self.wall_peak_mag, self.wall_peak_t])

    def _reset_records(self):
        for a in (self.sum_F, self.sum_Tc, self.sum_Tb, self.sum_dt, self.peak_F, self.peak_t, self.wall_peak_F,
                  self.wall_peak_t):
            a.zero_()
        self.peak_mag.fill_(-1.0)
        self.wall_peak_mag.fill_(-1.0)

    # -- Newton scene --------------------------------------------------------------------
    def _static_shapes(self, builder, newton) -> int:
        """Static shapes for the scene's boundaries (ground and walls the bodies rest on)."""
        c, scene = self.cfg, self.model.scene
        cfg = newton.ModelBuilder.ShapeConfig(mu=float(c.ground_friction), restitution=0.0)
        n = 0
        if c.ground_plane:
            builder.add_ground_plane(height=float(c.ground_height), cfg=cfg)
            n += 1
        if not c.static_shapes:
            return n
        t = scene.solver.boundary_layers * scene.solver.dp
        g = np.asarray(scene.gravity, float)
        floor_plane = np.linalg.norm(g) > 0 and g[2] < -(1 - 1e-6) * np.linalg.norm(g)  # gravity along -z

        def box(lo, hi):
            lo, hi = np.asarray(lo, float), np.asarray(hi, float)
            ctr, e = 0.5 * (lo + hi), 0.5 * (hi - lo)
            builder.add_shape_box(-1, xform=wp.transform(wp.vec3(*ctr), wp.quat_identity()), hx=float(e[0]),
                                  hy=float(e[1]), hz=float(e[2]), cfg=cfg)

        for bd in scene.boundary:
            if bd.type == "plane":
                nrm = np.asarray(bd.normal, float)
                nrm /= np.linalg.norm(nrm)
                if nrm[2] > 1 - 1e-6:
                    builder.add_ground_plane(height=float(bd.point[2]), cfg=cfg)
                    n += 1
            elif bd.type == "box":
                box(bd.lo, bd.hi)
                n += 1
            elif bd.type == "tank":
                lo, hi = np.asarray(bd.lo, float), np.asarray(bd.hi, float)
                for face in ("-x", "+x", "-y", "+y", "-z", "+z"):
                    if face in bd.open_faces:
                        continue
                    k = "xyz".index(face[1])
                    if face == "-z" and floor_plane:
                        # the floor as a half-space at its top (exact inside the tank): resting on the
                        # floor box, the bottom course of a dry 3 x 3 wall crept 0.22 mm/s, on the plane
                        # it held within 0.3 um (benchmarks/RESULTS.md, "Wall tiles at rest")
                        builder.add_ground_plane(height=float(lo[2]), cfg=cfg)
                        n += 1
                        continue
                    blo, bhi = lo - t, hi + t
                    if face[0] == "-":
                        bhi = bhi.copy()
                        bhi[k] = lo[k]
                    else:
                        blo = blo.copy()
                        blo[k] = hi[k]
                    box(blo, bhi)
                    n += 1
        return n

    # -- hooks ---------------------------------------------------------------------------
    def _place(self, pose, x, v):
        m = self.model
        wp.launch(K.body_place, dim=self.nbb, device=m.device,
                  inputs=[m.params, pose, self.s0.body_qd, self.nm.body_com, self.body_of, self.x_rel, self.n_loc,
                          self.depth, self.start],
                  outputs=[x, v, m.v_wall, m.wall_nd])

    def predict(self, solver):
        m, w = self.model, self.work
        wp.launch(K.body_half_pose, dim=self.nb, device=m.device,
                  inputs=[self.s0.body_q, self.s0.body_qd, self.nm.body_com, w.dt, 0.5], outputs=[self.half_pose])
        self._place(self.half_pose, w.xh, w.vh)

    def after_rates(self, solver, stage: int):
        if stage != 1:
            return
        m, w = self.model, self.work
        x, v, rho, p = solver.stage_arrays(1)
        visc = 1 if (solver.name == "explicit" and getattr(solver, "viscous", 0)) else 0
        wp.launch(K.body_loads, dim=self.nbb, device=m.device,
                  inputs=[solver.nb, m.params, x, v, rho, p, m.mass, m.kind, solver.state_in.active, w.mu,
                          self.start, visc],
                  outputs=[self.body_force])

    def correct(self, solver):
        m, w, so = self.model, self.work, solver.state_out
        dev = m.device
        if solver.name == "semi_implicit" and getattr(solver, "viscous", False):
            lin = solver.linear
            implicit = 1 if getattr(lin, "implicit_walls", False) else 0
            known, sb = (lin.known, self._sb) if implicit else (w.vh, w.vh)
            if implicit:  # the mirrored wall velocity of the corrector solve, from u^(n+1)
                lin.mirror_apply(so.v, self._sb)
            wp.launch(K.body_viscous_implicit, dim=self.nbb, device=dev,
                      inputs=[solver.nb, m.params, w.xh, w.rhoh, m.mass, m.kind, solver.state_in.active, w.mu,
                              so.v, w.vh, implicit, known, sb, self.start],
                      outputs=[self.body_force])
        self.F.zero_()
        self.T_com.zero_()
        self.T_base.zero_()
        wp.launch(K.body_reduce, dim=self.nbb, device=dev,
                  inputs=[self.body_force, w.xh, w.ph, self.body_of, self.start, self.half_pose, self.nm.body_com,
                          self.base_point, m.params],
                  outputs=[self.F, self.T_com, self.T_base, self.p_max])
        wp.launch(K.body_apply, dim=self.nb, device=dev,
                  inputs=[self.F, self.T_com, self.relax, w.dt, self.dynamic, self.f_ext, self.joint,
                          self.break_force],
                  outputs=[self.F_app, self.T_app, self.impulse, self.released, self.joint_enabled,
                           self.s0.body_f, self.s1.body_f])
        self._record(so.t)
        # Newton takes dt on the host: the chunk's held dt (capturable), else one device read per step
        self.advance_bodies(solver.dt_host if solver.dt_host is not None else float(w.dt.numpy()[0]))
        wp.launch(K.body_status, dim=self.nb, device=dev,
                  inputs=[self.s0.body_q, self.nm.body_com, self.com0, self.quat0, self.up, self.slide,
                          self.lift, self.cos_topple, self.released], outputs=[self.status])
        self._place(self.s0.body_q, so.x, so.v)

    def advance_bodies(self, dt: float):
        """Newton advances the bodies by dt [s] in ``substeps`` XPBD substeps (collisions redetected each
        substep) under the wrench last written to body_f. A frozen step (the time step
        collapsed below solver.dt_min, sph/fluid.py compute_dt: work.dt = 0) leaves the bodies where they are: dt = 0
        from the host returns at once; with a held host dt Newton is stepped, and body_keep_if_frozen puts
        the bodies back where the step started."""
        if not dt > 0.0:
            return
        dev = self.model.device
        h = dt / self.substeps
        wp.launch(K.body_copy_state, dim=self.nb, device=dev, inputs=[self.s0.body_q, self.s0.body_qd],
                  outputs=[self.saved_q, self.saved_qd])  # where the step starts (body_keep_if_frozen)
        for _ in range(self.substeps):
            if self.collide:
                self.pipeline.collide(self.s0, self.contacts)
            self.solver.step(self.s0, self.s1, None, self.contacts, h)
            wp.launch(K.body_copy_state, dim=self.nb, device=dev, inputs=[self.s1.body_q, self.s1.body_qd],
                      outputs=[self.s0.body_q, self.s0.body_qd])
        wp.launch(K.body_keep_if_frozen, dim=self.nb, device=dev,
                  inputs=[self.work.dt, self.saved_q, self.saved_qd], outputs=[self.s0.body_q, self.s0.body_qd])

    # -- host side (syncs, output) ---------------------------------------------------------
    def poses(self) -> np.ndarray:
        """(Nbody, 7): COM position and quaternion xyzw, world frame."""
        return com_poses(self.s0.body_q.numpy(), self.nm.body_com.numpy())

    def sync_rows(self, t: float) -> dict:
        """One row per body for /bodies/<name> (read at a host sync; resets p_max and the interval
        records): force, torque_* of the last step; force_mean, torque_com_mean, torque_base_mean =
        (sum X dt) / (sum dt) over the steps since the previous row, interval = sum dt [s];
        force_peak [N], t_peak [s]: the step of largest |F| in it (zeros in a row with no step, e.g.
        t = 0); and wall_force_peak (3,) [N], wall_t_peak [s] of the tiles' summed force."""
        T = self.sum_dt.numpy().astype(np.float64)
        inv = np.divide(1.0, T, out=np.zeros_like(T), where=T > 0)[:, None]
        had = self.peak_mag.numpy() >= 0.0
        B, W = Bodies, BodiesWall.ROW_KEYS  # the run file's names (io/layout.py)
        rows = {B.T: np.full(self.nb, t), B.FORCE: self.F.numpy(), B.TORQUE_COM: self.T_com.numpy(),
                B.TORQUE_BASE: self.T_base.numpy(), B.P_MAX: np.maximum(self.p_max.numpy(), 0.0),
                B.IMPULSE: self.impulse.numpy(), B.POSE: self.poses(), B.VELOCITY: self.s0.body_qd.numpy(),
                B.STATUS: self.status.numpy(),
                B.FORCE_MEAN: self.sum_F.numpy().astype(np.float64) * inv,
                B.TORQUE_COM_MEAN: self.sum_Tc.numpy().astype(np.float64) * inv,
                B.TORQUE_BASE_MEAN: self.sum_Tb.numpy().astype(np.float64) * inv, B.INTERVAL: T,
                B.FORCE_PEAK: np.where(had[:, None], self.peak_F.numpy(), 0.0),
                B.T_PEAK: np.where(had, self.peak_t.numpy(), 0.0)}
        wall_had = self.n_tiles > 0 and float(self.wall_peak_mag.numpy()[0]) >= 0.0
        rows[W[BodiesWall.FORCE_PEAK]] = (self.wall_peak_F.numpy()[0].astype(np.float64) if wall_had
                                          else np.zeros(3))
        rows[W[BodiesWall.T_PEAK]] = float(self.wall_peak_t.numpy()[0]) if wall_had else 0.0
        self.p_max.fill_(-1e30)
        self._reset_records()
        return rows

    def checkpoint_arrays(self) -> dict:
        """The rigid-body state a checkpoint keeps, one row per body (order of [[body]]):
        body_q (Nbody, 7) Newton's frame-origin pose [m] + quaternion xyzw; body_qd (Nbody, 6)
        COM velocity [m/s] and angular velocity [rad/s]; pose (Nbody, 7) COM pose; F_app, T_app
        (Nbody, 3) the relaxed wrench last applied [N, N m]; impulse (Nbody, 3) [N s]; released,
        status (Nbody,) int32 (bit mask, lavastruct/motion.py); joint_enabled (Nj,) int8; the
        interval records since the last row (sync_rows): sum_F, sum_Tc, sum_Tb (Nbody, 3) float32
        [N s, N m s], sum_dt (Nbody,) float64 [s], peak_F (Nbody, 3) [N], peak_mag (Nbody,) [N]
        (-1: no step yet), peak_t (Nbody,) float64 [s]; wall_peak_F (1, 3) [N], wall_peak_mag (1,)
        [N], wall_peak_t (1,) float64 [s]."""
        return dict(body_q=self.s0.body_q.numpy(), body_qd=self.s0.body_qd.numpy(), pose=self.poses(),
                    F_app=self.F_app.numpy(), T_app=self.T_app.numpy(), impulse=self.impulse.numpy(),
                    released=self.released.numpy(), status=self.status.numpy(),
                    joint_enabled=self.joint_enabled.numpy().astype(np.int8),
                    sum_F=self.sum_F.numpy(), sum_Tc=self.sum_Tc.numpy(), sum_Tb=self.sum_Tb.numpy(),
                    sum_dt=self.sum_dt.numpy(), peak_F=self.peak_F.numpy(), peak_mag=self.peak_mag.numpy(),
                    peak_t=self.peak_t.numpy(), wall_peak_F=self.wall_peak_F.numpy(),
                    wall_peak_mag=self.wall_peak_mag.numpy(), wall_peak_t=self.wall_peak_t.numpy(),
                    **{NEWTON_PREFIX + k: a.numpy() for k, a in self._newton_history().items()})

    def _newton_history(self) -> dict:
        """Newton's own state between steps, by attribute path: every Warp array of the collision pipeline,
        its contacts and the rigid solver (the model's excluded: it is rebuilt from the scene). Sticky contact
        matching keeps the contacts of the previous step there: a resume without them re-detected the
        contacts afresh and the resting tiles' velocities differed by up to 2.5e-4 m/s from the uninterrupted
        run (tests/test_reliability.py)."""
        out: dict = {}
        seen: set = set()

        def walk(obj, path, depth):
            if id(obj) in seen or depth > 4:
                return
            seen.add(id(obj))
            for k, v in vars(obj).items():
                if k == "model":
                    continue
                if isinstance(v, wp.array):
                    if v.size > 0 and id(v) not in seen:
                        seen.add(id(v))
                        out[f"{path}.{k}"] = v
                elif hasattr(v, "__dict__") and type(v).__module__.startswith("newton"):
                    walk(v, f"{path}.{k}", depth + 1)

        for name in ("pipeline", "contacts", "solver"):
            obj = getattr(self, name, None)
            if obj is not None:
                walk(obj, name, 0)
        return out

    def restore(self, arrays: dict, state):
        """Load a checkpoint's rigid-body state (the arrays of checkpoint_arrays) back into Newton's state
        (body_q, body_qd in both states, joint_enabled) and the coupling's device arrays; the body
        particles are then placed from the restored poses (lavastruct run --resume)."""
        def put(dst, name, dtype=None):
            a = np.asarray(arrays[name])
            dst.assign(a.astype(dtype) if dtype is not None else a)

        for st in (self.s0, self.s1):
            put(st.body_q, "body_q")
            put(st.body_qd, "body_qd")
        if self.nm.joint_enabled is not None and len(arrays["joint_enabled"]):
            put(self.joint_enabled, "joint_enabled", bool)
        for name in ("F_app", "T_app", "impulse", "released", "status", "sum_F", "sum_Tc", "sum_Tb", "sum_dt",
                     "peak_F", "peak_mag", "peak_t", "wall_peak_F", "wall_peak_mag", "wall_peak_t"):
            put(getattr(self, name), name)
        history = self._newton_history()  # absent from checkpoints of before: contacts re-detected
        for key, a in arrays.items():
            dst = history.get(key[len(NEWTON_PREFIX):]) if key.startswith(NEWTON_PREFIX) else None
            if dst is not None and tuple(np.shape(a))[:dst.ndim] == tuple(dst.shape):  # vec types: (n, 3) = (n,)
                dst.assign(np.asarray(a))
        self._place(self.s0.body_q, state.x, state.v)

    def frame_arrays(self, state) -> dict:
        s = self.start
        return {Frames.BODY_P: state.p.numpy()[s:s + self.nbb], Frames.BODY_FORCE: self.body_force.numpy(),
                Frames.BODY_POSE: self.poses().astype(np.float32)}
