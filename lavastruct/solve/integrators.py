"""GPUSPH's second-order predictor-corrector, explicit and semi-implicit (Zago et al. 2018).

Both solvers share one contract, Newton's: ``step(state_in, state_out, dt=None)`` reads the State at
t^n and writes every element of the State at t^(n+1) (model.State; the caller swaps the two), launching
kernels only (no allocation, no host read), so that a step can be captured in a CUDA graph. What a step
computes besides the solution (the stage n*, rates, viscosity, dt, health) is the run's
model.Workspace, shared by the solvers. The time step lives on the device (``work.dt``): chosen from the
rates at instant n (``dt=None``), or the host value ``dt`` held over a chunk of steps (stepper.py).

Explicit (source, "The Explicit integration scheme"):
  1) a^n;  2) x* = x^n + u^n dt/2, u* = u^n + a^n dt/2;  3) a^(n*);
  4) x^(n+1) = x^n + (u^n + a^(n*) dt/2) dt, u^(n+1) = u^n + a^(n*) dt.
Semi-implicit (source, "The Semi-implicit integration scheme"):
  1) inviscid a_bar^n;  2) x* = x^n + u^n dt/2, (I - dt/2 V) u* = u^n + a_bar^n dt/2;
  3) a_bar^(n*);  4) (I - dt V*) u^(n+1) = u^n + a_bar^(n*) dt, x^(n+1) = x^n + (u^n + u^(n+1)) dt/2.
V is evaluated with the positions, densities and viscosities of the stage it is solved at
(n for the predictor, n* for the corrector); viscosity itself is lagged to the start of the
stage. Wall velocities seen by the operator are those of that stage (for dummy particles
their extrapolated no-slip velocity is taken from the stage's fluid velocity, i.e. lagged).
Densities follow the continuity equation with the same predictor-corrector in both.
"""

from __future__ import annotations

import logging

import warp as wp

from ..effects import boundary_pass, skips_dry_boundary, uses_neighbour_list
from ..model import hash_grid_dims
from ..sph import fluid as F
from ..sph import neighbours as N
from . import initial_guess as G
from .linear import ViscousSolver, neighbour_slots
from .threads import Private, RowLauncher, resolve_threads

log = logging.getLogger("lavastruct")


class Extension:
    """A runtime effect plugged into a step (heat, variable rheology, body coupling, ...).

    Every hook only launches kernels (no allocation, no host read). ``stage`` is 0 at instant n
    and 1 at n*; ``solver.stage_arrays(stage)`` gives that stage's (x, v, rho, p); during a step
    ``solver.state_in`` / ``solver.state_out`` are the States it reads and writes, ``solver.work`` the
    Workspace, ``solver.dt_host`` the held host dt (None: adaptive). Hooks:
      before_rates(solver, stage)  after the boundary pass, before the fluid rates
                                   (e.g. viscosity from temperature; body particles placed)
      after_rates(solver, stage)   after the fluid rates (e.g. conduction rates, loads on bodies;
                                   a thermal dt limit goes to work.dt_terms[3] at stage 0)
      predict(solver)              after the predictor (half-step of own fields, into the Workspace)
      correct(solver)              after the corrector (own fields of state_out, body update)
    ``uses_thermal_dt`` makes compute_dt apply the C4 condition. Constructed as ``cls(model, state,
    work)`` with the State at t = 0 (initial values of advanced fields are set there).
    """

    uses_thermal_dt = False

    def before_rates(self, solver, stage: int): ...

    def after_rates(self, solver, stage: int): ...

    def predict(self, solver): ...

    def correct(self, solver): ...


#: fluid.mark_wet's reach and the neighbour list's radius, in units of the support 2h: a particle left dry has
#: no fluid within the support however the pair distance rounds, and every sum (radius 2h) reads the list
WET_REACH = 1.0 + 1e-4


#: entries of one Warp array at most (its shape is limited to 2^31 - 1 elements)
LIST_MAX_ENTRIES = 2**31 - 1


def make_neighbours(model, grid, scheme: str) -> N.Neighbours:
    """The Neighbours of the solver of ``scheme``: its HashGrid and, where it uses the list (effects.py
    uses_neighbour_list), the list arrays, allocated once: index int32 (N * width,) (width = neighbour_slots: 1.5 x
    the lattice points in the support, a multiple of 8; a longer row falls back to the grid query) and count int32
    (N,). Rows are contiguous on the CPU and interleaved on CUDA (slot stride N: neighbouring threads read
    neighbouring words). A run whose N * width exceeds one Warp array (16.7M particles at h = 1.3 dp) queries the
    grid instead, and says so in the log."""
    nb = N.Neighbours()
    nb.grid = grid.id
    nb.radius = WET_REACH * model.support
    width = neighbour_slots(model.h / model.dp)
    on = uses_neighbour_list(model.scene, scheme) and model.n > 0
    if on and model.n * width > LIST_MAX_ENTRIES:
        log.info("solver.neighbour_list: %d particles x %d slots exceed one array (%d entries); the %s solver "
                 "queries the hash grid in every pass", model.n, width, LIST_MAX_ENTRIES, scheme)
        on = False
    nb.on = 1 if on else 0
    width = width if on else 1
    nb.width = width
    nb.index = wp.zeros(model.n * width if on else 1, dtype=wp.int32, device=model.device)
    nb.count = wp.full(model.n if on else 1, -1, dtype=wp.int32, device=model.device)
    cuda = wp.get_device(model.device).is_cuda
    nb.row_stride, nb.slot_stride = (1, model.n) if cuda else (width, 1)
    return nb


class _Base:
    name = "base"

    def __init__(self, model, work, extensions=()):
        self.model = model
        self.work = work
        self.extensions = list(extensions)
        s = model.scene.solver
        self.cfl = s.cfl
        #: the neighbour passes' launches: one per pass, or one per CPU thread (solve/threads.py, solver.cpu_threads)
        self.rows = RowLauncher(model.device, resolve_threads(s.cpu_threads))
        self.grid = wp.HashGrid(*hash_grid_dims(model.scene), device=model.device)
        # hash cell width 2h: 1.6x faster than h on an H100 (shared/notes/gpu-floor.md), and
        # faster on the CPU too (measured 14 vs 19 ms for a rates pass of a 1.3k-particle channel)
        self.cell = model.support
        self.dummy = model.dynamic_boundary == 0
        self.noslip = {"none": F.NOSLIP_NONE, "adami2012": F.NOSLIP_ADAMI, "morris1997": F.NOSLIP_MORRIS}[s.noslip]
        # bodies always need the pass: their particles take the dummy pressure (fluid.boundary_state)
        self.boundary_pass = boundary_pass(model.scene)
        self.use_thermal = 1 if any(e.uses_thermal_dt for e in self.extensions) else 0
        # wet int32 (N,): 1 for a boundary particle with fluid within the support (every stage: fluid.mark_wet, or
        # the neighbour list's fluid pass);
        # with solver.skip_dry_boundary = false every particle stays wet (no skipping)
        self.skip_dry = skips_dry_boundary(model.scene)
        self.wet = wp.ones(model.n, dtype=wp.int32, device=model.device)
        #: the stage's neighbour search, passed to every pair kernel: the grid and (solver.neighbour_list) the
        #: list built from it each stage (sph/neighbours.py Neighbours)
        self.nb = make_neighbours(model, self.grid, self.name)
        #: the States of the step being launched (set by step(); read by the effects' hooks)
        self.state_in = self.state_out = None
        #: [s] the host dt of the step being launched, None when adaptive (the body coupling steps Newton with it)
        self.dt_host = None

    def _start(self, state_in, state_out, dt):
        """Bind the step's States and dt: the device takes ``dt`` [s] (held, > 0) or its own limit (None)."""
        if dt is not None and not float(dt) > 0.0:
            raise ValueError(f"step(state_in, state_out, dt): dt must be > 0 s or None (adaptive), not {dt!r}")
        self.state_in, self.state_out = state_in, state_out
        self.dt_host = None if dt is None else float(dt)
        self.work.dt_hold.fill_(0.0 if dt is None else float(dt))
        wp.launch(F.reset_dt_terms, dim=4, device=self.model.device, inputs=[self.work.dt_terms])

    def stage_arrays(self, stage: int):
        """(x, v, rho, p) of stage 0 (state_in, instant n) or 1 (the Workspace's n*)."""
        if stage == 0:
            st = self.state_in
            return st.x, st.v, st.rho, st.p
        w = self.work
        return w.xh, w.vh, w.rhoh, w.ph

    def _rates(self, stage: int, include_viscosity: int):
        m, w = self.model, self.work
        x, v, rho, p = self.stage_arrays(stage)
        active = self.state_in.active
        want_dt = 1 if stage == 0 else 0
        self.grid.build(x, self.cell)
        if self.skip_dry:
            self.wet.zero_()
        if self.nb.on:
            # one query per particle and stage; the fluid's also marks the wet boundary (mark_wet's rule)
            self.rows.launch(N.make_neighbour_list(bool(self.skip_dry)), m.n,
                             inputs=[self.nb, m.params, x, m.kind, active, self.wet])
            if m.n_boundary:
                self.rows.launch(N.neighbour_list_solid, m.n, inputs=[self.nb, m.params, x, m.kind, self.wet,
                                                                      m.body_start])
        elif self.skip_dry:
            self.rows.launch(F.mark_wet, m.n, inputs=[self.nb, m.params, x, m.kind, active, WET_REACH * m.support],
                             outputs=[self.wet])
        if self.boundary_pass:
            # specialised per scene: dummy pressure, no-slip rule, bodies (absent terms are not compiled)
            boundary_state = F.make_boundary_state(bool(self.dummy), int(self.noslip), m.n_body_particles > 0)
            self.rows.launch(boundary_state, m.n, inputs=[self.nb, m.params, x, v, rho, p, m.kind, active, m.v_wall,
                                                          m.wall_nd, m.body_start, self.wet])
        for e in self.extensions:
            e.before_rates(self, stage)
        # specialised per scene and stage: viscosity, diffusion model, dt terms, dynamic boundary
        fluid_rates = F.make_fluid_rates(bool(include_viscosity), int(m.params.diffusion), bool(want_dt),
                                         bool(m.dynamic_boundary))
        self.rows.launch(fluid_rates, m.n,
                         inputs=[self.nb, m.params, x, v, rho, p, m.mass, m.kind, active, w.mu, m.v_wall,
                                 m.body_start, self.wet],
                         outputs=[w.a, w.drho, Private(w.dt_terms, "min")])
        for e in self.extensions:
            e.after_rates(self, stage)

    def _choose_dt(self, use_viscous: int):
        m, w, c = self.model, self.work, self.cfl
        s = m.scene.solver
        si, so = self.state_in, self.state_out
        wp.launch(F.compute_dt, dim=1, device=m.device,
                  inputs=[w.dt_terms, c.C1, c.C2, c.C3, c.C4, use_viscous, self.use_thermal, s.dt_max, s.dt_min,
                          w.dt_hold, si.t, si.step],
                  outputs=[w.dt, so.t, so.step, w.dt_log, w.health])

    def _predict(self):
        m, w, si = self.model, self.work, self.state_in
        self.rows.launch(F.predictor, m.n, vector=True,
                         inputs=[m.params, w.dt, si.x, si.v, si.rho, w.a, w.drho, m.kind, si.active,
                                 m.dynamic_boundary], outputs=[w.xh, w.vh, w.rhoh, w.ph])
        for e in self.extensions:
            e.predict(self)

    def _end(self):
        m, w, so = self.model, self.work, self.state_out
        for e in self.extensions:
            e.correct(self)
        wp.launch(F.wrap_and_check, dim=m.n, device=m.device,
                  inputs=[m.params, so.x, so.v, so.rho, m.kind, so.active, m.v_limit], outputs=[w.health, w.vmax])
        self.state_in = self.state_out = None

    def evaluate_rates(self, state, viscosity: int = 1, limits: bool = False):
        """The rates at instant n of ``state`` into the Workspace (a, drho, dt_terms, the effects' rates and
        viscosity), with (1) or without (0) the explicit viscous term, and with ``limits`` the dt limits
        (compute_dt: work.dt_log; it writes state's t and step, which the caller restores). For diagnostics,
        ``estimate_dt`` and tests, not inside a step."""
        self._start(state, state, None)
        self._rates(0, viscosity)
        if limits:
            self._choose_dt(viscosity)
        self.state_in = self.state_out = None

    def estimate_dt(self, state) -> tuple[float, float]:
        """(explicit, semi-implicit) dt [s] ``state`` allows now: one rates pass at instant n with the
        explicit viscous term (the effects' hooks set viscosity and the thermal limit), then the
        limits with and without the viscous one (GPUSPH's conditions, sph/fluid.py compute_dt). Reads
        the device back: for ``lavastruct validate``, not inside a step. Advances nothing (the state's
        t and step counter are written back unchanged)."""
        t, step = state.t.numpy().copy(), state.step.numpy().copy()
        self.evaluate_rates(state, 1, limits=True)
        state.t.assign(t)
        state.step.assign(step)
        return self.predicted_dt(viscous=True), self.predicted_dt(viscous=False)

    def predicted_dt(self, viscous: bool) -> float:
        """The dt the last step's rates allow with (explicit) or without the viscous limit (host read)."""
        log = self.work.dt_log.numpy()
        s = self.model.scene.solver
        d = min(log[1], log[2], s.dt_max)
        if viscous:
            d = min(d, log[3])
        return float(d)


class ExplicitSolver(_Base):
    name = "explicit"

    def __init__(self, model, work, extensions=()):
        super().__init__(model, work, extensions)
        self.viscous = 1 if model.plan.has("viscosity.morris1997") else 0

    def step(self, state_in, state_out, dt: float | None = None):
        m, w = self.model, self.work
        self._start(state_in, state_out, dt)
        self._rates(0, self.viscous)
        self._choose_dt(self.viscous)
        self._predict()
        self._rates(1, self.viscous)
        si, so = state_in, state_out
        self.rows.launch(F.corrector_explicit, m.n, vector=True,
                         inputs=[m.params, w.dt, si.x, si.v, si.rho, si.p, si.active, w.a, w.drho, m.kind,
                                 m.dynamic_boundary], outputs=[so.x, so.v, so.rho, so.p, so.active])
        self._end()


class SemiImplicitSolver(_Base):
    name = "semi_implicit"

    def __init__(self, model, work, extensions=(), state=None):
        """``state``: the State at t = 0 (the first previous velocity of the extrapolated guess)."""
        super().__init__(model, work, extensions)
        self.linear = ViscousSolver(model, model.scene.solver.linear, wet=self.wet, rows=self.rows)
        self.v_new = wp.zeros(model.n, dtype=wp.vec3, device=model.device)
        self.rhs = wp.zeros(model.n, dtype=wp.vec3, device=model.device)
        self.viscous = model.plan.has("viscosity.morris1997")
        lin = model.scene.solver.linear
        self.extrapolate = bool(lin.warm_start and lin.extrapolate and self.viscous)
        #: u^(n-1) [m/s] vec3 (N,) and t^(n-1) [s] float64 (1,): the state_in velocity and time of this solver's
        #: previous step, for the extrapolated guess (solve/initial_guess.py); kept here, so that state_out stays
        #: an output only. Equal to the state at t = 0 before the first step (the guess is then u^n).
        if self.extrapolate and state is None:
            raise ValueError("SemiImplicitSolver: the extrapolated guess (solver.linear.extrapolate) needs the "
                             "State at t = 0 (make_solver passes it)")
        self.v_prev = wp.clone(state.v) if self.extrapolate else None
        self.t_prev = wp.clone(state.t) if self.extrapolate else None

    def step(self, state_in, state_out, dt: float | None = None):
        m, w, si, so = self.model, self.work, state_in, state_out
        lin = m.scene.solver.linear
        warm, extrapolate = lin.warm_start, self.extrapolate
        self._start(state_in, state_out, dt)
        # 1) inviscid rates at n (grid built on x^n)
        self._rates(0, 0)
        self._choose_dt(0)
        # 2) x*, rho*, and u* = u^n + a_bar dt/2 as the right-hand side, solved in place
        self._predict()
        if self.viscous:
            wp.copy(self.v_new, w.vh)  # the right-hand side
            if extrapolate:  # u^n + c (u^n - u^(n-1)); then u^n, t^n become the next step's previous
                wp.launch(G.guess_extrapolate_time, dim=m.n, device=m.device,
                          inputs=[si.v, self.v_prev, si.t, self.t_prev, w.dt, 0.5], outputs=[w.vh])
                wp.copy(self.v_prev, si.v)
                wp.copy(self.t_prev, si.t)
            elif warm:
                wp.copy(w.vh, si.v)
            self.linear.solve(self.nb, si.x, si.rho, w.mu, si.v, si.active, w.dt, 0.5, self.v_new, w.vh)
        # 3) inviscid rates at n*
        self._rates(1, 0)
        # 4) u^(n+1) from (I - dt V*) u = u^n + a_bar* dt, then trapezoidal positions
        self.rows.launch(F.explicit_rhs, m.n, vector=True, inputs=[w.dt, 1.0, si.v, w.a, m.kind],
                         outputs=[self.v_new])
        if self.viscous:
            wp.copy(self.rhs, self.v_new)
            if extrapolate:  # 2 u* - u^n
                wp.launch(G.guess_extrapolate_half, dim=m.n, device=m.device, inputs=[w.vh, si.v],
                          outputs=[self.v_new])
            elif warm:
                wp.copy(self.v_new, w.vh)
            self.linear.solve(self.nb, w.xh, w.rhoh, w.mu, w.vh, si.active, w.dt, 1.0, self.rhs, self.v_new)
        self.rows.launch(F.corrector_semi_implicit, m.n, vector=True,
                         inputs=[m.params, w.dt, si.x, si.v, si.rho, si.p, si.active, self.v_new, w.drho, m.kind,
                                 m.dynamic_boundary], outputs=[so.x, so.v, so.rho, so.p, so.active])
        self._end()


def make_extensions(model, state, work) -> list:
    """The runtime extensions of the scene's active effects (in plan order), built once and shared by
    the solvers; ``state`` is the State at t = 0 (initial values), ``work`` the run's Workspace. Each
    effect's class is named by its declaration (``runtime``; lavastruct/effects.py ``TABLE`` says where
    each is declared) and imported only here, only when the effect is active (Newton only for scenes with
    bodies)."""
    from ..effects import runtime_class

    out, built = [], {}
    for e in model.plan.effects:
        if not e.runtime:
            continue
        cls = runtime_class(e)
        if cls not in built:  # one extension serves the effects that share a class (rheology laws)
            built[cls] = cls(model, state, work)
            out.append(built[cls])
    return out


def make_solver(model, state, work, scheme: str | None = None, extensions=None):
    """The solver of ``scheme`` (default the scene's) on the run's Workspace ``work``; ``state`` (the State
    at t = 0) initialises the effects when ``extensions`` is not given."""
    scheme = scheme or model.scene.solver.scheme
    ext = make_extensions(model, state, work) if extensions is None else extensions
    if scheme == "explicit":
        return ExplicitSolver(model, work, ext)
    if scheme == "semi_implicit":
        return SemiImplicitSolver(model, work, ext, state)
    raise ValueError(f"unknown scheme {scheme!r}")
