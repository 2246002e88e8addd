"""Bad scene files: one clear message naming the key and what was expected, exit code 2,
and nothing written."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOOD = (ROOT / "scenarios" / "dam_break.toml").read_text()


def run_cli(tmp_path, text, *extra):
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "lavastruct", "run", str(scene), "--out", str(out), "--no-progress",
                        *extra], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    return r, out


CASES = [
    ("unknown key", GOOD.replace("dp = 0.01", "dp = 0.01\ndpp = 2"), "solver.dpp: unknown key"),
    ("wrong type", GOOD.replace("dp = 0.01", 'dp = "fine"'), "solver.dp: expected a number (m), got str"),
    ("missing required", GOOD.replace("t_end = 0.3", ""), "solver.t_end: missing required key"),
    ("non-positive spacing", GOOD.replace("dp = 0.01", "dp = -0.01"), "solver.dp: expected a value > 0"),
    ("bad choice", GOOD.replace('scheme = "explicit"', 'scheme = "magic"'),
     "solver.scheme: expected one of 'explicit', 'semi_implicit', 'auto'"),
    ("thread count", GOOD.replace('scheme = "explicit"', 'scheme = "explicit"\ncpu_threads = 3'),
     "solver.cpu_threads: expected one of 0, 1, 2, 4, 8, got 3"),
    ("missing mesh", GOOD + '\n[[boundary]]\ntype = "mesh"\nfile = "no_such_wall.stl"\n',
     "boundary[1].file: mesh file 'no_such_wall.stl' not found"),
    ("short vector", GOOD.replace("lo = [0.0, 0.0, 0.0]\nhi = [0.6", "lo = [0.0, 0.0]\nhi = [0.6"),
     "domain.lo: expected a list of 3 numbers"),
    ("periodic length", GOOD.replace("hi = [0.6, 0.06, 0.3]", "hi = [0.6, 0.065, 0.3]"),
     "domain.periodic: axis y length"),
    ("not toml", "this is = = not toml", "not valid TOML"),
    ("empty fluid region", GOOD.replace("hi = [0.1, 0.06, 0.2]", "hi = [0.001, 0.06, 0.2]"),
     "fluid[0]: the region holds no particle"),
    ("bad yield stress law", GOOD.replace('nu = 1e-6 }', 'nu = 1e-6, yield_law = "bingham", '
                                          'yield_stress_law = "dragoni" }'),
     "material.viscosity.yield_stress_law: expected one of 'constant', 'dragoni1989', got 'dragoni'"),
    ("no liquidus", GOOD.replace('nu = 1e-6 }', 'nu = 1e-6, yield_law = "bingham", yield_stress_law = "dragoni1989" }'),
     "material.viscosity.dragoni_T_liquidus: yield_stress_law 'dragoni1989' needs the liquidus temperature > 0 (K)"),
]


@pytest.mark.parametrize("label,text,message", CASES, ids=[c[0] for c in CASES])
def test_bad_scene_is_rejected_cleanly(tmp_path, label, text, message):
    r, out = run_cli(tmp_path, text)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists(), "a rejected scene must write nothing"


def test_bad_override_names_key(tmp_path):
    r, out = run_cli(tmp_path, GOOD, "--set", "solver.h_factor=abc")
    assert r.returncode == 2
    assert "solver.h_factor: expected a number" in r.stderr
    assert not out.exists()


def test_missing_scene_file(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lavastruct", "validate", str(tmp_path / "nope.toml")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "scene file not found" in r.stderr


def test_every_shipped_scene_validates():
    from lavastruct.scene import load_scene

    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        load_scene(path)  # raises on any problem


def test_scene_reference_is_current():
    r = subprocess.run([sys.executable, "-m", "lavastruct", "schema"], capture_output=True, text=True)
    assert r.returncode == 0
    assert r.stdout.strip() in (ROOT / "docs" / "scenes.md").read_text(), \
        "docs/scenes.md is stale: regenerate its table with `lavastruct schema`"
