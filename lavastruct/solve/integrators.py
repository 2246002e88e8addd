"""GPUSPH's second-order predictor-corrector, explicit and semi-implicit (Zago et al. 2018).

Both solvers share one contract, ``step(state)``: advance ``state`` by one adaptive time
step, launching kernels only (no allocation, no host read), so that a step can be captured
in a CUDA graph. The time step lives on the device (``state.dt``), chosen from the rates at
instant n.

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

import warp as wp

from ..effects import boundary_pass, skips_dry_boundary
from ..sph import fluid as F
from .linear import ViscousSolver


class Extension:
    """A runtime effect plugged into a step (heat, variable rheology, body coupling, ...).

    Every hook only launches kernels (no allocation, no host read). ``stage`` is 0 at instant n
    and 1 at n*; ``solver.stage_arrays(stage)`` gives that stage's (x, v, rho, p). Hooks:
      before_rates(solver, stage)  after the boundary pass, before the fluid rates
                                   (e.g. viscosity from temperature; body particles placed)
      after_rates(solver, stage)   after the fluid rates (e.g. conduction rates, loads on bodies;
                                   a thermal dt limit goes to state.dt_terms[3] at stage 0)
      predict(solver)              after the predictor (half-step of own fields)
      correct(solver)              after the corrector (full step of own fields, body update)
    ``uses_thermal_dt`` makes compute_dt apply the C4 condition.
    """

    uses_thermal_dt = False

    def before_rates(self, solver, stage: int): ...

    def after_rates(self, solver, stage: int): ...

    def predict(self, solver): ...

    def correct(self, solver): ...


class _Base:
    name = "base"

    def __init__(self, model, state, extensions=()):
        self.model = model
        self.state = state
        self.extensions = list(extensions)
        s = model.scene.solver
        self.cfl = s.cfl
        self.grid = wp.HashGrid(128, 128, 128, device=model.device)
        # hash cell width 2h: 1.6x faster than h on an H100 (shared/notes/gpu-floor.md), and
        # faster on the CPU too (measured 14 vs 19 ms for a rates pass of a 1.3k-particle channel)
        self.cell = model.support
        self.dummy = model.dynamic_boundary == 0
        self.noslip = {"none": F.NOSLIP_NONE, "adami2012": F.NOSLIP_ADAMI, "morris1997": F.NOSLIP_MORRIS}[s.noslip]
        # bodies always need the pass: their particles take the dummy pressure (fluid.boundary_state)
        self.boundary_pass = boundary_pass(model.scene)
        self.use_thermal = 1 if any(e.uses_thermal_dt for e in self.extensions) else 0
        # wet int32 (N,): 1 for a boundary particle with fluid within the support (fluid.mark_wet, every stage);
        # with solver.skip_dry_boundary = false every particle stays wet (no skipping)
        self.skip_dry = skips_dry_boundary(model.scene)
        self.wet = wp.ones(model.n, dtype=wp.int32, device=model.device)

    def stage_arrays(self, stage: int):
        st = self.state
        return (st.x, st.v, st.rho, st.p) if stage == 0 else (st.xh, st.vh, st.rhoh, st.ph)

    def _rates(self, x, v, rho, p, include_viscosity: int, want_dt: int):
        m, st = self.model, self.state
        stage = 0 if want_dt else 1
        self.grid.build(x, self.cell)
        if self.skip_dry:
            self.wet.zero_()
            wp.launch(F.mark_wet, dim=m.n, device=m.device,
                      inputs=[self.grid.id, m.params, x, m.kind, st.active, m.support * (1.0 + 1e-4)],
                      outputs=[self.wet])
        if self.boundary_pass:
            # specialised per scene: dummy pressure, no-slip rule, bodies (absent terms are not compiled)
            boundary_state = F.make_boundary_state(bool(self.dummy), int(self.noslip), m.n_body_particles > 0)
            wp.launch(boundary_state, dim=m.n, device=m.device,
                      inputs=[self.grid.id, m.params, x, v, rho, p, m.kind, st.active, m.v_wall, m.wall_nd,
                              m.body_start, self.wet])
        for e in self.extensions:
            e.before_rates(self, stage)
        # specialised per scene and stage: viscosity, diffusion model, dt terms, dynamic boundary
        fluid_rates = F.make_fluid_rates(bool(include_viscosity), int(m.params.diffusion), bool(want_dt),
                                         bool(m.dynamic_boundary))
        wp.launch(fluid_rates, dim=m.n, device=m.device,
                  inputs=[self.grid.id, m.params, x, v, rho, p, m.mass, m.kind, st.active, st.mu, m.v_wall,
                          m.body_start, self.wet],
                  outputs=[st.a, st.drho, st.dt_terms])
        for e in self.extensions:
            e.after_rates(self, stage)

    def _choose_dt(self, use_viscous: int):
        m, st, c = self.model, self.state, self.cfl
        s = m.scene.solver
        wp.launch(F.compute_dt, dim=1, device=m.device,
                  inputs=[st.dt_terms, c.C1, c.C2, c.C3, c.C4, use_viscous, self.use_thermal, s.dt_max, s.dt_min,
                          st.dt_hold],
                  outputs=[st.dt, st.t, st.step, st.dt_log, st.health])

    def _begin(self):
        st = self.state
        wp.launch(F.reset_dt_terms, dim=4, device=self.model.device, inputs=[st.dt_terms])

    def _end(self):
        m, st = self.model, self.state
        wp.launch(F.wrap_and_check, dim=m.n, device=m.device,
                  inputs=[m.params, st.x, st.v, st.rho, m.kind, st.active, m.v_limit], outputs=[st.health, st.vmax])

    def estimate_dt(self) -> tuple[float, float]:
        """(explicit, semi-implicit) dt [s] the state allows now: one rates pass at instant n with the
        explicit viscous term (the effects' hooks set viscosity and the thermal limit), then the
        limits with and without the viscous one (GPUSPH's conditions, sph/fluid.py compute_dt). Reads
        the device back: for ``lavastruct validate``, not inside a step. Advances nothing (the state's
        t and step counter are restored)."""
        st = self.state
        t, step = st.t.numpy().copy(), st.step.numpy().copy()
        self._begin()
        self._rates(st.x, st.v, st.rho, st.p, 1, 1)
        self._choose_dt(1)
        st.t.assign(t)
        st.step.assign(step)
        return self.predicted_dt(viscous=True), self.predicted_dt(viscous=False)

    def predicted_dt(self, viscous: bool) -> float:
        """The dt the last step's rates allow with (explicit) or without the viscous limit (host read)."""
        log = self.state.dt_log.numpy()
        s = self.model.scene.solver
        d = min(log[1], log[2], s.dt_max)
        if viscous:
            d = min(d, log[3])
        return float(d)


class ExplicitSolver(_Base):
    name = "explicit"

    def __init__(self, model, state, extensions=()):
        super().__init__(model, state, extensions)
        self.viscous = 1 if model.plan.has("viscosity.morris1997") else 0

    def step(self, state=None):
        m, st = self.model, self.state
        self._begin()
        self._rates(st.x, st.v, st.rho, st.p, self.viscous, 1)
        self._choose_dt(self.viscous)
        wp.launch(F.predictor, dim=m.n, device=m.device,
                  inputs=[m.params, st.dt, st.x, st.v, st.rho, st.a, st.drho, m.kind, st.active, m.dynamic_boundary],
                  outputs=[st.xh, st.vh, st.rhoh, st.ph])
        for e in self.extensions:
            e.predict(self)
        self._rates(st.xh, st.vh, st.rhoh, st.ph, self.viscous, 0)
        wp.launch(F.corrector_explicit, dim=m.n, device=m.device,
                  inputs=[m.params, st.dt, st.x, st.v, st.rho, st.p, st.a, st.drho, m.kind, st.active,
                          m.dynamic_boundary])
        for e in self.extensions:
            e.correct(self)
        self._end()


class SemiImplicitSolver(_Base):
    name = "semi_implicit"

    def __init__(self, model, state, extensions=()):
        super().__init__(model, state, extensions)
        self.linear = ViscousSolver(model, state.active, model.scene.solver.linear, wet=self.wet)
        self.v_new = wp.zeros(model.n, dtype=wp.vec3, device=model.device)
        self.rhs = wp.zeros(model.n, dtype=wp.vec3, device=model.device)
        self.viscous = model.plan.has("viscosity.morris1997")

    def step(self, state=None):
        m, st = self.model, self.state
        self._begin()
        # 1) inviscid rates at n (grid built on x^n)
        self._rates(st.x, st.v, st.rho, st.p, 0, 1)
        self._choose_dt(0)
        # 2) x*, rho*, and u* = u^n + a_bar dt/2 as the right-hand side, solved in place
        wp.launch(F.predictor, dim=m.n, device=m.device,
                  inputs=[m.params, st.dt, st.x, st.v, st.rho, st.a, st.drho, m.kind, st.active, m.dynamic_boundary],
                  outputs=[st.xh, st.vh, st.rhoh, st.ph])
        for e in self.extensions:
            e.predict(self)
        if self.viscous:
            wp.copy(self.v_new, st.vh)  # the right-hand side
            if m.scene.solver.linear.warm_start:
                wp.copy(st.vh, st.v)
            self.linear.solve(self.grid, st.x, st.rho, st.mu, st.v, st.dt, 0.5, self.v_new, st.vh)
        # 3) inviscid rates at n*
        self._rates(st.xh, st.vh, st.rhoh, st.ph, 0, 0)
        # 4) u^(n+1) from (I - dt V*) u = u^n + a_bar* dt, then trapezoidal positions
        wp.launch(F.explicit_rhs, dim=m.n, device=m.device, inputs=[st.dt, 1.0, st.v, st.a, m.kind],
                  outputs=[self.v_new])
        if self.viscous:
            wp.copy(self.rhs, self.v_new)
            if m.scene.solver.linear.warm_start:
                wp.copy(self.v_new, st.vh)
            self.linear.solve(self.grid, st.xh, st.rhoh, st.mu, st.vh, st.dt, 1.0, self.rhs, self.v_new)
        wp.launch(F.corrector_semi_implicit, dim=m.n, device=m.device,
                  inputs=[m.params, st.dt, st.x, st.v, self.v_new, st.rho, st.p, st.drho, m.kind, st.active,
                          m.dynamic_boundary])
        for e in self.extensions:
            e.correct(self)
        self._end()


def make_extensions(model, state) -> list:
    """The runtime extensions of the scene's active effects (in plan order), built once and shared by
    the solvers. Each effect's class is named by its declaration (``runtime``; lavastruct/effects.py
    ``TABLE`` says where each is declared) and imported only here, only when the effect is active
    (Newton only for scenes with bodies)."""
    from ..effects import runtime_class

    out, built = [], {}
    for e in model.plan.effects:
        if not e.runtime:
            continue
        cls = runtime_class(e)
        if cls not in built:  # one extension serves the effects that share a class (rheology laws)
            built[cls] = cls(model, state)
            out.append(built[cls])
    return out


def make_solver(model, state, scheme: str | None = None, extensions=None):
    scheme = scheme or model.scene.solver.scheme
    ext = make_extensions(model, state) if extensions is None else extensions
    if scheme == "explicit":
        return ExplicitSolver(model, state, ext)
    if scheme == "semi_implicit":
        return SemiImplicitSolver(model, state, ext)
    raise ValueError(f"unknown scheme {scheme!r}")
