"""An effect is one module (issue 15): lavastruct/effects.py keeps one ordered table, effect name ->
"module:ATTR" of the declaration in the module of its method, resolved lazily. Every entry resolves to
a declaration of its own name in the module the table names (none is left in effects.py); an unknown
name, a declaration of another name or one that cannot be imported is an error; importing the table
imports no declaration, and resolving the plan of a scene without bodies imports no Newton."""

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import channel
from lavastruct import effects
from lavastruct.effects import TABLE, Effect, all_effects, effect, plan_effects
from lavastruct.errors import SceneError
from lavastruct.scene import scene_from_dict

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)


def test_every_entry_resolves_to_its_own_declaration_in_the_module_named():
    for name, spec in TABLE.items():
        module, _, attr = spec.partition(":")
        assert module != "lavastruct.effects" and attr in ("EFFECT", "EFFECTS"), (name, spec)
        e = effect(name)
        assert isinstance(e, Effect) and e.name == name
        decl = getattr(importlib.import_module(module), attr)
        assert e is decl if attr == "EFFECT" else e in decl, (name, spec)
    # no declaration left in effects.py; EFFECTS / _BY_NAME still there, in table order
    assert not [k for k, v in vars(effects).items()
                if isinstance(v, Effect) or (isinstance(v, tuple) and any(isinstance(x, Effect) for x in v))]
    assert [e.name for e in effects.EFFECTS] == list(TABLE) == [e.name for e in all_effects()]
    assert effects._BY_NAME["gravity"] is effect("gravity")
    # a module of several variants declares only names the table maps to it
    for spec in set(TABLE.values()):
        module, _, attr = spec.partition(":")
        decl = getattr(importlib.import_module(module), attr)
        for e in (decl if isinstance(decl, tuple) else (decl,)):
            assert TABLE[e.name] == spec


def test_unknown_or_mismatched_names_are_errors(monkeypatch):
    with pytest.raises(KeyError, match="unknown effect 'nope'; known effects: continuity, eos.tait"):
        effect("nope")
    with pytest.raises(SceneError, match="effects_disable: unknown effect 'nope'"):
        scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4, effects_disable=["nope"]))
    scene = scene_from_dict(channel(1e-3 / 10, 1e-3, 1e-6, 1e-4))
    scene.effects_disable = ["nope"]  # past the loader's check: the plan refuses it too
    with pytest.raises(KeyError, match="unknown effect 'nope'"):
        plan_effects(scene)
    # a table entry whose declaration has another name, or cannot be imported. The table is replaced by a
    # copy, not edited in place: its order is the step's order, and deleting and restoring an entry would
    # move it to the end (the plan of every later test would change)
    table = dict(TABLE)
    monkeypatch.setattr(effects, "TABLE", table)
    monkeypatch.setattr(effects, "_RESOLVED", {})
    table["gravity.other"] = "lavastruct.sph.terms.gravity:EFFECT"
    with pytest.raises(RuntimeError, match="declares 'gravity', not 'gravity.other'"):
        effect("gravity.other")
    table["missing"] = "lavastruct.sph.terms.no_such_module:EFFECT"
    with pytest.raises(RuntimeError, match="'missing': its declaration .* cannot be loaded"):
        effect("missing")
    # a variant of a tuple the table does not map to its module
    del table["noslip.morris1997"]
    with pytest.raises(RuntimeError, match="declares 'noslip.morris1997', which the table does not map"):
        effect("noslip.adami2012")


def test_declarations_resolve_lazily_without_cycles_and_without_newton():
    """In a fresh interpreter: importing lavastruct.effects imports no declaration; the plan of a scene
    without bodies (dam_break) imports every declaration (coupling's included) but not Newton; each
    declaration module imports first, before anything else of lavastruct, without an import cycle."""
    code = """
import importlib, json, sys
import lavastruct.effects as E
mods = sorted({s.partition(":")[0] for s in E.TABLE.values()})
assert not [m for m in mods if m in sys.modules], [m for m in mods if m in sys.modules]
from lavastruct.scene.loader import load_scene
plan = E.plan_effects(load_scene("scenarios/dam_break.toml"))
assert not [m for m in mods if m not in sys.modules]
assert "newton" not in sys.modules and not any(m.startswith("newton.") for m in sys.modules)
assert "lavastruct.coupling.newton_coupling" not in sys.modules
for m in mods:  # each declaration module imported first, with no lavastruct module loaded
    for k in [k for k in sys.modules if k == "lavastruct" or k.startswith("lavastruct.")]:
        del sys.modules[k]
    importlib.import_module(m)
    importlib.import_module("lavastruct.effects").all_effects()
print(json.dumps(plan.names))
"""
    r = _run(code)
    assert r.returncode == 0, r.stderr[-3000:]
    names = json.loads(r.stdout.strip().splitlines()[-1])
    assert "continuity" in names and not any(n.startswith("coupling") for n in names)
