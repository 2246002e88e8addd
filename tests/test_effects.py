"""Only the effects a scene calls for: their fields are the only ones allocated, their kernels
the only ones launched; a scene with no bodies builds no coupling."""

import fnmatch
import sys

import warp as wp

from conftest import DEVICE, channel, column_in_tank
from lavastruct.effects import plan_effects
from lavastruct.model import build
from lavastruct.scene import scene_from_dict
from lavastruct.solve.integrators import make_solver

THERMAL = ("temperature", "T", "dTdt", "heat")


def _undeclared(names, plan) -> set:
    """Launched kernels no active effect declares (a declared "cg_*" stands for its family)."""
    return {n for n in names if not any(fnmatch.fnmatchcase(n, d) for d in plan.kernels)}


def launched_kernels(scene, monkeypatch, steps=2):
    model, state, work = build(scene, DEVICE)
    solver = make_solver(model, state, work)
    out = state.copy()
    names = []
    real = wp.launch

    def spy(kernel, *a, **k):
        names.append(kernel.key)
        return real(kernel, *a, **k)

    monkeypatch.setattr(wp, "launch", spy)
    for _ in range(steps):
        solver.step(state, out)
        state, out = out, state
    monkeypatch.setattr(wp, "launch", real)
    return model, _Fields(state, work), set(names)


class _Fields:
    """The arrays a step left: the current State's and the Workspace's."""

    def __init__(self, state, work):
        self.state, self.work, self.drho = state, work, work.drho

    def fields(self) -> dict:
        return self.state.fields() | self.work.fields()


def test_isothermal_scene_has_no_thermal_field_or_kernel(monkeypatch):
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3}))
    plan = plan_effects(scene)
    assert not any(n.startswith(("heat", "rheology")) for n in plan.names)
    model, state, names = launched_kernels(scene, monkeypatch)
    fields = state.fields()
    assert not any(t in fields for t in THERMAL)
    assert not any("heat" in n or "thermal" in n or "temperature" in n for n in names), names
    # every launched kernel is declared by an active effect
    assert not _undeclared(names, plan), _undeclared(names, plan)


def test_explicit_scene_builds_no_linear_solver(monkeypatch):
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3, "scheme": "explicit"}))
    _, _, names = launched_kernels(scene, monkeypatch)
    assert not any(n.startswith("cg_") or "viscous" in n for n in names)
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3, "scheme": "semi_implicit"}))
    _, _, names = launched_kernels(scene, monkeypatch)
    assert "assemble_viscous" in names and ("cg_update_xr" in names or "bicg_xr" in names)


def test_scene_without_bodies_builds_no_coupling(monkeypatch):
    sys.modules.pop("newton", None)
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3}))
    plan = plan_effects(scene)
    assert not any(n.startswith("coupling") for n in plan.names)
    _, _, names = launched_kernels(scene, monkeypatch)
    assert "newton" not in sys.modules, "a scene with no bodies must not even import Newton"
    assert not any("body" in n or "coupling" in n for n in names)


def test_disabled_effect_is_not_launched(monkeypatch):
    """effects_disable removes density diffusion from the plan and from the step: every launched
    kernel is one the remaining effects declare (plus the dt pair), and the step's density rates
    differ from those of the same scene with diffusion on (the switch acts: were it ignored, the
    rates would be equal). Density diffusion is a term of the fused fluid_rates kernel, compiled in or
    out per scene (sph/fluid.py make_fluid_rates: one specialisation per flag tuple, key "fluid_rates")."""
    import numpy as np

    # a column released from uniform density: the diffusion term (the deviation from the hydrostatic
    # gradient, Fourtakas et al. 2019) is non-zero from the first step
    base = column_in_tank(0.01, 0.05, 0.05, 0.08, nu=0.01, solver={"t_end": 0.01})
    base["fluid"][0]["hydrostatic"] = False
    scene = scene_from_dict(dict(base, effects_disable=["density_diffusion.fourtakas2019"]))
    plan = plan_effects(scene)
    assert "density_diffusion.fourtakas2019" not in plan.names
    model, state, names = launched_kernels(scene, monkeypatch, steps=1)
    assert model.params.diffusion == 0
    assert not _undeclared(names, plan), _undeclared(names, plan)
    on = scene_from_dict(base)
    assert "density_diffusion.fourtakas2019" in plan_effects(on).names
    model_on, state_on, _ = launched_kernels(on, monkeypatch, steps=1)
    assert model_on.params.diffusion != 0
    nf = model.n_fluid
    assert not np.array_equal(state.drho.numpy()[:nf], state_on.drho.numpy()[:nf])


def test_thermal_scene_allocates_and_launches_heat(monkeypatch):
    """A lava scene (VFT + conduction + cooling + yield stress) allocates T and launches the thermal
    kernels, each declared by an active effect; a VFT-only scene has T but launches no heat kernel."""
    lava = {"law": "vft", "nu_max": 46.45, "yield_law": "bingham", "yield_stress": 50.0}
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3},
                                    material={"density": 2350.0, "viscosity": lava},
                                    heat={"conduction": "cleary_monaghan1999", "cooling": "radiation_convection"}))
    plan = plan_effects(scene)
    assert {"heat.temperature", "heat.conduction_cleary_monaghan1999", "heat.cooling_radiation_convection",
            "rheology.vft", "rheology.papanastasiou1987"} <= set(plan.names)
    model, state, names = launched_kernels(scene, monkeypatch)
    assert {"T", "dTdt", "surface_area", "strain_rate"} <= set(state.fields())
    assert {"heat_conduction_cleary_monaghan1999", "heat_surface_cooling", "heat_predict", "heat_correct",
            "rheology_vft", "rheology_papanastasiou1987"} <= names
    assert not _undeclared(names, plan), _undeclared(names, plan)
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3},
                                    material={"density": 2350.0, "viscosity": {"law": "vft"}}))
    _, state, names = launched_kernels(scene, monkeypatch)
    assert "T" in state.fields() and "rheology_vft" in names
    assert not any("heat" in n for n in names), names
    assert not any("heat" in k for k in plan_effects(scene).kernels)  # and validate says so
    assert "lavastruct.lava" in sys.modules
