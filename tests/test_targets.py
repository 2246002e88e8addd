"""benchmarks/targets.py, which reads issue 12's verdicts off a GPU session's JSON: on synthetic files whose
answers are worked out by hand here, each target is met or missed by the factor the arithmetic gives, the
two-level refreshes are amortised into ms/step, a CPU file never stands in for a GPU one, and a target without a
file says so. (A tool check, not physics: the verdicts go into closing notes, so a wrong one would mislead.)"""

from __future__ import annotations

import importlib.util
import json
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _targets():
    spec = importlib.util.spec_from_file_location("targets", ROOT / "benchmarks" / "targets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _doc(device, rows, **extra):
    return dict(benchmark="run", device=device, card="test card", results=rows, **extra)


def test_verdicts_from_synthetic_session_files(tmp_path):
    files = {
        # 2.9 ms/step + 0.05 s every 500 steps = 3.0 ms/step; dt 1e-4 s: 30.0 s a simulated second x (3.0/3.0)
        "run_crucible_cap_precond_dp0.008.json": _doc("cuda:0", [
            dict(variant="jacobi", scheme="semi_implicit", ms_per_step=19.0, mean_dt_s=1e-4, particles=102218),
            dict(variant="two_level", scheme="semi_implicit", ms_per_step=2.9, mean_dt_s=1e-4, particles=102218,
                 coarse_every=500, coarse_refresh_s_mean=0.05)]),
        # a faster CPU row must not count
        "run_crucible_cap_cpu_dp0.008.json": _doc("cpu", [
            dict(variant="x", scheme="semi_implicit", ms_per_step=0.1, mean_dt_s=1e-4, particles=102218)]),
        "run_crucible_scale_dp0.008.json": _doc("cuda:0", [
            dict(variant="explicit", scheme="explicit", ms_per_step=4.0, mipps=25.55, particles=102218)]),
        "run_crucible_scale_dp0.0028.json": _doc("cuda:0", [
            dict(variant="explicit", scheme="explicit", ms_per_step=50.0, mipps=22.6, particles=1129240),
            dict(variant="explicit_list", scheme="explicit", ms_per_step=45.0, mipps=25.1, particles=1129240)]),
        "run_crucible_scale_si_dp0.00195.json": _doc("cuda:0", [
            dict(variant="semi_implicit", scheme="semi_implicit", ms_per_step=100.0, mean_dt_s=2.5e-5,
                 particles=2_800_000)]),
        "run_wall_impact_coupled.json": _doc("cuda:0", [
            dict(variant="free", scheme="explicit", ms_per_step=10.0, particles=1),
            dict(variant="fixed", scheme="explicit", ms_per_step=7.0, particles=1)]),
    }
    for name, doc in files.items():
        (tmp_path / name).write_text(json.dumps(doc))
    t = _targets()
    v = {r["target"].split(":")[0].split(" (")[0]: r for r in t.check(t._load([tmp_path]))}
    cap = v["crucible at the cap, dp 0.008"]
    assert cap["status"] == "met" and cap["value"] == pytest.approx(30.0)  # 3.0 ms / 1e-4 s
    mipps = v["explicit MIPPS at about 1M particles"]
    assert mipps["status"] == "missed" and mipps["value"] == pytest.approx(25.1)  # the faster variant
    assert mipps["factor_over_limit"] == pytest.approx(150.0 / 25.1)
    lin = v["explicit ms/step per particle against the smallest"]
    # per particle: 45 / 1,129,240 against 4 / 102,218 (the fastest variant of each file)
    assert lin["value"] == pytest.approx((45.0 / 1129240) / (4.0 / 102218)) and lin["status"] == "met"
    big = v["about 2.8M particles, semi-implicit"]
    assert big["status"] == "missed" and big["value"] == pytest.approx(4000.0)  # 0.1 s / 2.5e-5 s
    assert big["factor_over_limit"] == pytest.approx(2.0)
    share = v["coupling's share of the wall_impact step"]
    assert share["status"] == "missed" and share["value"] == pytest.approx(0.3)
    assert v["tank made twice as long"]["status"] == "no data"
    assert "run_crucible_cap_precond_dp0.008.json | two_level" in t.table(t._load([tmp_path]))
    # gpu_session.sh packs its results into one tar (a device call returns at most 8 files): the same verdicts
    with tarfile.open(tmp_path / "results.tar", "w") as tar:
        for name in files:
            tar.add(tmp_path / name, arcname=f"./{name}")
    assert t.check(t._load([tmp_path / "results.tar"])) == t.check(t._load([tmp_path]))
    # without the run near 100k particles the scaling target has no verdict (not one from 1.13M alone)
    (tmp_path / "run_crucible_scale_dp0.008.json").unlink()
    v = {r["target"].split(":")[0].split(" (")[0]: r for r in t.check(t._load([tmp_path]))}
    assert v["explicit ms/step per particle against the smallest"]["status"] == "no data"
