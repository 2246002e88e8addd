"""The run's HDF5 layout, XDMF sidecar, resolved scene, and blow-up handling."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the dam-break slab widened to 6 spacings at dp = 0.02 m (a periodic axis must span 4h)
WIDE = ["--set", "domain.hi=[0.6, 0.12, 0.3]", "--set", "fluid.0.hi=[0.1, 0.12, 0.2]"]


def test_run_writes_documented_layout(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "lavastruct", "run", str(ROOT / "scenarios" / "dam_break.toml"),
                        "--out", str(out), "--no-progress", "--set", "solver.t_end=0.01",
                        "--set", "output.interval=0.005", "--set", "solver.dp=0.02", *WIDE],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    with h5py.File(out / "result.h5", "r") as f:
        a = f.attrs
        assert a["format"] == "lavastruct-run"
        scene = json.loads(a["scene"])
        assert scene["solver"]["dp"] == 0.02  # the override is in the resolved scene
        assert scene["solver"]["h_factor"] == 1.3  # defaults are filled in
        assert a["dp"] == 0.02 and abs(a["h"] - 0.026) < 1e-12
        assert a["device"] == "cpu"
        frames = sorted(f["frames"].keys())
        assert frames[0] == "000000" and len(frames) >= 3
        nf = int(a["n_fluid"])
        last = f["frames"][frames[-1]]
        assert last["x"].shape == (nf, 3) and last["v"].shape == (nf, 3)
        assert last["rho"].shape == (nf,) and last["p"].shape == (nf,)
        assert abs(last.attrs["t"] - 0.01) < 0.002 and last.attrs["step"] > 0
        assert np.isfinite(last["x"][()]).all()
        # mass conservation: every fluid particle is still there and active
        assert last["active"][()].all()
        assert "kinetic_energy" in f["diagnostics"]
    xdmf = (out / "result.xdmf").read_text()
    assert xdmf.count("<Grid Name=\"frame") == len(frames)
    assert "result.h5:/frames/000000/x" in xdmf
    assert json.loads((out / "scene.resolved.json").read_text())["solver"]["dp"] == 0.02
    assert (out / "run.log").exists() and (out / "checkpoint.h5").exists()


def test_blow_up_stops_with_diagnosis_and_keeps_checkpoint(tmp_path):
    out = tmp_path / "run"
    # c0 far too low for a 2 m/s surge: particles exceed v_limit = 2 c0 and the run must stop
    r = subprocess.run([sys.executable, "-m", "lavastruct", "run", str(ROOT / "scenarios" / "dam_break.toml"),
                        "--out", str(out), "--no-progress", "--set", "solver.dp=0.02", "--set", "solver.c0=0.6",
                        "--set", "output.interval=0.01", *WIDE], capture_output=True, text=True, timeout=900)
    assert r.returncode == 3, r.stderr
    assert "blow-up at t =" in r.stderr and "v_limit" in r.stderr
    assert (out / "FAILED.txt").exists()
    with h5py.File(out / "result.h5", "r") as f:
        assert f.attrs["status"] == "blow-up"
        nf = int(f.attrs["n_fluid"])
    with h5py.File(out / "checkpoint.h5", "r") as f:
        v = f["v"][()][:nf]
        assert np.isfinite(v).all()
        assert np.linalg.norm(v, axis=1).max() <= 1.2  # the last healthy state (below v_limit = 2 c0)
