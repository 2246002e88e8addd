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
    warm_start: bool = param(True, doc="start from the current velocity")


@dataclass(kw_only=True)
class SolverConfig:
    """Discretisation and time integration."""

    dp: float = param(unit="m", doc="particle spacing", gt=0)
    h_factor: float = param(1.3, doc="smoothing length h = h_factor * dp (Wendland C2 support 2h)", gt=0.5, le=3.0)
    scheme: str = param("explicit", choices=("explicit", "semi_implicit", "auto"),
                        doc="GPUSPH predictor-corrector, explicit or with implicit viscosity; auto picks the cheaper per chunk of steps")
    t_end: float = param(unit="s", doc="simulated end time", gt=0)
    dt_max: float = param(1e-3, unit="s", doc="upper bound on the time step", gt=0)
    dt_min: float = param(1e-9, unit="s", doc="a step below this is a blow-up: the run stops with a diagnosis", gt=0)
    c0: float = param(0.0, unit="m/s", doc="reference sound speed; 0 = 10 x max(expected speed, sqrt(2 |g| H_fluid))", ge=0)
    v_expected: float = param(0.0, unit="m/s", doc="expected maximum flow speed used to set c0 (0 = from gravity)", ge=0)
    boundary_model: str = param("dynamic", choices=("dynamic", "dummy"),
                                doc="dynamic boundary particles (Crespo et al. 2007) or dummy particles with pressure "
                                    "extrapolation and no-slip (Adami, Hu & Adams 2012)")
    noslip: str = param("morris1997", choices=("none", "adami2012", "morris1997"),
                        doc="velocity of boundary particles in the viscous term: none (the wall velocity), adami2012 "
                            "(2 v_wall - Shepard average of the fluid), morris1997 (fluid velocity mirrored through "
                            "the wall surface by the ratio of distances, Morris, Fox & Zhu 1997 sec. 3)")
    boundary_layers: int = param(3, doc="boundary particle layers (must cover the 2h support)", gt=0)
    density_diffusion: str = param("fourtakas2019", choices=("none", "molteni2009", "fourtakas2019"),
                                   doc="delta-SPH density diffusion: Molteni & Colagrossi 2009, or the same with the "
                                       "hydrostatic part removed (Fourtakas et al. 2019)")
    delta: float = param(0.1, doc="density diffusion coefficient", ge=0)
    viscosity_average: str = param("arithmetic", choices=("arithmetic", "harmonic"),
                                   doc="pair viscosity in the Morris term")
    lattice_renormalise: bool = param(True, doc="scale the kernel gradient and the Morris operator so they are exact "
                                                "for linear / quadratic fields on the initial lattice (2.1% and 3.1% at "
                                                "h = 1.3 dp; see sph/kernels.py)")
    v_limit: float = param(0.0, unit="m/s", doc="a speed above this is a blow-up (0 = 2 c0)", ge=0)
    sync_interval: int = param(20, doc="steps between host reads of time and health (output, progress)", gt=0)
    cuda_graph: bool = param(True, doc="capture a step in a CUDA graph when running on CUDA")
    cfl: CflConfig = section(CflConfig)
    linear: LinearSolverConfig = section(LinearSolverConfig)


@dataclass(kw_only=True)
class ViscosityConfig:
    """Viscosity law (rheology)."""

    law: str = param("constant", choices=("constant",), doc="rheology law")
    nu: float = param(0.0, unit="m^2/s", doc="kinematic viscosity (constant law); give nu or mu", ge=0)
    mu: float = param(0.0, unit="Pa s", doc="dynamic viscosity (constant law); give nu or mu", ge=0)


@dataclass(kw_only=True)
class MaterialConfig:
    """The fluid."""

    density: float = param(unit="kg/m^3", doc="reference density rho0", gt=0)
    eos: str = param("tait", choices=("tait",), doc="equation of state p = B((rho/rho0)^gamma - 1), B = c0^2 rho0/gamma")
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
                                  doc="wall velocity (tangential motion of a static surface, e.g. a Couette lid)", length=3)


@dataclass(kw_only=True)
class OutputConfig:
    """What the run writes."""

    interval: float = param(0.0, unit="s", doc="time between frames (0 = 20 frames over t_end)", ge=0)
    boundary: bool = param(False, doc="also write boundary particles (positions, pressure) in every frame")
    checkpoint: bool = param(True, doc="keep checkpoint.h5, the last healthy state, at every frame")


@dataclass(kw_only=True)
class Scene:
    """A lavastruct scene."""

    name: str = param("scene", doc="scene name")
    description: str = param("", doc="free text")
    gravity: list[float] = param([0.0, 0.0, -9.81], unit="m/s^2", doc="body acceleration (gravity or a driving force)", length=3)
    effects_disable: list[str] = param([], doc="effects to switch off by name (see `lavastruct validate`)")
    domain: DomainConfig = param(doc=DomainConfig.__doc__)
    solver: SolverConfig = param(doc=SolverConfig.__doc__)
    material: MaterialConfig = param(doc=MaterialConfig.__doc__)
    fluid: list[FluidRegion] = param(doc="fluid regions ([[fluid]] tables), at least one")
    boundary: list[BoundaryConfig] = param([], doc="static boundaries ([[boundary]] tables)")
    output: OutputConfig = section(OutputConfig)
    source: str = field(default="", metadata=dict(internal=True))
