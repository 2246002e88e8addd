"""Only the effects a scene calls for: their fields are the only ones allocated, their kernels
the only ones launched; a scene with no bodies builds no coupling."""

import sys

import warp as wp

from conftest import DEVICE, channel
from lavastruct.effects import plan_effects
from lavastruct.model import build
from lavastruct.scene import scene_from_dict
from lavastruct.solve.integrators import make_solver

THERMAL = ("temperature", "T", "dTdt", "heat")


def launched_kernels(scene, monkeypatch, steps=2):
    model, state = build(scene, DEVICE)
    solver = make_solver(model, state)
    names = []
    real = wp.launch

    def spy(kernel, *a, **k):
        names.append(kernel.key)
        return real(kernel, *a, **k)

    monkeypatch.setattr(wp, "launch", spy)
    for _ in range(steps):
        solver.step()
    monkeypatch.setattr(wp, "launch", real)
    return model, state, set(names)


def test_isothermal_scene_has_no_thermal_field_or_kernel(monkeypatch):
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3}))
    plan = plan_effects(scene)
    assert not any(n.startswith(("heat", "rheology")) for n in plan.names)
    model, state, names = launched_kernels(scene, monkeypatch)
    fields = state.fields()
    assert not any(t in fields for t in THERMAL)
    assert not any("heat" in n or "thermal" in n or "temperature" in n for n in names), names
    # every launched kernel is declared by an active effect (plus the CG internals)
    declared = set(plan.kernels)
    undeclared = {n for n in names if n not in declared and not n.startswith("cg_") and n != "reset_dt_terms"
                  and n != "compute_dt"}
    assert not undeclared, undeclared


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
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3},
                                    effects_disable=["density_diffusion.fourtakas2019"]))
    assert "density_diffusion.fourtakas2019" not in plan_effects(scene).names
    model, _, _ = launched_kernels(scene, monkeypatch, steps=1)
    assert model.params.diffusion == 0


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
    undeclared = {n for n in names if n not in set(plan.kernels) and n not in ("reset_dt_terms", "compute_dt")}
    assert not undeclared, undeclared
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, solver={"c0": 1e-3},
                                    material={"density": 2350.0, "viscosity": {"law": "vft"}}))
    _, state, names = launched_kernels(scene, monkeypatch)
    assert "T" in state.fields() and "rheology_vft" in names
    assert not any("heat" in n for n in names), names
    assert "lavastruct.lava" in sys.modules
