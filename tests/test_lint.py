"""Lint gate (issue 15): ``ruff check`` over the package, the tests and the benchmarks must pass.

The rules and the line length (120) come from ``[tool.ruff]`` in pyproject.toml. ruff is in the
``test`` extra, so a missing ruff is a broken test environment: the test fails rather than skips.
"""

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _ruff_command() -> list[str]:
    if importlib.util.find_spec("ruff") is not None:
        return [sys.executable, "-m", "ruff"]
    exe = shutil.which("ruff")
    if exe is not None:
        return [exe]
    raise AssertionError("ruff is not installed: install the test extra (pip install -e '.[test]')")


def test_ruff_check():
    cmd = _ruff_command() + ["check", "lavastruct", "tests", "benchmarks"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, f"{' '.join(cmd)} failed (exit {r.returncode}):\n{r.stdout}{r.stderr}"
