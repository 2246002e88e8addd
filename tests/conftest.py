"""Shared helpers: scenes built from dicts, sized for a 2-core CPU."""

from __future__ import annotations

import copy
import os

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING if hasattr(wp, "LOG_WARNING") else wp.config.log_level
wp.init()

DEVICE = os.environ.get("LAVASTRUCT_TEST_DEVICE", "cpu")
# one thread per run (solver.cpu_threads = 0 resolves through this): pytest-xdist already runs a worker process
# per core; tests/test_cpu_threads.py sets the threads it tests in the scene (subprocesses inherit the variable)
os.environ.setdefault("LAVASTRUCT_CPU_THREADS", "1")


def merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def channel(dp: float, L: float, nu: float, F: float, n_periodic: int = 6, **extra) -> dict:
    """Plates at z = 0 and z = L, periodic in x and y (n_periodic spacings), body force F along x."""
    w = n_periodic * dp
    base = {
        "name": "channel",
        "gravity": [F, 0.0, 0.0],
        "domain": {"lo": [0.0, 0.0, 0.0], "hi": [w, w, L], "periodic": ["x", "y"]},
        "solver": {"dp": dp, "t_end": 1.0},
        "material": {"density": 1000.0, "viscosity": {"law": "constant", "nu": nu}},
        "fluid": [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [w, w, L], "hydrostatic": False}],
        "boundary": [
            {"type": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
            {"type": "plane", "point": [0.0, 0.0, L], "normal": [0.0, 0.0, -1.0]},
        ],
    }
    return merge(base, extra)


def column_in_tank(dp: float, width: float, height: float, tank_height: float, nu: float, n_y: int = 6,
                   fluid_width: float | None = None, tank_width: float | None = None, **extra) -> dict:
    """A fluid column against the left wall of a tank, quasi-2D (periodic in y)."""
    wy = n_y * dp
    tw = tank_width or width
    base = {
        "name": "column",
        "gravity": [0.0, 0.0, -9.81],
        "domain": {"lo": [0.0, 0.0, 0.0], "hi": [tw, wy, tank_height], "periodic": ["y"]},
        "solver": {"dp": dp, "t_end": 1.0},
        "material": {"density": 1000.0, "viscosity": {"law": "constant", "nu": nu}},
        "fluid": [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [fluid_width or width, wy, height]}],
        "boundary": [{"type": "tank", "lo": [0.0, -1.0, 0.0], "hi": [tw, 2.0, tank_height],
                      "open_faces": ["+z", "-y", "+y"]}],
    }
    return merge(base, extra)


@pytest.fixture
def device():
    return DEVICE
