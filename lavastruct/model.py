"""Model (built once, read-only during a run), State (the solution at one instant; a run double-buffers
two) and Workspace (what a step computes besides the solution).

``build(scene, device)`` turns a validated scene into the three. Only the fields of the active
effects are allocated (see :mod:`lavastruct.effects`).
"""

from __future__ import annotations

import math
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
    """Constants and per-particle data that never change during a run, but for the row order of the fluid
    particles (solver.resort_every permutes every per-particle array's fluid rows together: solve/reorder.py).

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
    """The solution at one instant: what a step reads (``state_in``) and writes (``state_out``).

    Two States double-buffer a run (lavastruct/stepper.py), as Newton's do: a step reads one and writes
    every element of the other, so ``state_in`` is the state at t^n for the whole step and the caller
    swaps them after it. Units, shapes and dtypes (N particles, fluid then boundary, body particles last):

    x [m] vec3 (N,); v [m/s] vec3 (N,) (boundary particles: the velocity the fluid sees); rho [kg/m^3]
    float32 (N,); p [Pa] float32 (N,); active int32 (N,) 1 while inside the domain; t [s] float64 (1,);
    step int32 (1,) steps taken; extra: the fields of active effects that the step advances (effects.py
    FieldSpec ``advanced``: T [K] of heat.temperature), by name. t and step live on the device, so a step
    never syncs with the host.
    """

    x: wp.array
    v: wp.array
    rho: wp.array
    p: wp.array
    active: wp.array
    t: wp.array
    step: wp.array
    extra: dict = field(default_factory=dict)

    #: the arrays of a State, in order (extra aside)
    ARRAYS = ("x", "v", "rho", "p", "active", "t", "step")

    def fields(self) -> dict[str, wp.array]:
        """The per-particle arrays by name (x, v, rho, p, active, then the effects' advanced fields)."""
        out = {k: getattr(self, k) for k in ("x", "v", "rho", "p", "active")}
        out.update(self.extra)
        return out

    def copy(self) -> "State":
        """A new State on the same device holding a copy of every array (the second buffer of a run)."""
        return State(**{k: wp.clone(getattr(self, k)) for k in self.ARRAYS},
                     extra={k: wp.clone(a) for k, a in self.extra.items()})


@dataclass
class Workspace:
    """What a step computes besides the solution, shared by the solvers of a run and by both States:
    the half step n* of the predictor-corrector, the rates, the viscosity, the time step and the health
    counters. Nothing here is part of the solution a step hands on, except what the stepper reads at
    host syncs (dt, dt_log, health, vmax), the viscosity (a rheology sets it at the start of each stage;
    constant otherwise) and T_half of a scene whose T only sets the viscosity (set once, constant); a
    checkpoint keeps all of it.

    xh [m] vec3, vh [m/s] vec3, rhoh [kg/m^3], ph [Pa] (N,): the stage n*; a [m/s^2] vec3 (N,) and drho
    [kg/(m^3 s)] (N,): the rates of the stage last evaluated; mu [Pa s] (N,): dynamic viscosity of the
    stage; dt [s] float32 (1,): the step's dt; dt_terms (4,): per-step minima the dt limits are built from
    (sph/fluid.py compute_dt); dt_log (6,): [dt, acceleration, sound, viscous, thermal limits [s],
    smallest limit / held dt]; health int32 (8,) (compute_dt, wrap_and_check); vmax [m/s] (1,) the
    largest fluid speed since the last sync; dt_hold [s] (1,): 0, or the dt held over the current chunk
    (lavastruct/stepper.py); extra: the work fields of active effects (T_half, dTdt, surface_area,
    strain_rate ...), by name.
    """

    xh: wp.array
    vh: wp.array
    rhoh: wp.array
    ph: wp.array
    a: wp.array
    drho: wp.array
    mu: wp.array
    dt: wp.array
    dt_terms: wp.array
    dt_log: wp.array
    health: wp.array
    vmax: wp.array
    dt_hold: wp.array
    extra: dict = field(default_factory=dict)

    #: the arrays of a Workspace, in order (extra aside)
    ARRAYS = ("xh", "vh", "rhoh", "ph", "a", "drho", "mu", "dt", "dt_terms", "dt_log", "health", "vmax", "dt_hold")

    def fields(self) -> dict[str, wp.array]:
        """The per-particle arrays a frame may store (a, drho, mu, then the effects' work fields)."""
        out = {k: getattr(self, k) for k in ("a", "drho", "mu")}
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


def build(scene, device: str = "cpu") -> tuple[Model, State, Workspace]:
    """Scene -> (Model, State at t = 0, Workspace) on ``device``. Refuses (SceneError) a scene whose memory
    estimate does not fit:
    the lattice before it is built, the particle arrays before they are allocated."""
    check_memory(scene, device)
    parts = build_particles(scene)
    check_memory(scene, device, parts.n)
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
    state = State(x=v3(parts.x), v=v3(parts.v), rho=f32(rho), p=f32(p), active=i32(np.ones(n)),
                  t=wp.zeros(1, dtype=wp.float64, device=device), step=wp.zeros(1, dtype=wp.int32, device=device))
    work = Workspace(xh=v3(parts.x), vh=v3(parts.v), rhoh=f32(rho), ph=f32(p),
                     a=wp.zeros(n, dtype=wp.vec3, device=device),
                     drho=wp.zeros(n, dtype=float, device=device), mu=f32(np.full(n, mu0)), dt=f32([s.dt_max]),
                     dt_terms=f32(np.full(4, 1e30)), dt_log=f32([0, 0, 0, 0, 0, 1]),
                     health=wp.zeros(8, dtype=wp.int32, device=device), vmax=wp.zeros(1, dtype=float, device=device),
                     dt_hold=wp.zeros(1, dtype=float, device=device))
    for spec in plan.fields:
        if spec.name.startswith(("cg_", "body_")):
            continue  # owned by the linear solver / the body coupling, allocated there
        if spec.name in State.ARRAYS or spec.name in Workspace.ARRAYS or spec.name in ("mass", "kind", "v_wall"):
            continue
        dtype = {"vec3": wp.vec3, "float32": float, "int32": wp.int32}[spec.dtype]
        (state if spec.advanced else work).extra[spec.name] = wp.zeros(n, dtype=dtype, device=device)
    return model, state, work


# -- memory: estimated from the scene before anything is allocated (issue 14) -----------------------------
#: host bytes per lattice point while build_particles classifies the lattice (float64 positions, distances
#: to each solid and their temporaries, masks); measured with tracemalloc (tests/test_reliability.py)
HOST_PER_LATTICE_POINT = 120
HOST_PER_LATTICE_POINT_PER_SOLID = 55  # per [[boundary]] and per [[body]] (a distance per point each)
#: host bytes per particle of the built particle set (float64 numpy arrays of build_particles and the
#: float32 copies handed to Warp)
HOST_PER_PARTICLE = 260
#: the neighbour hash grid of each solver: wp.HashGrid(*hash_grid_dims(scene)) cell tables (two int32 per cell)
#: plus per-point keys
GRID_PER_CELL = 2 * 4
GRID_PER_POINT = 16
#: cells of a hash grid along an axis at most (Warp's usual 128^3 table; a larger domain wraps its cells onto it)
GRID_MAX_DIM = 128
GRID_MIN_DIM = 8


def hash_grid_dims(scene) -> tuple[int, int, int]:
    """Cells of the solvers' hash grid along x, y, z: the domain plus the boundary layers and one support each
    side, in cells of the support 2h, at most GRID_MAX_DIM (beyond, cells share a slot of the table). A table no
    larger than the domain needs: building a grid clears its table, which on the CPU cost 2 ms a build at
    128^3 (16.8 MB) while a 13k-particle crucible needs 21 x 29 x 16 cells. At least GRID_MIN_DIM: a query box
    (radius up to the list's 1.0001 x 2h, so at most 4 cells along an axis) must never meet one slot twice,
    which would list a candidate twice."""
    s, d = scene.solver, scene.domain
    support = 2.0 * s.h_factor * s.dp
    margin = s.boundary_layers * s.dp + support
    return tuple(int(min(GRID_MAX_DIM, max(GRID_MIN_DIM, math.ceil((d.hi[k] - d.lo[k] + 2 * margin) / support) + 1)))
                 for k in range(3))
#: Newton (scenes with bodies): collision pipeline buffers and the per-body model arrays (measured)
NEWTON_FIXED = 480_000
NEWTON_PER_BODY = 4_000


def lattice_points(scene) -> int:
    """Exact number of points of build_particles' lattice (domain + boundary layers on the non-periodic
    axes) and of the body-frame lattices of the bodies: what the build allocates per point. Python
    integers: no overflow for an absurd request (solver.dp = 1e-9)."""
    s, d = scene.solver, scene.domain
    dp = s.dp
    n = 1
    for k, ax in enumerate("xyz"):
        length = d.hi[k] - d.lo[k]
        if ax in d.periodic:
            n *= max(1, math.ceil(length / dp - 1e-9))
        else:
            m = s.boundary_layers * dp
            n *= math.ceil(m / dp - 1e-9) + math.ceil((length + m) / dp - 1e-9)
    for b in getattr(scene, "body", []):
        if b.type == "box" and len(b.size) == 3:
            nb = 1
            for e in b.size:
                nb *= max(1, math.ceil(e / dp - 1e-6))
            n += nb
    return int(n)


def device_bytes_per_particle(scene) -> float:
    """Bytes of Warp arrays per particle for this scene's effects (model, state, solvers, extensions)."""
    from .effects import plan_effects, uses_neighbour_list

    plan = plan_effects(scene)
    s = scene.solver
    # model: mass, kind, v_wall, wall_nd (36); two States: x, v, rho, p, active (2 x 36); the Workspace: xh, vh,
    # rhoh, ph, a, drho, mu (52); each solver's wet mask (4)
    n_solvers = 2 if s.scheme == "auto" else 1
    per = 36 + 2 * 36 + 52 + 4 * n_solvers
    lists = sum(uses_neighbour_list(scene, k) for k in (("explicit", "semi_implicit") if s.scheme == "auto"
                                                        else (s.scheme,)))
    if lists:
        from .solve.linear import neighbour_slots

        # the list rows and counts of each solver that uses them (a run over 2^31 entries has none: an upper bound)
        per += lists * (4 * neighbour_slots(s.h_factor) + 4)
    size = {"vec3": 12, "float32": 4, "int32": 4}
    state_names = {"x", "v", "rho", "p", "a", "drho", "mu", "active", "mass", "kind", "v_wall"}
    for spec in plan.fields:
        if spec.name.startswith(("cg_", "body_")) or spec.name in state_names:
            continue
        per += size.get(spec.dtype, 4) * (2 if spec.advanced else 1)  # an advanced field is in both States
    names = plan.names
    if any(n.startswith("heat.") for n in names):
        per += 16  # HeatExtension: mode, T_fixed, k, rhoc
    if scene.body:
        per += 4  # model.body_id
        if s.scheme != "explicit":
            per += 12  # the coupling's semi-implicit wall-velocity buffer
    if s.scheme in ("semi_implicit", "auto") and plan.has("viscosity.implicit_zago2018"):
        from .solve.linear import neighbour_slots

        lin = s.linear
        slots = neighbour_slots(s.h_factor)
        implicit = lin.implicit_walls and s.noslip != "none" and lin.operator == "assembled"
        k_max = slots if lin.operator == "assembled" else 1
        k_w = slots if implicit else 0
        per += 24  # v_new, rhs
        if lin.warm_start and lin.extrapolate:
            per += 12  # v_prev of the extrapolated guess (solve/initial_guess.py)
        per += 8 * k_max + 8 * max(k_w, 0) * 2 + 4 + 4  # cols/vals, wall and mirror ELL rows, their counts
        per += 24 + 4 + 4 + 12 + 4 + 48  # known, sb, count, wall_diag, wall_rhs, dinv, r, z, p, ap
        if implicit:
            per += 72 + 4  # BiCGSTAB vectors; the wet wall rows (boundary rows only: an upper bound)
        if lin.preconditioner == "two_level":
            per += 4 + 4 + 4  # its aggregates, those of a refresh in flight and the mirror index (solve/coarse.py;
            # its coarse matrices: estimate_memory)
    elif s.scheme in ("semi_implicit", "auto"):
        per += 24
    per += 4  # the row order's ids (solve/reorder.py)
    if s.resort_every > 0 and s.particle_order == "cells":
        # its sort keys and values (2 x (8 + 4) a fluid row) and the gathers' scratch (up to 4 words a fluid row),
        # counted for every particle: an upper bound, the fluid share being unknown before the build
        per += 24 + 16
    return float(per)


def body_particles_estimate(scene) -> int:
    """Body surface particles: box shells of boundary_layers (meshes: their bounding boxes)."""
    n, s = 0, scene.solver
    for b in getattr(scene, "body", []):
        if b.type != "box" or len(b.size) != 3:
            continue
        full, inner = 1, 1
        for e in b.size:
            c = max(1, math.ceil(e / s.dp - 1e-6))
            full *= c
            inner *= max(0, c - 2 * s.boundary_layers)
        n += full - inner
    return n


def estimate_memory(scene, n: int | None = None) -> dict:
    """Host and device memory [bytes] of a run, before anything is allocated.

    ``scene`` (or a built Model, whose counts are then used). Without ``n`` the particle count is
    bounded by the lattice (every lattice point a particle): used to refuse an impossible request before
    the lattice is built. Returns dict(lattice_points, particles, host_build (the lattice phase of
    build_particles), host_particles, device_arrays (Warp arrays), device_grid (hash grids), device
    (their sum), host (peak host: the build, plus the device arrays when the device is the CPU))."""
    nbb = None
    if isinstance(scene, Model):
        scene, n, nbb = scene.scene, scene.n, scene.n_body_particles
    lat = lattice_points(scene)
    solids = len(scene.boundary) + len(scene.body)
    host_build = lat * (HOST_PER_LATTICE_POINT + HOST_PER_LATTICE_POINT_PER_SOLID * solids)
    particles = lat if n is None else int(n)
    n_solvers = 2 if scene.solver.scheme == "auto" else 1
    dev_arrays = int(particles * device_bytes_per_particle(scene))
    lin = scene.solver.linear
    if lin.preconditioner == "two_level" and scene.solver.scheme in ("semi_implicit", "auto"):
        from .solve.coarse import AUTO_MAX

        k = lin.coarse_max or AUTO_MAX["cuda"]  # auto: the larger (CUDA's), an upper bound
        dev_arrays += 16 * k * k  # two float32 inverses and the float64 assembly buffer (solve/coarse.py)
    if scene.body:  # coupling: per body particle (index, frame offsets, normals, depth, force) and Newton's
        # model and collision pipeline (contact buffers of a fixed size: ~0.5 MB measured)
        dev_arrays += 44 * (body_particles_estimate(scene) if nbb is None else nbb)
        dev_arrays += NEWTON_FIXED + NEWTON_PER_BODY * len(scene.body)
    dev_grid = n_solvers * (GRID_PER_CELL * math.prod(hash_grid_dims(scene)) + GRID_PER_POINT * particles)
    host_particles = particles * HOST_PER_PARTICLE
    return dict(lattice_points=lat, particles=particles, particles_exact=n is not None,
                host_build=int(host_build), host_particles=int(host_particles), device_arrays=dev_arrays,
                device_grid=int(dev_grid), device=int(dev_arrays + dev_grid),
                host=int(max(host_build, host_particles)))


def available_memory(device: str) -> tuple[int | None, int | None]:
    """(host bytes available (MemAvailable), device bytes free (CUDA), None where unknown)."""
    host = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    host = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    dev = None
    if str(device).startswith("cuda"):
        try:
            dev = int(wp.get_device(device).free_memory)
        except Exception:  # noqa: BLE001 (older Warp without free_memory)
            dev = None
    return host, dev


def _gib(b: float) -> str:
    return f"{b / 2**30:.3g} GiB" if b >= 2**28 else f"{b / 2**20:.3g} MiB"


def check_memory(scene, device: str, n: int | None = None) -> dict:
    """Raise SceneError (exit 2) with the estimate and what is free when the run cannot fit."""
    from .errors import SceneError

    est = estimate_memory(scene, n)
    host_free, dev_free = available_memory(device)
    cpu = not str(device).startswith("cuda")
    # before the lattice is built: its classification; after: the particle arrays (on the host too for the CPU)
    need_host = est["host_particles"] + (est["device"] if cpu else 0) if est["particles_exact"] else est["host_build"]
    what = (f"{est['particles']:.4g} particles" if est["particles_exact"] else
            f"a lattice of {est['lattice_points']:.4g} points (domain plus {scene.solver.boundary_layers} boundary "
            f"layers at dp = {scene.solver.dp:g} m)")
    if host_free is not None and need_host > host_free:
        raise SceneError(f"memory: this scene needs ~{_gib(need_host)} of host memory ({what}), "
                         f"{_gib(host_free)} is available; increase solver.dp, shrink domain or reduce "
                         f"solver.boundary_layers")
    if est["particles_exact"]:
        ell_array_limit(scene, est["particles"])
    if not cpu and dev_free is not None and est["particles_exact"] and est["device"] > dev_free:
        raise SceneError(f"memory: this scene needs ~{_gib(est['device'])} of memory on {device} ({what}), "
                         f"{_gib(dev_free)} is free; increase solver.dp or shrink the fluid regions")
    return est


#: elements of one Warp array at most (its shape is limited to 2^31 - 1)
ARRAY_MAX_ELEMENTS = 2**31 - 1


def ell_array_limit(scene, n: int) -> None:
    """Refuse (SceneError) a semi-implicit run whose assembled viscous operator would not fit one Warp array:
    its ELL rows hold n x neighbour_slots entries (solve/linear.py): 16.7M particles at h = 1.3 dp (128 slots).
    Unlike the neighbour list, which then falls back to the grid query, the assembled rows have no fallback."""
    from .effects import plan_effects
    from .errors import SceneError
    from .solve.linear import neighbour_slots

    s = scene.solver
    # the effect is active only for a semi-implicit solver (scheme semi_implicit or auto)
    if s.linear.operator != "assembled" or not plan_effects(scene).has("viscosity.implicit_zago2018"):
        return
    slots = neighbour_slots(s.h_factor)
    if n * slots > ARRAY_MAX_ELEMENTS:
        raise SceneError(f"solver.linear.operator: the assembled viscous operator of {n:.4g} particles needs "
                         f"{n * slots:.4g} entries ({slots} a row), more than one array holds ({ARRAY_MAX_ELEMENTS}); "
                         f'use solver.linear.operator = "matrix_free" (walls lagged, CG) or a larger solver.dp')


def kinetic_energy(model: Model, state: State) -> float:
    """Kinetic energy [J] of the active fluid particles of ``state``."""
    v = state.v.numpy()[: model.n_fluid]
    m = model.mass.numpy()[: model.n_fluid]
    act = state.active.numpy()[: model.n_fluid] > 0
    return float(0.5 * np.sum(m[act] * np.sum(v[act] ** 2, axis=1)))


__all__ = ["Model", "State", "Workspace", "build", "estimate_memory", "check_memory", "kinetic_energy"]
