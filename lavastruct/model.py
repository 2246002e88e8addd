"""Model (built once, read-only during a run) and State (the arrays a step advances).

``build(scene, device)`` turns a validated scene into both. Only the fields of the active
effects are allocated (see :mod:`lavastruct.effects`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .build.particles import Particles, build_particles
from .effects import EffectPlan, plan_effects
from .sph.kernels import (AVG_ARITHMETIC, AVG_HARMONIC, DIFFUSION_FOURTAKAS, DIFFUSION_MOLTENI, DIFFUSION_NONE,
                          SphParams, lattice_gradient_factor, morris_lattice_factor,
                          wendland_alpha)


@dataclass
class Model:
    """Constants and per-particle data that never change during a run.

    dp, h, support [m]; rho0 [kg/m^3]; c0 [m/s]; B [Pa]; gamma [-]; mu0 [Pa s] constant-law
    viscosity; mass [kg] float32 (N,); kind int32 (N,) 0 fluid / 1 boundary; v_wall [m/s]
    vec3 (N,); wall_nd vec4 (N,) boundary normal (into the fluid) and depth [m];
    region int (N,) numpy, fluid region or -1-solid index.
    """

    scene: object
    plan: EffectPlan
    device: str
    n: int
    n_fluid: int
    dp: float
    h: float
    support: float
    rho0: float
    c0: float
    B: float
    gamma: float
    mu0: float
    v_limit: float
    params: SphParams
    mass: wp.array
    kind: wp.array
    v_wall: wp.array
    wall_nd: wp.array
    region: np.ndarray
    dynamic_boundary: int
    body_id: wp.array | None = None  # int32 (N,): rigid body of body particles (the last rows), -1 otherwise
    bodies: list = field(default_factory=list)  # build.bodies.BodyInfo per [[body]] (host data)

    @property
    def n_boundary(self) -> int:
        return self.n - self.n_fluid

    @property
    def n_body_particles(self) -> int:
        return sum(b.n for b in self.bodies)

    @property
    def body_start(self) -> int:
        """Index of the first body particle (they are the last rows)."""
        return self.n - self.n_body_particles


@dataclass
class State:
    """Arrays advanced by a step (see :mod:`lavastruct.sph.fluid` for units and shapes).

    x, v, rho, p: the solution at t; xh, vh, rhoh, ph: the half step n*; a, drho: rates;
    mu: viscosity; active; dt [s] (1,), t [s] float64 (1,), step int32 (1,) live on the
    device so a step never syncs with the host; extra: fields owned by optional effects.
    """

    x: wp.array
    v: wp.array
    rho: wp.array
    p: wp.array
    xh: wp.array
    vh: wp.array
    rhoh: wp.array
    ph: wp.array
    a: wp.array
    drho: wp.array
    mu: wp.array
    active: wp.array
    dt: wp.array
    t: wp.array
    step: wp.array
    dt_terms: wp.array
    dt_log: wp.array
    health: wp.array
    vmax: wp.array
    extra: dict = field(default_factory=dict)

    def fields(self) -> dict[str, wp.array]:
        out = {k: getattr(self, k) for k in ("x", "v", "rho", "p", "a", "drho", "mu", "active")}
        out.update(self.extra)
        return out


def constant_viscosity(scene) -> float:
    v = scene.material.viscosity
    return v.mu if v.mu > 0 else v.nu * scene.material.density


def sph_params(scene, parts: Particles, h: float) -> SphParams:
    s = scene.solver
    d = scene.domain
    P = SphParams()
    P.h = h
    P.support = 2.0 * h
    P.alpha_d = wendland_alpha(h)
    P.eta2 = 0.01 * h * h
    P.rho0 = scene.material.density
    P.B = parts.B
    P.gamma = scene.material.gamma
    P.c0 = parts.c0
    P.delta = s.delta
    plan = plan_effects(scene)
    if plan.has("density_diffusion.molteni2009"):
        P.diffusion = DIFFUSION_MOLTENI
    elif plan.has("density_diffusion.fourtakas2019"):
        P.diffusion = DIFFUSION_FOURTAKAS
    else:
        P.diffusion = DIFFUSION_NONE
    P.visc_avg = AVG_HARMONIC if s.viscosity_average == "harmonic" else AVG_ARITHMETIC
    grad_scale = 1.0 / lattice_gradient_factor(s.h_factor) if s.lattice_renormalise else 1.0
    P.alpha_f = P.alpha_d * grad_scale
    P.visc_scale = 1.0 / morris_lattice_factor(s.h_factor, 0.01, grad_scale) if s.lattice_renormalise else 1.0
    P.gravity = wp.vec3(*scene.gravity)
    P.g_hydro = wp.vec3(*[0.0 if a in d.periodic else g for a, g in zip("xyz", scene.gravity)])
    P.lo = wp.vec3(*d.lo)
    P.hi = wp.vec3(*d.hi)
    P.periodic = wp.vec3i(*[1 if a in d.periodic else 0 for a in "xyz"])
    P.n_images = 27 if d.periodic else 1
    P.n_fluid = parts.n_fluid
    return P


def build(scene, device: str = "cpu") -> tuple[Model, State]:
    """Scene -> (Model, State) on ``device``."""
    parts = build_particles(scene)
    plan = plan_effects(scene)
    s = scene.solver
    h = s.h_factor * s.dp
    n = parts.n
    rho0 = scene.material.density
    mu0 = constant_viscosity(scene)
    P = sph_params(scene, parts, h)
    mass = np.full(n, rho0 * s.dp**3, np.float32)
    v_limit = s.v_limit if s.v_limit > 0 else 2.0 * parts.c0

    def f32(a):
        return wp.array(np.asarray(a, np.float32), dtype=float, device=device)

    def v3(a):
        return wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)

    def i32(a):
        return wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=device)

    model = Model(scene=scene, plan=plan, device=device, n=n, n_fluid=parts.n_fluid, dp=s.dp, h=h, support=2 * h,
                  rho0=rho0, c0=parts.c0, B=parts.B, gamma=scene.material.gamma, mu0=mu0, v_limit=v_limit,
                  params=P, mass=f32(mass), kind=i32(parts.kind), v_wall=v3(parts.v_wall),
                  wall_nd=wp.array(parts.wall_nd.astype(np.float32), dtype=wp.vec4, device=device), region=parts.region,
                  dynamic_boundary=1 if s.boundary_model == "dynamic" else 0)
    if parts.bodies:
        model.body_id = i32(parts.body_id)
        model.bodies = parts.bodies
    rho = parts.rho.astype(np.float32)
    p = parts.c0**2 * rho0 / scene.material.gamma * ((rho / rho0) ** scene.material.gamma - 1.0)
    state = State(x=v3(parts.x), v=v3(parts.v), rho=f32(rho), p=f32(p), xh=v3(parts.x), vh=v3(parts.v),
                  rhoh=f32(rho), ph=f32(p), a=wp.zeros(n, dtype=wp.vec3, device=device),
                  drho=wp.zeros(n, dtype=float, device=device), mu=f32(np.full(n, mu0)), active=i32(np.ones(n)),
                  dt=f32([s.dt_max]), t=wp.zeros(1, dtype=wp.float64, device=device),
                  step=wp.zeros(1, dtype=wp.int32, device=device), dt_terms=f32(np.full(4, 1e30)),
                  dt_log=f32(np.zeros(5)), health=wp.zeros(4, dtype=wp.int32, device=device),
                  vmax=wp.zeros(1, dtype=float, device=device))
    for spec in plan.fields:
        if spec.name.startswith(("cg_", "body_")):
            continue  # owned by the linear solver / the body coupling, allocated there
        if not hasattr(state, spec.name) and spec.name not in ("mass", "kind", "v_wall"):
            dtype = {"vec3": wp.vec3, "float32": float, "int32": wp.int32}[spec.dtype]
            state.extra[spec.name] = wp.zeros(n, dtype=dtype, device=device)
    return model, state


def estimate_memory(model: Model) -> int:
    """Bytes of device memory for particle arrays (rough: 4-byte scalars, 12-byte vectors)."""
    per = 4 * 12 * 4 + 6 * 4 * 3
    if model.plan.has("viscosity.implicit_zago2018"):
        from .solve.linear import neighbour_slots
        per += 5 * 12 + 3 * 4 + 8 * neighbour_slots(model.h / model.dp)
    return int(model.n * per)


def kinetic_energy(model: Model, state: State) -> float:
    v = state.v.numpy()[: model.n_fluid]
    m = model.mass.numpy()[: model.n_fluid]
    act = state.active.numpy()[: model.n_fluid] > 0
    return float(0.5 * np.sum(m[act] * np.sum(v[act] ** 2, axis=1)))


__all__ = ["Model", "State", "build", "estimate_memory", "kinetic_energy"]
