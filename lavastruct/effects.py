"""Physical effects: what each reads, writes and launches, the scene predicate that activates it,
the fields it owns and the class of its step hooks, in one table (``EFFECTS``).

The step is composed once, from the active list (``plan_effects``: the effects whose predicate holds,
in table order): an absent effect allocates no field, imports no module (its ``runtime`` class is
resolved only when active: Newton only for scenes with bodies) and launches no kernel.
``lavastruct validate`` prints this list and the kernels the step launches; tests check both (an
isothermal scene has no temperature field and no thermal kernel; a scene with no bodies builds no
coupling; tests/test_composed_step.py counts the launches of every shipped scene).
"""

from __future__ import annotations

from dataclasses import dataclass, field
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

EFFECTS: tuple[Effect, ...] = (
    Effect("continuity", "Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543, eq. 2.5",
           ("x", "v", "rho", "mass"), ("drho",), ("fluid_rates",)),
    Effect("eos.tait", "Batchelor 1967; Monaghan 1994, J. Comput. Phys. 110:399, eq. 3.1",
           ("rho",), ("p",), lambda sc: ("predictor",) + _correctors(sc)),
    Effect("pressure.symmetric", "Monaghan 1992, eq. 3.3", ("x", "rho", "p", "mass"), ("a",), ("fluid_rates",)),
    Effect("gravity", "body acceleration", (), ("a",), ("fluid_rates",),
           active=lambda sc: any(abs(g) > 0 for g in sc.gravity)),
    Effect("density_diffusion.molteni2009", "Molteni & Colagrossi 2009, Comput. Phys. Commun. 180:861, eq. 9",
           ("x", "rho", "mass"), ("drho",), ("fluid_rates",), optional=True,
           active=lambda sc: sc.solver.density_diffusion == "molteni2009" and sc.solver.delta > 0),
    Effect("density_diffusion.fourtakas2019", "Fourtakas et al. 2019, Comput. Fluids 190:346, eq. 14",
           ("x", "rho", "mass"), ("drho",), ("fluid_rates",), optional=True,
           active=lambda sc: sc.solver.density_diffusion == "fourtakas2019" and sc.solver.delta > 0),
    Effect("viscosity.morris1997", "Morris, Fox & Zhu 1997, J. Comput. Phys. 136:214, eq. 8",
           ("x", "v", "rho", "mu", "mass"), ("a",), ("fluid_rates",), optional=True),
    Effect("viscosity.implicit_zago2018", "Zago et al. 2018, J. Comput. Phys. 375:854 (semi-implicit scheme)",
           ("x", "v", "rho", "mu", "mass"), ("v",), lambda sc: _implicit_kernels(sc),
           (FieldSpec("cg_r", "vec3", "kg m/s", "(N,)", "CG residual"),
            FieldSpec("cg_z", "vec3", "m/s", "(N,)", "preconditioned residual"),
            FieldSpec("cg_p", "vec3", "m/s", "(N,)", "search direction"),
            FieldSpec("cg_Ap", "vec3", "kg m/s", "(N,)", "operator times search direction"),
            FieldSpec("cg_b", "vec3", "kg m/s", "(N,)", "right-hand side")),
           active=lambda sc: sc.solver.scheme in ("semi_implicit", "auto")),
    Effect("boundary.dynamic_crespo2007", "Crespo, Gomez-Gesteira & Dalrymple 2007, CMC 5:173",
           ("x", "v_wall", "rho"), ("rho", "p"), lambda sc: ("fluid_rates",) + _mark_wet(sc),
           active=lambda sc: sc.solver.boundary_model == "dynamic"),
    Effect("boundary.dummy_adami2012", "Adami, Hu & Adams 2012, J. Comput. Phys. 231:7057, eqs. 22-28",
           ("x", "v", "p", "rho", "v_wall"), ("p", "rho", "v"), lambda sc: ("boundary_state",) + _mark_wet(sc),
           active=lambda sc: sc.solver.boundary_model == "dummy"),
    Effect("noslip.adami2012", "Adami, Hu & Adams 2012, eq. 23", ("x", "v", "v_wall"), ("v",), ("boundary_state",),
           active=lambda sc: sc.solver.noslip == "adami2012"),
    Effect("noslip.morris1997", "Morris, Fox & Zhu 1997, sec. 3 (mirrored wall velocity)",
           ("x", "v", "v_wall"), ("v",), ("boundary_state",),
           active=lambda sc: sc.solver.noslip == "morris1997"),
    Effect("periodic", "minimum-image neighbour search", ("x",), ("x",), ("wrap_and_check",),
           active=lambda sc: bool(sc.domain.periodic)),
    # the time integration (solve/integrators.py): one of the two schemes, or both for "auto"
    Effect("scheme.explicit", "GPUSPH predictor-corrector, explicit (Zago et al. 2018, sec. 2; the source poster)",
           ("x", "v", "rho", "a", "drho"), ("x", "v", "rho", "p"),
           ("reset_dt_terms", "compute_dt", "predictor", "corrector_explicit", "wrap_and_check"),
           active=lambda sc: sc.solver.scheme in ("explicit", "auto")),
    Effect("scheme.semi_implicit", "GPUSPH predictor-corrector, semi-implicit viscosity, trapezoidal positions "
           "(Zago et al. 2018, J. Comput. Phys. 375:854)", ("x", "v", "rho", "a", "drho"), ("x", "v", "rho", "p"),
           ("reset_dt_terms", "compute_dt", "predictor", "explicit_rhs", "corrector_semi_implicit",
            "wrap_and_check"),
           active=lambda sc: sc.solver.scheme in ("semi_implicit", "auto")),
    Effect("coupling.newton", "two-way rigid-body coupling, staggered (body particles as moving boundaries, "
           "Bouscasse et al. 2013, Comput. Fluids 82:78 for the force sum; Newton SolverXPBD, Macklin et al. 2016)",
           ("x", "v", "rho", "p", "mass", "mu"), ("x", "v", "v_wall"),
           lambda sc: _coupling_kernels(sc),
           (FieldSpec("body_force", "vec3", "N", "(Nbb,)", "fluid force on each body particle, world frame"),),
           runtime="lavastruct.coupling.newton_coupling:NewtonCoupling",
           active=lambda sc: bool(getattr(sc, "body", None))),
    # lava physics (lavastruct/lava/): temperature, heat transfer, temperature- and strain-rate-dependent viscosity
    Effect("heat.temperature", "GPUSPH predictor-corrector applied to T (Zago et al. 2018)", ("dTdt",), ("T",),
           lambda sc: ("heat_predict", "heat_correct") if sc.heat.conduction != "none" or sc.heat.cooling != "none"
           else (),
           (FieldSpec("T", "float32", "K", "(N,)", "temperature (fluid and boundary particles)", advanced=True),
            FieldSpec("T_half", "float32", "K", "(N,)", "temperature at the half step n*"),
            FieldSpec("dTdt", "float32", "K/s", "(N,)", "temperature rate")),
           runtime="lavastruct.lava.extension:HeatExtension",
           active=lambda sc: (sc.heat.conduction != "none" or sc.heat.cooling != "none"
                               or sc.material.viscosity.law in ("vft", "arrhenius"))),
    Effect("heat.conduction_cleary_monaghan1999",
           "Cleary & Monaghan 1999, J. Comput. Phys. 148:227 (harmonic-mean conductivity form)",
           ("x", "rho", "mass", "T"), ("dTdt",), ("heat_wall_temperature", "heat_conduction_cleary_monaghan1999"),
           active=lambda sc: sc.heat.conduction == "cleary_monaghan1999"),
    Effect("heat.cooling_radiation_convection",
           "Stefan-Boltzmann radiation + Newton convection; surface area from the colour gradient (Brackbill, Kothe "
           "& Zemach 1992, J. Comput. Phys. 100:335)",
           ("x", "rho", "mass", "T"), ("dTdt",), ("heat_surface_cooling",),
           (FieldSpec("surface_area", "float32", "m^2", "(N,)", "free-surface area of the particle (0 inside)"),),
           active=lambda sc: sc.heat.cooling == "radiation_convection"),
    Effect("rheology.vft", "Vogel 1921, Fulcher 1925, Tammann & Hesse 1926; GPUSPH lava test (Zago et al.)",
           ("T",), ("mu",), ("rheology_vft",), runtime="lavastruct.lava.extension:TemperatureViscosity",
           active=lambda sc: sc.material.viscosity.law == "vft"),
    Effect("rheology.arrhenius", "Arrhenius form, e.g. Dragoni 1989, J. Volcanol. Geotherm. Res. 37:39",
           ("T",), ("mu",), ("rheology_arrhenius",),
           runtime="lavastruct.lava.extension:TemperatureViscosity",
           active=lambda sc: sc.material.viscosity.law == "arrhenius"),
    Effect("rheology.papanastasiou1987",
           "Papanastasiou 1987, J. Rheol. 31:385 (regularised Bingham / Herschel-Bulkley)",
           ("x", "v", "rho", "mass", "mu"), ("mu",), ("rheology_strain_rate", "rheology_papanastasiou1987"),
           (FieldSpec("strain_rate", "float32", "1/s", "(N,)", "strain-rate norm sqrt(2 D:D)"),),
           runtime="lavastruct.lava.extension:YieldViscosity",
           active=lambda sc: sc.material.viscosity.yield_law != "none"),
    Effect("rheology.yield_dragoni1989", "Dragoni 1989, Bull. Volcanol. 51:88 (yield stress b (exp(c (T_L - T)) - 1), "
           "evaluated inside rheology_papanastasiou1987: per particle from T where heat.temperature is active, "
           "else once on the host at the initial temperature)",
           lambda sc: ("T",) if "heat.temperature" in lava_effects(sc) else (), ("mu",), (),
           active=lambda sc: (sc.material.viscosity.yield_law != "none"
                                   and sc.material.viscosity.yield_stress_law == "dragoni1989")),
    # measurement only (lavastruct/sph/probes.py): reads the state at t^n, writes nothing the flow sees
    Effect("probes", "Shepard-normalised SPH interpolation (Shepard 1968; Monaghan 1992 eq. 2.1) at [[probe]] "
           "points, free-surface height from the kernel-sum threshold 0.5 (as DualSPHysics' MeasureTool, "
           "Crespo et al. 2015, Comput. Phys. Commun. 187:204)",
           ("x", "v", "rho", "p", "mass", "active"), (),
           lambda sc: _probe_kernels(sc),
           runtime="lavastruct.sph.probes:ProbeSampler",
           active=lambda sc: bool(getattr(sc, "probe", None))),
)

_BY_NAME = {e.name: e for e in EFFECTS}


def effect(name: str) -> Effect:
    """The effect called ``name``; an unknown name is an error that lists the known ones."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown effect {name!r}; known effects: {', '.join(_BY_NAME)}") from None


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
    plan = EffectPlan([e for e in EFFECTS if e.name not in disabled and e.active(scene)], scene)
    missing = plan.missing_reads()
    if missing:  # a defect of this table, not of the scene
        raise RuntimeError("effect plan reads fields nobody provides: "
                           + ", ".join(f"{e} reads {f}" for e, f in missing))
    return plan


def lava_effects(scene) -> list[str]:
    """Effects of lava physics a scene activates: none for an isothermal Newtonian scene."""
    return [e.name for e in EFFECTS if e.name.startswith(("heat.", "rheology.")) and e.active(scene)]


# -- the kernels an effect's step launches, from the scene ---------------------------------------------
def _schemes(scene) -> tuple[str, ...]:
    s = scene.solver.scheme
    return ("explicit", "semi_implicit") if s == "auto" else (s,)


def _correctors(scene) -> tuple[str, ...]:
    return tuple({"explicit": "corrector_explicit", "semi_implicit": "corrector_semi_implicit"}[k]
                 for k in _schemes(scene))


def _has_boundary(scene) -> bool:
    return bool(scene.boundary) or bool(getattr(scene, "body", None)) or bool(getattr(scene, "solid", None))


def skips_dry_boundary(scene) -> bool:
    """Dry boundary particles skip their neighbour loops (mark_wet each stage; solve/integrators.py)."""
    return bool(scene.solver.skip_dry_boundary) and _has_boundary(scene)


def boundary_pass(scene) -> bool:
    """boundary_state runs: dummy pressure, a no-slip rule, or bodies (their particles take the dummy
    pressure; solve/integrators.py)."""
    s = scene.solver
    return s.boundary_model == "dummy" or s.noslip != "none" or bool(getattr(scene, "body", None))


def _mark_wet(scene) -> tuple[str, ...]:
    return ("mark_wet",) if skips_dry_boundary(scene) else ()


def implicit_walls(scene) -> bool:
    """solve/linear.py ViscousSolver: wall velocities mirrored as functions of the unknowns."""
    lin, s = scene.solver.linear, scene.solver
    return bool(lin.implicit_walls and s.noslip != "none" and lin.operator == "assembled" and _has_boundary(scene))


def _implicit_kernels(scene) -> tuple[str, ...]:
    lin = scene.solver.linear
    out = ("assemble_viscous", "apply_assembled" if lin.operator == "assembled" else "apply_matrix_free")
    if implicit_walls(scene):
        return out + ("wall_mirror_assemble", "wall_mirror_apply", "bicg_*", "cg_record")
    return out + ("cg_*",)


def _coupling_kernels(scene) -> tuple[str, ...]:
    out = ("body_place", "body_half_pose") + (("boundary_state",) if boundary_pass(scene) else ()) + ("body_loads",)
    if "semi_implicit" in _schemes(scene) and "viscosity.morris1997" not in scene.effects_disable:
        out += ("body_viscous_implicit",) + (("wall_mirror_apply",) if implicit_walls(scene) else ())
    out += ("body_reduce", "body_apply", "body_record")
    if any(b.mode != "free" for b in scene.body):  # a tile (build/bodies.py: kind "tile" unless free)
        out += ("wall_record",)
    return out + ("body_copy_state", "newton:*", "body_keep_if_frozen", "body_status")


def _probe_kernels(scene) -> tuple[str, ...]:
    q = {p.quantity for p in scene.probe}
    return (("probe_place",) + (("probe_point",) if q & {"pressure", "velocity"} else ())
            + (("probe_height_levels",) if "height" in q else ()) + ("probe_finish",))

