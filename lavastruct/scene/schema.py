"""Scene schema: nested dataclasses whose fields carry unit, default and documentation.

Every key a scene file may contain is a field below. ``lavastruct.scene.loader`` walks these
dataclasses to validate a TOML document (unknown keys, wrong types, missing required keys,
out-of-range values), and ``lavastruct schema`` prints them as the reference table in
``docs/scenes.md``. SI units everywhere, Z up.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field
from typing import Any

REQUIRED = MISSING


def param(default: Any = REQUIRED, *, unit: str = "", doc: str = "", choices: tuple | None = None,
          gt: float | None = None, ge: float | None = None, le: float | None = None,
          length: int | None = None):
    """A scene key. ``gt``/``ge``/``le`` bound numbers (or every element of a list)."""
    meta = dict(unit=unit, doc=doc, choices=choices, gt=gt, ge=ge, le=le, length=length)
    if isinstance(default, (list, dict)):
        value = default
        return field(default_factory=lambda: type(value)(value), metadata=meta)
    if default is REQUIRED:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def section(cls):
    """A nested table with its own defaults."""
    return field(default_factory=cls, metadata=dict(doc=cls.__doc__ or ""))


@dataclass(kw_only=True)
class DomainConfig:
    """The box particles may live in; particles leaving it through a non-periodic face are
    deactivated and counted."""

    lo: list[float] = param(unit="m", doc="lower corner (x, y, z)", length=3)
    hi: list[float] = param(unit="m", doc="upper corner (x, y, z)", length=3)
    periodic: list[str] = param([], doc='periodic axes, any of "x", "y", "z"; their length must be a multiple of dp')


@dataclass(kw_only=True)
class CflConfig:
    """Coefficients of the time-step conditions dt <= min(C1 sqrt(h/|a|), C2 h/c,
    C3 rho h^2/mu, C4 rho c_p h^2/k) (GPUSPH, Zago et al. 2018)."""

    C1: float = param(0.25, doc="acceleration condition", gt=0)
    C2: float = param(0.25, doc="sound-speed (CFL) condition", gt=0)
    C3: float = param(0.125, doc="viscous condition (explicit scheme only)", gt=0)
    C4: float = param(0.1, doc="thermal condition (only when heat is simulated)", gt=0)


@dataclass(kw_only=True)
class LinearSolverConfig:
    """The linear solves of the semi-implicit scheme (one per velocity component)."""

    preset: str = param("customized", choices=("optimal", "customized", "custom"),
                        doc='"optimal": iterate to the smallest reachable residual (stops on stagnation); '
                            '"customized": relative residual at float32 machine epsilon (1.19e-7); '
                            '"custom": use `tolerance`')
    tolerance: float = param(1e-6, doc="relative residual |r|/|b| per component (preset = custom)", gt=0)
    max_iterations: int = param(500, doc="iterations per solve before it is reported as not converged", gt=0)
    operator: str = param("assembled", choices=("assembled", "matrix_free"),
                          doc="assemble the Morris operator once per solve (ELL rows) or recompute it in every product")
    warm_start: bool = param(True, doc="start each solve from a known velocity (u^n for the predictor, u* for the "
                                       "corrector) instead of the right-hand side")
    extrapolate: bool = param(True, doc="with warm_start: start from the line through the two latest velocities "
                                        "instead (u^n + (dt/2)(u^n - u^(n-1))/(t^n - t^(n-1)), 2 u* - u^n; "
                                        "solve/initial_guess.py): fewer iterations, the same tolerance")
    preconditioner: str = param("jacobi", choices=("jacobi", "two_level"),
                                doc='"jacobi": D^-1; "two_level": D^-1 plus a coarse correction on aggregates of '
                                    'the fluid (solve/coarse.py): fewer iterations where the viscous term dominates')
    coarse_cell: float = param(2.0, doc="two_level: side of an aggregate's cell [h] (grown until at most "
                                        "coarse_max aggregates)", gt=0)
    coarse_max: int = param(0, doc="two_level: most aggregates (the coarse inverse is dense: coarse_max^2 float32 "
                                   "twice); 0 = auto: 2048 on CUDA; on the CPU one per 80 fluid particles within "
                                   "[256, 2048] (the dense product runs on a few cores there: its cost is paid "
                                   "against the fluid rows' work)",
                            ge=0)
    coarse_every: int = param(500, doc="two_level: steps between refreshes of the aggregates and the coarse "
                                       "inverse (host work at the end of a chunk; one begins only once the one "
                                       "before is installed, so at least coarse_lag steps apart)", gt=0)
    coarse_lag: int = param(-1, doc="two_level: steps from a refresh's assembly to the first solve that uses its "
                                    "inverse, which the host computes meanwhile while the device steps on (the "
                                    "end of the first chunk that many steps later; 0: the same chunk end, the "
                                    "host waits; a run's first refresh is installed at once); -1 = auto: 400 on "
                                    "CUDA, 0 on the CPU (where the host's cores are the device's)", ge=-1)
    implicit_walls: bool = param(True, doc="solve the no-slip wall velocity (solver.noslip) with the unknowns "
                                           "(non-symmetric: BiCGSTAB; assembled operator only) instead of lagging "
                                           "it one stage (symmetric: CG)")


@dataclass(kw_only=True)
class SolverConfig:
    """Discretisation and time integration."""

    dp: float = param(unit="m", doc="particle spacing", gt=0)
    h_factor: float = param(1.3, doc="smoothing length h = h_factor * dp (Wendland C2 support 2h)", gt=0.5, le=3.0)
    scheme: str = param("explicit", choices=("explicit", "semi_implicit", "auto"),
                        doc="GPUSPH predictor-corrector, explicit or with implicit viscosity; auto picks the cheaper "
                            "per chunk of steps")
    t_end: float = param(unit="s", doc="simulated end time", gt=0)
    dt_max: float = param(1e-3, unit="s", doc="upper bound on the time step", gt=0)
    dt_min: float = param(1e-9, unit="s", doc="a step below this is a blow-up: the run stops with a diagnosis", gt=0)
    c0: float = param(0.0, unit="m/s", doc="reference sound speed; 0 = 10 x max(expected speed, sqrt(2 |g| H_fluid))",
                      ge=0)
    v_expected: float = param(0.0, unit="m/s", doc="expected maximum flow speed used to set c0 (0 = from gravity)",
                              ge=0)
    boundary_model: str = param("dynamic", choices=("dynamic", "dummy"),
                                doc="dynamic boundary particles (Crespo et al. 2007) or dummy particles with pressure "
                                    "extrapolation and no-slip (Adami, Hu & Adams 2012)")
    noslip: str = param("morris1997", choices=("none", "adami2012", "morris1997"),
                        doc="velocity of boundary particles in the viscous term: none (the wall velocity), adami2012 "
                            "(2 v_wall - Shepard average of the fluid), morris1997 (fluid velocity mirrored through "
                            "the wall surface by the ratio of distances, Morris, Fox & Zhu 1997 sec. 3)")
    boundary_layers: int = param(3, doc="boundary particle layers (must cover the 2h support; 6 do at h_factor 3)",
                                 gt=0, le=32)
    density_diffusion: str = param("fourtakas2019", choices=("none", "molteni2009", "fourtakas2019"),
                                   doc="delta-SPH density diffusion: Molteni & Colagrossi 2009, or the same with the "
                                       "hydrostatic part removed (Fourtakas et al. 2019)")
    delta: float = param(0.1, doc="density diffusion coefficient", ge=0)
    viscosity_average: str = param("arithmetic", choices=("arithmetic", "harmonic"),
                                   doc="pair viscosity in the Morris term")
    lattice_renormalise: bool = param(True, doc="scale the kernel gradient and the Morris operator so they are exact "
                                                "for linear / quadratic fields on the initial lattice (2.1% and 3.1% "
                                                "at h = 1.3 dp; see sph/kernels.py)")
    v_limit: float = param(0.0, unit="m/s", doc="a speed above this is a blow-up (0 = 2 c0)", ge=0)
    sync_interval: int = param(20, doc="steps between host reads of time and health (output, progress)", gt=0)
    cuda_graph: bool = param(True, doc="capture a step in a CUDA graph when running on CUDA")
    dt_hold: str = param("auto", choices=("auto", "on", "off"),
                         doc="hold dt fixed over each chunk of sync_interval steps, at the largest of dt_max "
                             "2^(-k/16) below dt_hold_safety x the last step's limit, so that a step with bodies "
                             "(Newton takes dt on the host) is captured in a CUDA graph; a held dt above a step's "
                             "own limit is counted and lowers the next chunk's; auto: on for scenes with bodies "
                             "when the step would otherwise be captured (CUDA, cuda_graph)")
    dt_hold_safety: float = param(0.9, doc="held dt / the last step's dt limit (dt_hold)", gt=0, le=1)
    skip_dry_boundary: bool = param(True, doc="boundary particles with no fluid within the kernel support skip "
                                              "their neighbour loops (same results; false: every boundary "
                                              "particle runs them, for comparison)")
    neighbour_list: str = param("auto", choices=("auto", "on", "off"),
                                doc="query the hash grid once per particle and stage and let every neighbour pass "
                                    "of the stage read that list (same results: the same pairs in the same order); "
                                    "off: every pass queries the grid; auto: on where a stage has more than two "
                                    "neighbour passes (the semi-implicit viscous operator, heat transfer, a yield "
                                    "stress), off for the explicit step of an isothermal Newtonian fluid, whose "
                                    "two passes did not pay for the list on the CPU")
    cpu_threads: int = param(0, choices=(0, 1, 2, 4, 8),
                             doc="threads of a CPU run's neighbour passes and Krylov products, each launch split "
                                 "in interleaved blocks of rows (same results: each row computed alike, the "
                                 "reductions in the same order); 0 = auto: $LAVASTRUCT_CPU_THREADS, else the "
                                 "usable cores (at most 8) rounded down to a power of two; ignored on CUDA")
    particle_order: str = param("cells", choices=("cells", "lattice"),
                                doc="memory order of the particles, set at build: cells = the fluid and the "
                                    "boundary each sorted by the Z-order of their 2h cells, so that neighbours "
                                    "sit at nearby indices (the fluid sorted again every resort_every steps); "
                                    "lattice = the build lattice's x-y-z order, never re-sorted (for "
                                    "comparison; the same particles, results equal up to float32 rounding)")
    resort_every: int = param(100, ge=0,
                              doc="steps between re-sorts of the fluid into the Z-order of its 2h cells (with "
                                  "particle_order = cells), at the start of a chunk on the device, so that a "
                                  "flowing fluid keeps its neighbours at nearby indices; every per-particle array "
                                  "follows, frames stay in build order (results equal up to float32 rounding); "
                                  "0 = never")
    cfl: CflConfig = section(CflConfig)
    linear: LinearSolverConfig = section(LinearSolverConfig)


@dataclass(kw_only=True)
class ViscosityConfig:
    """Viscosity law (rheology)."""

    law: str = param("constant", choices=("constant", "vft", "arrhenius"),
                     doc="rheology law: constant; vft: log10(mu) = vft_A + vft_B / (T - vft_C) (Vogel-Fulcher-Tammann, "
                         "GPUSPH lava test); arrhenius: mu = mu_ref exp(E_a / R (1/T - 1/T_ref)); the temperature laws "
                         "need the temperature field (see [heat])")
    nu: float = param(0.0, unit="m^2/s", doc="kinematic viscosity (constant law); give nu or mu", ge=0)
    mu: float = param(0.0, unit="Pa s", doc="dynamic viscosity (constant law); give nu or mu", ge=0)
    vft_A: float = param(-5.94, doc="VFT constant A (log10 of Pa s)")
    vft_B: float = param(5500.0, unit="K", doc="VFT constant B")
    vft_C: float = param(610.0, unit="K", doc="VFT constant C (the viscosity diverges at T = C; capped)", ge=0)
    mu_ref: float = param(0.0, unit="Pa s", doc="Arrhenius viscosity at T_ref", ge=0)
    T_ref: float = param(0.0, unit="K", doc="Arrhenius reference temperature", ge=0)
    E_a: float = param(0.0, unit="J/mol", doc="Arrhenius activation energy", ge=0)
    mu_max: float = param(0.0, unit="Pa s",
                          doc="upper cap on the viscosity (0 = none); with nu_max the smaller applies", ge=0)
    nu_max: float = param(0.0, unit="m^2/s", doc="upper cap on the kinematic viscosity, mu <= nu_max rho0 (0 = none; "
                                                  "the source uses 46.45, 81.93 and 67258)", ge=0)
    yield_law: str = param("none", choices=("none", "bingham", "herschel_bulkley"),
                           doc="yield stress (Papanastasiou 1987 regularisation): mu_eff = mu_T gd^(n-1) + "
                               "tau_y (1 - exp(-m gd)) / gd, gd the strain-rate norm, mu_T the law above "
                               "(Herschel-Bulkley consistency in Pa s^n), then capped")
    yield_stress: float = param(0.0, unit="Pa", doc="yield stress tau_y (yield_stress_law = constant)", ge=0)
    yield_stress_law: str = param("constant", choices=("constant", "dragoni1989"),
                                  doc="tau_y of the yield law: constant (yield_stress); dragoni1989: tau_y(T) = "
                                      "dragoni_b (exp(dragoni_c (dragoni_T_liquidus - T)) - 1) below the liquidus, 0 "
                                      "above (Dragoni 1989, Bull. Volcanol. 51:88), per particle from T when heat is "
                                      "simulated, else once at the fluid's initial temperature (fluid[].temperature "
                                      "or heat.T_fluid; no temperature field is allocated)")
    dragoni_b: float = param(0.01, unit="Pa", doc="dragoni1989 yield-strength scale b (typical basalt: 0.01)", gt=0)
    dragoni_c: float = param(0.08, unit="1/K", doc="dragoni1989 undercooling coefficient c (typical basalt: 0.08)",
                             gt=0)
    dragoni_T_liquidus: float = param(0.0, unit="K", doc="dragoni1989 liquidus temperature T_L (tau_y = 0 at and "
                                                         "above it); required by dragoni1989", ge=0)
    flow_index: float = param(1.0, doc="Herschel-Bulkley index n (bingham: 1)", gt=0)
    regularisation: float = param(100.0, unit="s", doc="Papanastasiou exponent m (mu_eff -> mu_T + tau_y m at rest)",
                                  gt=0)


@dataclass(kw_only=True)
class MaterialConfig:
    """The fluid."""

    density: float = param(unit="kg/m^3", doc="reference density rho0", gt=0)
    eos: str = param("tait", choices=("tait",),
                     doc="equation of state p = B((rho/rho0)^gamma - 1), B = c0^2 rho0/gamma")
    gamma: float = param(7.0, doc="Tait exponent", gt=0)
    viscosity: ViscosityConfig = section(ViscosityConfig)


@dataclass(kw_only=True)
class FluidRegion:
    """A region filled with fluid at spacing dp on the global lattice."""

    type: str = param(choices=("box", "mesh"), doc="box (lo, hi) or a closed mesh (file)")
    lo: list[float] = param([], unit="m", doc="box lower corner", length=3)
    hi: list[float] = param([], unit="m", doc="box upper corner", length=3)
    file: str = param("", doc="mesh file (STL/OBJ/PLY), relative to the scene file or geometry/")
    scale: float = param(1.0, doc="mesh scale factor", gt=0)
    translate: list[float] = param([0.0, 0.0, 0.0], unit="m", doc="mesh translation", length=3)
    velocity: list[float] = param([0.0, 0.0, 0.0], unit="m/s", doc="initial velocity", length=3)
    temperature: float = param(0.0, unit="K", doc="initial temperature (0 = heat.T_fluid; thermal scenes only)", ge=0)
    hydrostatic: bool = param(True, doc="initialise density from the hydrostatic pressure below the region's top")


@dataclass(kw_only=True)
class BoundaryConfig:
    """A static solid sampled with boundary particles (layers inside its surface)."""

    type: str = param(choices=("box", "tank", "plane", "incline", "mesh"),
                      doc="box: solid block; tank: open-top container whose inside is lo..hi; plane: half-space "
                          "below `point` with `normal`; incline: plane through `point` tilted by `angle` about `axis`; "
                          "mesh: closed mesh file")
    lo: list[float] = param([], unit="m", doc="box/tank lower corner (tank: inner)", length=3)
    hi: list[float] = param([], unit="m", doc="box/tank upper corner (tank: inner)", length=3)
    open_faces: list[str] = param(["+z"], doc='tank faces left open, any of "-x","+x","-y","+y","-z","+z"')
    point: list[float] = param([0.0, 0.0, 0.0], unit="m", doc="plane/incline: a point on the surface", length=3)
    normal: list[float] = param([0.0, 0.0, 1.0], doc="plane: outward normal (into the fluid)", length=3)
    angle: float = param(0.0, unit="deg", doc="incline: tilt of the surface about `axis` (positive lowers +x)")
    axis: str = param("y", choices=("x", "y"), doc="incline: tilt axis")
    file: str = param("", doc="mesh file (STL/OBJ/PLY), relative to the scene file or geometry/")
    scale: float = param(1.0, doc="mesh scale factor", gt=0)
    translate: list[float] = param([0.0, 0.0, 0.0], unit="m", doc="mesh translation", length=3)
    velocity: list[float] = param([0.0, 0.0, 0.0], unit="m/s",
                                  doc="wall velocity (tangential motion of a static surface, e.g. a Couette lid)",
                                  length=3)
    temperature: float = param(0.0, unit="K",
                               doc="initial (fixed: constant) temperature (0 = heat.T_ground; thermal scenes only)",
                               ge=0)
    thermal: str = param("fixed", choices=("fixed", "conducting"),
                         doc="fixed: the solid keeps its temperature; conducting: it heats up with its own density, "
                             "cp and k")
    k: float = param(1.5, unit="W/(m K)", doc="thermal conductivity of the solid (0 = adiabatic)", ge=0)
    cp: float = param(1000.0, unit="J/(kg K)", doc="specific heat of the solid (conducting)", gt=0)
    density: float = param(2500.0, unit="kg/m^3", doc="density of the solid (conducting: heat capacity)", gt=0)


@dataclass(kw_only=True)
class HeatConfig:
    """Heat transfer (temperature field T). Active when conduction or cooling is on, or the viscosity law depends on T;
    an isothermal scene allocates no temperature."""

    conduction: str = param("none", choices=("none", "cleary_monaghan1999"),
                            doc="SPH conduction (Cleary & Monaghan 1999, harmonic-mean conductivity between materials)")
    cooling: str = param("none", choices=("none", "radiation_convection"),
                         doc="free-surface loss eps sigma (T^4 - T_air^4) + h_c (T - T_air) on particles detected as "
                             "free surface (kernel-sum deficit), area from the colour gradient")
    cp: float = param(1150.0, unit="J/(kg K)", doc="specific heat of the fluid", gt=0)
    k: float = param(2.0, unit="W/(m K)", doc="thermal conductivity of the fluid", ge=0)
    T_fluid: float = param(1323.0, unit="K", doc="initial fluid temperature (a region's temperature overrides it)",
                           gt=0)
    T_ground: float = param(300.0, unit="K", doc="temperature of solids (a boundary's temperature overrides it)", gt=0)
    T_air: float = param(300.0, unit="K", doc="ambient air temperature", gt=0)
    emissivity: float = param(0.95, doc="surface emissivity eps", ge=0, le=1)
    h_c: float = param(10.0, unit="W/(m^2 K)", doc="convective heat-transfer coefficient to air", ge=0)
    surface_threshold: float = param(0.99, doc="a particle whose kernel sum is below this fraction of the full lattice "
                                               "value is free surface (flat lattice surface: first layer 0.789, "
                                               "second 0.9965)", gt=0, le=1)


@dataclass(kw_only=True)
class BodyConfig:
    """A rigid body simulated by Newton and two-way coupled with the fluid: a wall tile or a
    floating object. Its surface is sampled with boundary particles in the body frame."""

    name: str = param(doc="unique name (HDF5 group /bodies/<name>)")
    type: str = param(choices=("box", "mesh"), doc="box (size) or a closed mesh (file)")
    size: list[float] = param([], unit="m", doc="box: full extents (x, y, z) in the body frame", length=3)
    file: str = param("", doc="mesh file (STL/OBJ/PLY), relative to the scene file or geometry/")
    scale: float = param(1.0, doc="mesh scale factor", gt=0)
    translate: list[float] = param([0.0, 0.0, 0.0], unit="m", doc="mesh: translation applied to its vertices "
                                   "before the pose (box: ignored)", length=3)
    position: list[float] = param([0.0, 0.0, 0.0], unit="m", doc="world position of the body frame origin (box: its "
                                  "centre; mesh: the mesh's own origin after scale and translate)", length=3)
    rotation: list[float] = param([0.0, 0.0, 0.0], unit="deg", doc="initial orientation, rotations about x, then y, "
                                  "then z (extrinsic)", length=3)
    density: float = param(0.0, unit="kg/m^3", doc="body density (mass, COM and inertia from the shape); give "
                           "density or mass", ge=0)
    mass: float = param(0.0, unit="kg", doc="body mass (density = mass / volume); give density or mass", ge=0)
    friction: float = param(0.6, doc="Coulomb friction coefficient against the ground and other bodies", ge=0)
    restitution: float = param(0.0, doc="restitution coefficient of rigid contacts", ge=0, le=1)
    mode: str = param("free", choices=("fixed", "resting", "jointed", "free"),
                      doc="fixed: kinematic, never moves (pure load measurement); resting: on the ground and its "
                          "neighbours, may slide or topple; jointed: held by a fixed joint to the world that is "
                          "released when the fluid force exceeds break_force; free: a floating object")
    break_force: float = param(0.0, unit="N", doc="jointed: release when |fluid force| exceeds this (0 = never)", ge=0)
    velocity: list[float] = param([0.0, 0.0, 0.0], unit="m/s", doc="initial COM velocity", length=3)
    external_force: list[float] = param([0.0, 0.0, 0.0], unit="N", doc="constant force at the COM, world frame, added "
                                        "to the fluid's (a towed body; the buoyant weight of a sphere sedimenting in a "
                                        "periodic array)", length=3)
    base_point: list[float] = param([], unit="m", doc="a point of the line about which the overturning moment is "
                                    "taken (default: bottom centre of the body's initial bounding box)", length=3)
    base_axis: list[float] = param([0.0, 1.0, 0.0], doc="direction of that line", length=3)


@dataclass(kw_only=True)
class CouplingConfig:
    """Two-way coupling of the fluid with the rigid bodies (Newton, SolverXPBD). Staggered:
    every fluid step the bodies receive the fluid force of the corrector stage, Newton advances
    them by dt in `substeps` substeps, and the body particles are placed from the new poses."""

    substeps: int = param(4, doc="Newton substeps per fluid step", gt=0)
    iterations: int = param(10, doc="XPBD constraint iterations per substep", gt=0)
    contact_relaxation: float = param(1.0, doc="XPBD rigid-contact relaxation (Newton's rigid_contact_relaxation; "
                                               "its default 0.8 left resting tiles of a stack with a 1.7 mm/s "
                                               "velocity residual, 1.0 with 0.2 mm/s)", gt=0, le=1)
    relaxation: float = param(1.0, doc="force under-relaxation w: applied = w F + (1 - w) applied_previous "
                                       "(1 = none; < 1 damps light-body oscillations, see README)", gt=0, le=1)
    static_shapes: bool = param(True, doc="give Newton static shapes matching the scene's plane, box and tank "
                                          "boundaries (ground and walls for the bodies)")
    ground_plane: bool = param(False, doc="also add a ground plane at ground_height")
    ground_height: float = param(0.0, unit="m", doc="height of that ground plane")
    ground_friction: float = param(0.6, doc="friction coefficient of those static shapes (Newton averages the two "
                                            "coefficients of a contact)", ge=0)
    slide_distance: float = param(0.0, unit="m", doc="status 'slid' once the COM moved this far horizontally "
                                                      "(0 = dp/2)", ge=0)
    lift_distance: float = param(0.0, unit="m", doc="status 'lifted' once the COM rose this far against gravity "
                                                    "(0 = dp/2)", ge=0)
    topple_angle: float = param(10.0, unit="deg", doc="status 'toppled' once the body tilted by this angle", gt=0)


@dataclass(kw_only=True)
class ProbeConfig:
    """A measuring point sampled during the run (DualSPHysics MeasureTool / GPUSPH test points): a pressure
    or velocity point (Shepard-normalised SPH interpolation over the fluid) or a free-surface height gauge
    (highest point of a vertical line where the fluid's kernel sum reaches 0.5). Stored under /probes/<name>."""

    name: str = param(doc="unique name (HDF5 group /probes/<name>, label in probes.csv)")
    quantity: str = param(choices=("pressure", "velocity", "height"),
                          doc="pressure [Pa]; velocity (3 components) [m/s]; height: free-surface elevation on "
                              "the vertical line through (x, y) above z [m]")
    position: list[float] = param(unit="m", doc="world position at t = 0; height: the gauge is the vertical line "
                                  "through (x, y) and z is the lowest point searched (e.g. the floor)", length=3)
    body: str = param("", doc="name of a [[body]] the probe moves with rigidly (position given at t = 0; it must "
                              "lie within dp of that body's surface); empty = fixed in space")
    interval: float = param(0.0, unit="s", doc="time between samples: 0 = every step, else at the first step at "
                                               "or after each multiple of interval", ge=0)


@dataclass(kw_only=True)
class OutputConfig:
    """What the run writes."""

    interval: float = param(0.0, unit="s", doc="time between frames (0 = 20 frames over t_end)", ge=0)
    boundary: bool = param(False, doc="also write boundary particles (positions, pressure) in every frame")
    checkpoint: bool = param(True, doc="keep checkpoint.h5, the last healthy state (at t = 0, at every frame and "
                                       "as set below); `lavastruct run --resume` continues from it")
    checkpoint_every_steps: int = param(0, doc="also checkpoint at the first host sync after every this many steps "
                                               "(0 = only at frames)", ge=0)
    checkpoint_every_minutes: float = param(0.0, unit="min", doc="also checkpoint at the first host sync after this "
                                                                 "much wall time since the last one (0 = off)", ge=0)


@dataclass(kw_only=True)
class Scene:
    """A lavastruct scene."""

    name: str = param("scene", doc="scene name; the default output directory is runs/<name> (no '/', '\\\\', "
                                   "':' or control characters, not only dots)")
    description: str = param("", doc="free text")
    gravity: list[float] = param([0.0, 0.0, -9.81], unit="m/s^2", doc="body acceleration (gravity or a driving force)",
                                 length=3)
    effects_disable: list[str] = param([], doc="effects to switch off by name (see `lavastruct validate`)")
    domain: DomainConfig = param(doc=DomainConfig.__doc__)
    solver: SolverConfig = param(doc=SolverConfig.__doc__)
    material: MaterialConfig = param(doc=MaterialConfig.__doc__)
    fluid: list[FluidRegion] = param(doc="fluid regions ([[fluid]] tables), at least one")
    boundary: list[BoundaryConfig] = param([], doc="static boundaries ([[boundary]] tables)")
    body: list[BodyConfig] = param([], doc="rigid bodies coupled with the fluid ([[body]] tables, Newton)")
    coupling: CouplingConfig = section(CouplingConfig)
    heat: HeatConfig = section(HeatConfig)
    probe: list[ProbeConfig] = param([], doc="pressure / velocity / free-surface height probes ([[probe]] tables), "
                                         "sampled on the device every step or every `interval`")
    output: OutputConfig = section(OutputConfig)
    source: str = field(default="", metadata=dict(internal=True))
