"""The step is composed from the scene's active effects, and what `lavastruct validate` says it launches
is what it launches (issue 15): for every shipped scene (coarsened where large: the launch sequence
does not depend on dp), the kernels counted by a spy on wp.launch over three real steps (the first
step included: it is the uncaptured one) equal, as a set, the list the effect plan declares for the
scene (lavastruct/effects.py EffectPlan.kernels), which `lavastruct validate` prints. Newton's own
kernels (its collision pipeline and XPBD solver) count as one entry, "newton:*"; a declared pattern
such as "bicg_*" must match at least one launched kernel and every launched kernel must match a
declared name or pattern."""

import fnmatch
import json
import subprocess
import sys
from pathlib import Path

import pytest
import warp as wp

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
COARSE = {"crucible_incline": ["solver.dp=0.04"], "lava_column": ["solver.dp=0.04"], "lava_drop": ["solver.dp=0.04"],
          "spheric_test2": ["solver.dp=0.1"], "wall_impact": ["solver.dp=0.04"], "floating_block": ["solver.dp=0.04"],
          "dam_break_viscous": ["solver.dp=0.04"]}
SCENES = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))


def launched(sim, steps=3) -> set[str]:
    names = set()
    real = wp.launch

    def spy(kernel, *a, **k):
        mod = getattr(getattr(kernel, "func", None), "__module__", "") or ""  # where the kernel was written
        names.add("newton:*" if mod.split(".")[0] == "newton" else kernel.key)
        return real(kernel, *a, **k)

    wp.launch = spy
    try:
        sim.advance(steps)
    finally:
        wp.launch = real
    return names


def matches(name: str, declared: list[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, d) for d in declared)


@pytest.mark.parametrize("name", SCENES)
def test_validate_lists_the_kernels_the_step_launches(name):
    scene = load_scene(ROOT / "scenarios" / f"{name}.toml", COARSE.get(name, []))
    sim = Simulation(scene, DEVICE)
    declared = sim.model.plan.kernels
    got = launched(sim)
    undeclared = sorted(n for n in got if not matches(n, declared))
    unlaunched = sorted(d for d in declared if not any(fnmatch.fnmatchcase(n, d) for n in got))
    print(f"{name}: {len(got)} kernels launched, {len(declared)} declared")
    assert not undeclared, f"{name}: launched but not declared by an active effect: {undeclared}"
    assert not unlaunched, f"{name}: declared but never launched in 3 steps: {unlaunched}"


def test_a_plan_that_reads_a_field_nobody_provides_is_refused():
    """The effects' reads are checked: dropping heat.temperature (which owns T) from a lava plan leaves
    conduction and the VFT law reading T that nobody provides; plan_effects refuses such a plan."""
    from lavastruct.effects import EffectPlan, plan_effects

    scene = load_scene(ROOT / "scenarios" / "crucible_incline.toml", COARSE["crucible_incline"])
    plan = plan_effects(scene)
    assert plan.missing_reads() == []
    broken = EffectPlan([e for e in plan.effects if e.name != "heat.temperature"], scene)
    missing = broken.missing_reads()
    assert ("heat.conduction_cleary_monaghan1999", "T") in missing and ("rheology.vft", "T") in missing


def test_validate_prints_the_plan_kernels():
    """`lavastruct validate --json` reports the same kernel list as the plan the run builds."""
    path = ROOT / "scenarios" / "wall_impact_small.toml"
    r = subprocess.run([sys.executable, "-m", "lavastruct", "validate", str(path), "--json"], capture_output=True,
                       text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads(r.stdout)
    sim = Simulation(load_scene(path), DEVICE)
    assert info["kernels"] == sim.model.plan.kernels
