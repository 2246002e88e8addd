"""Physical effects: what each reads, writes and launches, and which ones a scene activates.

A step is composed once, from the active list: an absent effect allocates no field and
launches no kernel. ``lavastruct validate`` prints this list; tests check it (an isothermal
scene has no temperature field and no thermal kernel; a scene with no bodies builds no
coupling).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class FieldSpec:
    """A per-particle array an effect owns: name, Warp dtype name, unit, shape."""

    name: str
    dtype: str
    unit: str
    shape: str = "(N,)"
    doc: str = ""


@dataclass(frozen=True)
class Effect:
    name: str
    reference: str
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    kernels: tuple[str, ...]
    fields: tuple[FieldSpec, ...] = ()
    optional: bool = False  # may be named in effects_disable


CORE_FIELDS = (
    FieldSpec("x", "vec3", "m", "(N,)", "position (fluid then boundary particles)"),
    FieldSpec("v", "vec3", "m/s", "(N,)", "velocity; for boundary particles the velocity seen by the fluid"),
    FieldSpec("rho", "float32", "kg/m^3", "(N,)", "density"),
    FieldSpec("p", "float32", "Pa", "(N,)", "pressure"),
    FieldSpec("mass", "float32", "kg", "(N,)", "particle mass"),
    FieldSpec("kind", "int32", "-", "(N,)", "0 fluid, 1 boundary"),
    FieldSpec("active", "int32", "-", "(N,)", "1 while inside the domain"),
    FieldSpec("v_wall", "vec3", "m/s", "(N,)", "prescribed wall velocity of boundary particles"),
    FieldSpec("a", "vec3", "m/s^2", "(N,)", "acceleration"),
    FieldSpec("drho", "float32", "kg/(m^3 s)", "(N,)", "density rate"),
    FieldSpec("mu", "float32", "Pa s", "(N,)", "dynamic viscosity"),
)

EFFECTS: tuple[Effect, ...] = (
    Effect("continuity", "Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543, eq. 2.5",
           ("x", "v", "rho", "mass"), ("drho",), ("fluid_rates",)),
    Effect("eos.tait", "Batchelor 1967; Monaghan 1994, J. Comput. Phys. 110:399, eq. 3.1",
           ("rho",), ("p",), ("predictor", "corrector_explicit")),
    Effect("pressure.symmetric", "Monaghan 1992, eq. 3.3", ("x", "rho", "p", "mass"), ("a",), ("fluid_rates",)),
    Effect("gravity", "body acceleration", (), ("a",), ("fluid_rates",)),
    Effect("density_diffusion.molteni2009", "Molteni & Colagrossi 2009, Comput. Phys. Commun. 180:861, eq. 9",
           ("x", "rho", "mass"), ("drho",), ("fluid_rates",), optional=True),
    Effect("density_diffusion.fourtakas2019", "Fourtakas et al. 2019, Comput. Fluids 190:346, eq. 14",
           ("x", "rho", "mass"), ("drho",), ("fluid_rates",), optional=True),
    Effect("viscosity.morris1997", "Morris, Fox & Zhu 1997, J. Comput. Phys. 136:214, eq. 8",
           ("x", "v", "rho", "mu", "mass"), ("a",), ("fluid_rates",), optional=True),
    Effect("viscosity.implicit_zago2018", "Zago et al. 2018, J. Comput. Phys. 375:854 (semi-implicit scheme)",
           ("x", "v", "rho", "mu", "mass"), ("v",), ("assemble_viscous", "viscous_apply", "cg_*"),
           (FieldSpec("cg_r", "vec3", "kg m/s", "(N,)", "CG residual"),
            FieldSpec("cg_z", "vec3", "m/s", "(N,)", "preconditioned residual"),
            FieldSpec("cg_p", "vec3", "m/s", "(N,)", "search direction"),
            FieldSpec("cg_Ap", "vec3", "kg m/s", "(N,)", "operator times search direction"),
            FieldSpec("cg_b", "vec3", "kg m/s", "(N,)", "right-hand side")), ),
    Effect("boundary.dynamic_crespo2007", "Crespo, Gomez-Gesteira & Dalrymple 2007, CMC 5:173",
           ("x", "v_wall", "rho"), ("rho", "p"), ("fluid_rates",)),
    Effect("boundary.dummy_adami2012", "Adami, Hu & Adams 2012, J. Comput. Phys. 231:7057, eqs. 22-28",
           ("x", "v", "p", "rho", "v_wall"), ("p", "rho", "v"), ("boundary_state",)),
    Effect("noslip.adami2012", "Adami, Hu & Adams 2012, eq. 23", ("x", "v", "v_wall"), ("v",), ("boundary_state",)),
    Effect("noslip.morris1997", "Morris, Fox & Zhu 1997, sec. 3 (mirrored wall velocity)",
           ("x", "v", "v_wall"), ("v",), ("boundary_state",)),
    Effect("periodic", "minimum-image neighbour search", ("x",), ("x",), ("wrap_and_check",)),
)

_BY_NAME = {e.name: e for e in EFFECTS}


def effect(name: str) -> Effect:
    return _BY_NAME[name]


@dataclass
class EffectPlan:
    """The effects a scene activates, and the fields they add to the core ones."""

    effects: list[Effect] = field(default_factory=list)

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

    @property
    def kernels(self) -> list[str]:
        seen: list[str] = []
        for e in self.effects:
            for k in e.kernels:
                if k not in seen:
                    seen.append(k)
        return seen


def plan_effects(scene) -> EffectPlan:
    """Derive the active effects from a validated scene."""
    s = scene.solver
    names = ["continuity", "eos.tait", "pressure.symmetric"]
    if any(abs(g) > 0 for g in scene.gravity):
        names.append("gravity")
    if s.density_diffusion != "none" and s.delta > 0:
        names.append(f"density_diffusion.{s.density_diffusion}")
    names.append("viscosity.morris1997")
    if s.scheme in ("semi_implicit", "auto"):
        names.append("viscosity.implicit_zago2018")
    names.append("boundary.dynamic_crespo2007" if s.boundary_model == "dynamic" else "boundary.dummy_adami2012")
    if s.noslip != "none":
        names.append(f"noslip.{s.noslip}")
    if scene.domain.periodic:
        names.append("periodic")
    disabled = set(scene.effects_disable)
    if "viscosity.morris1997" in disabled:
        disabled.add("viscosity.implicit_zago2018")
    return EffectPlan([_BY_NAME[n] for n in names if n not in disabled])
