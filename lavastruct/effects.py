"""Physical effects: what each reads, writes and launches, the scene predicate that activates it,
the fields it owns and the class of its step hooks.

An effect is one module: the module of its method declares it (``EFFECT = Effect(...)``, or
``EFFECTS = (...)`` for the closely related variants one module implements), next to its kernels or,
for the core SPH terms, in ``lavastruct/sph/terms/`` with a docstring naming the kernel that
implements the term. This module keeps the machinery (FieldSpec, Effect, EffectPlan, plan_effects,
the rules the solvers share) and ONE ordered table, ``TABLE``: effect name -> "module:ATTR" of its
declaration, in the order of the step hooks. A declaration is imported on first use (``effect``),
never when this module is imported (the declaration modules import from here: no cycle); an unknown
name is an error naming the known effects, and so is a declaration whose name differs from its key.
``EFFECTS`` (every declaration, in table order) is computed on use.

The step is composed once, from the active list (``plan_effects``: the effects whose predicate holds,
in table order): an absent effect allocates no field, builds no step hook (its ``runtime`` class is
resolved only when active: Newton only for scenes with bodies) and launches no kernel.
``lavastruct validate`` prints this list and the kernels the step launches; tests check both (an
isothermal scene has no temperature field and no thermal kernel; a scene with no bodies builds no
coupling; tests/test_composed_step.py counts the launches of every shipped scene).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable


@dataclass(frozen=True)
class FieldSpec:
    """A per-particle array an effect owns: name, Warp dtype name, unit, shape. ``advanced``: the step
    advances it (part of the solution: one array in each of the two States, model.State.extra); else a
    work field of the step (one array, model.Workspace.extra)."""

    name: str
    dtype: str
    unit: str
    shape: str = "(N,)"
    doc: str = ""
    advanced: bool = False


@dataclass(frozen=True)
class Effect:
    """A physical effect: its reference, the fields it reads and writes, the kernels it launches (a
    tuple, or a function of the scene giving the tuple the scene's step launches: method, operator
    and options decide), the fields it owns, and the class of its step hooks (``runtime``)."""

    name: str
    reference: str
    reads: tuple[str, ...] | Callable
    writes: tuple[str, ...]
    kernels: tuple[str, ...] | Callable
    fields: tuple[FieldSpec, ...] = ()
    optional: bool = False  # may be named in effects_disable
    #: "module:Class" of the step hooks (solve/integrators.py Extension) the effect contributes, imported
    #: only when the effect is active (runtime_class); "" for effects that are terms of the core kernels
    runtime: str = ""
    #: the scene predicate that activates the effect (evaluated on a validated scene, imports nothing)
    active: Callable = lambda scene: True


CORE_FIELDS = (
    FieldSpec("x", "vec3", "m", "(N,)", "position (fluid then boundary particles)", advanced=True),
    FieldSpec("v", "vec3", "m/s", "(N,)", "velocity; for boundary particles the velocity seen by the fluid",
              advanced=True),
    FieldSpec("rho", "float32", "kg/m^3", "(N,)", "density", advanced=True),
    FieldSpec("p", "float32", "Pa", "(N,)", "pressure", advanced=True),
    FieldSpec("mass", "float32", "kg", "(N,)", "particle mass"),
    FieldSpec("kind", "int32", "-", "(N,)", "0 fluid, 1 boundary"),
    FieldSpec("active", "int32", "-", "(N,)", "1 while inside the domain", advanced=True),
    FieldSpec("v_wall", "vec3", "m/s", "(N,)", "prescribed wall velocity of boundary particles"),
    FieldSpec("a", "vec3", "m/s^2", "(N,)", "acceleration"),
    FieldSpec("drho", "float32", "kg/(m^3 s)", "(N,)", "density rate"),
    FieldSpec("mu", "float32", "Pa s", "(N,)", "dynamic viscosity"),
)

#: The effects, in step-hook order: name -> "module:ATTR" of its declaration (an ``Effect``, or a tuple of
#: the closely related variants one module implements, e.g. the two no-slip rules). Each declaration lives
#: in the module of its method and is imported on first use (``effect``), never by this module's import.
TABLE: Mapping[str, str] = MappingProxyType({
    # core SPH terms (lavastruct/sph/terms/: declarations; the kernels are in sph/fluid.py, sph/kernels.py)
    "continuity": "lavastruct.sph.terms.continuity_monaghan1992:EFFECT",
    "eos.tait": "lavastruct.sph.terms.eos_tait:EFFECT",
    "pressure.symmetric": "lavastruct.sph.terms.pressure_symmetric_monaghan1992:EFFECT",
    "gravity": "lavastruct.sph.terms.gravity:EFFECT",
    "density_diffusion.molteni2009": "lavastruct.sph.terms.density_diffusion_molteni2009:EFFECT",
    "density_diffusion.fourtakas2019": "lavastruct.sph.terms.density_diffusion_fourtakas2019:EFFECT",
    "viscosity.morris1997": "lavastruct.sph.terms.viscosity_morris1997:EFFECT",
    "viscosity.implicit_zago2018": "lavastruct.sph.terms.viscosity_implicit_zago2018:EFFECT",
    "boundary.dynamic_crespo2007": "lavastruct.sph.terms.boundary_dynamic_crespo2007:EFFECT",
    "boundary.dummy_adami2012": "lavastruct.sph.terms.boundary_dummy_adami2012:EFFECT",
    "noslip.adami2012": "lavastruct.sph.terms.noslip:EFFECTS",
    "noslip.morris1997": "lavastruct.sph.terms.noslip:EFFECTS",
    "periodic": "lavastruct.sph.terms.periodic:EFFECT",
    "neighbour_list": "lavastruct.sph.terms.neighbour_list:EFFECT",
    # the time integration (solve/integrators.py): one of the two schemes, or both for "auto"
    "scheme.explicit": "lavastruct.sph.terms.scheme_explicit:EFFECT",
    "scheme.semi_implicit": "lavastruct.sph.terms.scheme_semi_implicit_zago2018:EFFECT",
    # rigid bodies (the declaration's module imports no Newton; its runtime does)
    "coupling.newton": "lavastruct.coupling.effect:EFFECT",
    # lava physics (lavastruct/lava/): temperature, heat transfer, temperature- and strain-rate-dependent viscosity
    "heat.temperature": "lavastruct.lava.temperature:EFFECT",
    "heat.conduction_cleary_monaghan1999": "lavastruct.lava.heat_cleary_monaghan1999:EFFECT",
    "heat.cooling_radiation_convection": "lavastruct.lava.cooling_radiation_convection:EFFECT",
    "rheology.vft": "lavastruct.lava.rheology_vft:EFFECT",
    "rheology.arrhenius": "lavastruct.lava.rheology_arrhenius:EFFECT",
    "rheology.papanastasiou1987": "lavastruct.lava.yield_papanastasiou1987:EFFECT",
    "rheology.yield_dragoni1989": "lavastruct.lava.yield_stress_dragoni1989:EFFECT",
    # measurement only (lavastruct/sph/probes.py): reads the state at t^n, writes nothing the flow sees
    "probes": "lavastruct.sph.probes:EFFECT",
})  # read-only: its order is the step's order

_RESOLVED: dict[str, Effect] = {}


def _unknown(name: str) -> KeyError:
    return KeyError(f"unknown effect {name!r}; known effects: {', '.join(TABLE)}")


def _resolve(name: str) -> Effect:
    """Import the declaration of ``name`` (TABLE[name]) and check that it declares that name."""
    import importlib

    spec = TABLE[name]
    module, _, attr = spec.partition(":")
    try:
        decl = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise RuntimeError(f"effect {name!r}: its declaration {spec!r} cannot be loaded ({err})") from err
    variants = decl if isinstance(decl, tuple) else (decl,)
    if not variants or not all(isinstance(e, Effect) for e in variants):
        raise TypeError(f"effect {name!r}: {spec!r} is not an Effect nor a tuple of Effects ({decl!r:.200})")
    found = [e for e in variants if e.name == name]
    if len(found) != 1:
        raise RuntimeError(f"effect table: {name!r} -> {spec!r}, which declares "
                           f"{', '.join(repr(e.name) for e in variants)}, not {name!r} (once)")
    stray = [e.name for e in variants if TABLE.get(e.name) != spec]
    if stray:
        raise RuntimeError(f"effect table: {spec!r} declares {', '.join(map(repr, stray))}, which the table does "
                           f"not map to it")
    return found[0]


def effect(name: str) -> Effect:
    """The effect called ``name``, its declaration imported on first use; an unknown name is an error
    that lists the known ones."""
    try:
        return _RESOLVED[name]
    except KeyError:
        pass
    if name not in TABLE:
        raise _unknown(name)
    _RESOLVED[name] = e = _resolve(name)
    return e


def all_effects() -> tuple[Effect, ...]:
    """Every effect of the table, in table order (the step-hook order), declarations imported now."""
    return tuple(effect(n) for n in TABLE)


def __getattr__(name: str):
    """``EFFECTS`` (all effects, in table order) and ``_BY_NAME`` (name -> effect), computed on use."""
    if name == "EFFECTS":
        return all_effects()
    if name == "_BY_NAME":
        return {e.name: e for e in all_effects()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def runtime_class(e: Effect):
    """The step-hook class of effect ``e`` (its ``runtime``, "module:Class"), imported now: an effect's
    module (and what it imports, e.g. Newton) is loaded only for scenes that activate it."""
    import importlib

    module, _, cls = e.runtime.partition(":")
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as err:
        raise RuntimeError(f"effect {e.name!r}: its runtime {e.runtime!r} cannot be loaded ({err})") from err


@dataclass
class EffectPlan:
    """The effects a scene activates, and the fields they add to the core ones."""

    effects: list[Effect] = field(default_factory=list)
    scene: object = None

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.effects]

    def has(self, name: str) -> bool:
        return name in self.names

    @property
    def fields(self) -> list[FieldSpec]:
        out = list(CORE_FIELDS)
        for e in self.effects:
            out.extend(e.fields)
        return out

    def missing_reads(self) -> list[tuple[str, str]]:
        """(effect, field) for every field an active effect reads that neither the core nor an active
        effect provides (empty for a consistent plan: plan_effects refuses any other)."""
        have = {f.name for f in self.fields}
        return [(e.name, r) for e in self.effects for r in (e.reads(self.scene) if callable(e.reads) else e.reads)
                if r not in have]

    @property
    def kernels(self) -> list[str]:
        """The kernels the scene's step launches (names; "cg_*", "newton:*" stand for a family), in the
        order of the effects that declare them; tests/test_composed_step.py checks the list against a
        launch counter over real steps of every shipped scene."""
        seen: list[str] = []
        for e in self.effects:
            for k in (e.kernels(self.scene) if callable(e.kernels) else e.kernels):
                if k not in seen:
                    seen.append(k)
        return seen


def plan_effects(scene) -> EffectPlan:
    """The active effects of a validated scene: every effect of the table whose predicate holds, in
    table order (the order of the step hooks), less those named in ``effects_disable`` (disabling the
    Morris viscosity disables its implicit solve too)."""
    disabled = set(scene.effects_disable)
    if "viscosity.morris1997" in disabled:
        disabled.add("viscosity.implicit_zago2018")
    unknown = sorted(disabled - set(TABLE))
    if unknown:
        raise _unknown(unknown[0])
    plan = EffectPlan([e for e in all_effects() if e.name not in disabled and e.active(scene)], scene)
    missing = plan.missing_reads()
    if missing:  # a defect of this table, not of the scene
        raise RuntimeError("effect plan reads fields nobody provides: "
                           + ", ".join(f"{e} reads {f}" for e, f in missing))
    return plan


def lava_effects(scene) -> list[str]:
    """Effects of lava physics a scene activates: none for an isothermal Newtonian scene (only the lava
    declarations are imported)."""
    return [n for n in TABLE if n.startswith(("heat.", "rheology.")) and effect(n).active(scene)]


# -- rules shared by several effects (their kernel lists) and by the solvers ----------------------------
def _schemes(scene) -> tuple[str, ...]:
    s = scene.solver.scheme
    return ("explicit", "semi_implicit") if s == "auto" else (s,)


def _has_boundary(scene) -> bool:
    return bool(scene.boundary) or bool(getattr(scene, "body", None)) or bool(getattr(scene, "solid", None))


def skips_dry_boundary(scene) -> bool:
    """Dry boundary particles skip their neighbour loops (the wet mask of each stage: mark_wet, or the neighbour
    list's fluid pass; solve/integrators.py)."""
    return bool(scene.solver.skip_dry_boundary) and _has_boundary(scene)


def boundary_pass(scene) -> bool:
    """boundary_state runs: dummy pressure, a no-slip rule, or bodies (their particles take the dummy
    pressure; solve/integrators.py)."""
    s = scene.solver
    return s.boundary_model == "dummy" or s.noslip != "none" or bool(getattr(scene, "body", None))


def uses_neighbour_list(scene, scheme: str | None = None) -> bool:
    """The stage's neighbour list is built and read by the solver of ``scheme`` ("explicit", "semi_implicit"; None:
    by any solver of the scene) (solver.neighbour_list; sph/neighbours.py). "auto": on when a stage makes more
    than two neighbour passes besides the list's own (boundary_state and fluid_rates): the semi-implicit viscous
    operator (assembly, wall mirror, matrix-free products), heat transfer (conduction, wall temperature, surface
    cooling) or a yield stress (strain rate). Measured on the CPU (benchmarks/RESULTS.md): the viscous dam break
    1.22x faster with the list, the explicit dam break 5-8% slower. (A run too large for the list's one array
    queries the grid instead: solve/integrators.py make_neighbours.)"""
    mode = scene.solver.neighbour_list
    if mode != "auto":
        return mode == "on"
    heat = getattr(scene, "heat", None)
    visc = scene.material.viscosity
    if (heat is not None and (heat.conduction != "none" or heat.cooling != "none")) or \
            getattr(visc, "yield_law", "none") != "none":
        return True
    schemes = _schemes(scene) if scheme is None else (scheme,)
    return "semi_implicit" in schemes


def _mark_wet(scene) -> tuple[str, ...]:
    """mark_wet runs when dry boundary particles are skipped and a solver has no neighbour list to mark them
    (in a scheme = "auto" scene the explicit solver may have none while the semi-implicit one has)."""
    listless = any(not uses_neighbour_list(scene, k) for k in _schemes(scene))
    return ("mark_wet",) if skips_dry_boundary(scene) and listless else ()


def implicit_walls(scene) -> bool:
    """solve/linear.py ViscousSolver: wall velocities mirrored as functions of the unknowns."""
    lin, s = scene.solver.linear, scene.solver
    return bool(lin.implicit_walls and s.noslip != "none" and lin.operator == "assembled" and _has_boundary(scene))
