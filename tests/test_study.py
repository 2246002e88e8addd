"""``lavastruct study`` / ``lavastruct sweep`` on dask.distributed (issue 13), CPU, small.

Scene: start-up plane Poiseuille flow (Morris et al. 1997), L = 1 mm, nu = 1e-6 m^2/s, F = 1e-4 m/s^2, a
1 mm x 1 mm periodic cell (a multiple of every dp below), dummy walls, explicit scheme, t_end = 0.05 s
(half the viscous time L^2 / (pi^2 nu)), 216..4096 fluid particles.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import dask.distributed  # noqa: F401  (in the test extra: a missing dask fails here, it does not skip)

from lavastruct.cli import main
from lavastruct.study.tables import pareto_flags

L = 1e-3
SCENE = """name = "poiseuille_small"
gravity = [1e-4, 0.0, 0.0]
[domain]
lo = [0.0, 0.0, 0.0]
hi = [1.0e-3, 1.0e-3, 1.0e-3]
periodic = ["x", "y"]
[solver]
dp = 1.6666666666666666e-4
scheme = "explicit"
boundary_model = "dummy"
t_end = 0.05
c0 = 1.25e-3
[material]
density = 1000.0
viscosity = { law = "constant", nu = 1e-6 }
[[fluid]]
type = "box"
lo = [0.0, 0.0, 0.0]
hi = [1.0e-3, 1.0e-3, 1.0e-3]
hydrostatic = false
[[boundary]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[boundary]]
type = "plane"
point = [0.0, 0.0, 1.0e-3]
normal = [0.0, 0.0, -1.0]
[output]
interval = 0.05
checkpoint = false
"""
#: a grid of viscosities, the second one invalid (nu >= 0 is required)
SWEEP = """[sweep]
metrics = ["poiseuille_l2"]
[sweep.params]
"material.viscosity.nu" = { values = [1e-6, -1e-6, 2e-6, 4e-6] }
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    (d / "pois.toml").write_text(SCENE)
    (d / "sweep.toml").write_text(SWEEP)
    return d


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_study_poiseuille_convergence_and_pareto(files):
    out = files / "study"
    dps = [L / n for n in (6, 8, 12, 16)]
    rc = main(["study", str(files / "pois.toml"), "--vary", "solver.dp=" + ",".join(repr(v) for v in dps),
               "--out", str(out), "--workers", "2", "--no-progress"])
    assert rc == 0
    rows = _rows(out / "study.csv")
    assert len(rows) == 4
    for f in ("study.md", "study.json", "pareto.png"):
        assert (out / f).is_file()
    for r in rows:
        assert r["status"] == "ok" and r["card"] == "cpu"
        assert (out / "members" / r["id"] / "run.log").is_file() and (out / "members" / r["id"] / "done").is_file()
    err = [float(r["error"]) for r in rows]
    wall = [float(r["wall_s"]) for r in rows]
    print("dp:", [f"{v:.4g}" for v in dps], "error:", [f"{e:.4g}" for e in err], "wall_s:", [f"{w:.3g}" for w in wall],
          "steps:", [r["steps"] for r in rows], "particles:", [r["particles"] for r in rows])
    # the error falls with dp at every refinement
    assert all(a > b for a, b in zip(err, err[1:]))
    # expected order 2: the Morris Laplacian with a fixed h / dp on the particle lattice, and the second-order
    # predictor-corrector in time (dt is capped by solver.dt_max here). Measured 1.94 (1.88 / 1.37 / 1.99
    # between neighbours); asserted >= 1.5 over the four
    order = json.loads((out / "study.json").read_text())["observed_order"]
    slope = math.log(err[0] / err[-1]) / math.log(dps[0] / dps[-1])
    print(f"observed order {order:.3f} (least squares), {slope:.3f} (ends)")
    assert order > 1.5 and slope > 1.5
    # Pareto flag: on the front iff no other member has both a smaller error and a smaller wall time
    flags = [r["pareto"] == "True" for r in rows]
    expect = [not any(err[j] < err[i] and wall[j] < wall[i] for j in range(4) if j != i) for i in range(4)]
    assert flags == expect
    assert pareto_flags([(1, 1), (2, 2), (0.5, 3), (2, 0.5)]) == [True, False, True, True]
    assert "| id |" in (out / "study.md").read_text()


def _sweep(files, out, extra=(), proc=False):
    argv = ["sweep", str(files / "pois.toml"), "--plan", str(files / "sweep.toml"), "--out", str(out),
            "--workers", "2", "--no-progress", *extra]
    if proc:
        return subprocess.Popen([sys.executable, "-m", "lavastruct", *argv], cwd=files, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return main(argv)


def _compare(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "card")} for r in rows]


@pytest.fixture(scope="module")
def full_sweep(files):
    out = files / "sweep_full"
    assert _sweep(files, out) == 0
    return out


def test_sweep_bad_member_recorded(full_sweep):
    rows = _rows(full_sweep / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok", "bad-input", "ok", "ok"]
    bad = rows[1]
    assert "material.viscosity.nu" in bad["reason"] and ">= 0" in bad["reason"]
    assert sorted(p.name for p in (full_sweep / "members" / bad["id"]).iterdir()) == ["run.log"]
    assert "material.viscosity.nu" in (full_sweep / "members" / bad["id"] / "run.log").read_text()
    for r in (rows[0], rows[2], rows[3]):
        assert float(r["poiseuille_l2"]) < 0.05
        assert (full_sweep / "members" / r["id"] / "done").is_file()
    assert (full_sweep / "sweep.parquet").is_file() or "pyarrow" in (full_sweep / "sweep.md").read_text()


def test_sweep_killed_and_restarted(files, full_sweep):
    out = files / "sweep_killed"
    p = _sweep(files, out, proc=True)
    members = out / "members"
    t0 = time.time()
    try:
        while not (members.is_dir() and any(members.glob("*/done"))):
            assert p.poll() is None, "the sweep ended before a member was done"
            assert time.time() - t0 < 60
            time.sleep(0.02)
    finally:
        os.killpg(p.pid, signal.SIGKILL)  # the sweep's own process group: driver, scheduler, workers
        p.wait()
    done0 = {d.parent.name: d.stat().st_mtime_ns for d in members.glob("*/done")}
    assert 1 <= len(done0) < 3, done0  # killed with members unfinished
    assert not (out / "sweep.csv").exists()
    assert _sweep(files, out) == 0
    for k, m in done0.items():  # finished members were not run again
        assert (members / k / "done").stat().st_mtime_ns == m
    assert _compare(_rows(out / "sweep.csv")) == _compare(_rows(full_sweep / "sweep.csv"))
    a, b = (json.loads((d / "sweep.json").read_text())["rows"] for d in (out, full_sweep))
    assert [r["poiseuille_l2"] for r in a] == [r["poiseuille_l2"] for r in b]



@pytest.mark.parametrize("cmd, extra, plan, key", [
    ("study", ["--vary", "solver.dpp=1e-4,2e-4"], None, "solver.dpp"),
    ("study", ["--vary", "solver.dp="], None, "solver.dp"),
    ("study", ["--vary", "solver.dp=1e-4,,2e-4"], None, "solver.dp"),
    ("study", ["--vary", "solver.dp"], None, "solver.dp"),
    ("study", ["--vary", "material.viscosity.nu=1e-6,-1e-6"], None, "material.viscosity.nu"),
    ("study", ["--vary", "solver.dp=1e-4", "--metric", "nope"], None, "--metric"),
    ("study", ["--vary", "solver.dp=1e-4", "--metric", "front:w"], None, "--metric"),
    ("study", ["--vary", "solver.dp=1e-4", "--device", "gpu0"], None, "--device"),
    ("sweep", [], '[sweep.params]\n"solver.foo" = { values = [1, 2] }\n', "solver.foo"),
    ("sweep", ["--samples", "2"], '[sweep.params]\n"material.viscosity.nu" = { dist = "uniform", lo = 2e-6, '
     'hi = 1e-6 }\n', "material.viscosity.nu"),
    ("sweep", ["--samples", "2"], '[sweep.params]\n"material.viscosity.nu" = { dist = "normal", mean = 1e-6, '
     'sd = 0.0 }\n', "material.viscosity.nu"),
    ("sweep", ["--samples", "0"], '[sweep.params]\n"material.viscosity.nu" = { dist = "lognormal", mu = -14.0, '
     'sigma = 0.2 }\n', "--samples"),
    ("sweep", [], '[sweep.params]\n"material.viscosity.nu" = { values = [] }\n', "material.viscosity.nu"),
])
def test_bad_input_exit_2(files, tmp_path, capsys, cmd, extra, plan, key):
    out = tmp_path / "out"
    argv = [cmd, str(files / "pois.toml"), "--out", str(out), "--no-progress", *extra]
    if plan is not None:
        (tmp_path / "plan.toml").write_text(plan)
        argv += ["--plan", str(tmp_path / "plan.toml")]
    assert main(argv) == 2
    assert key in capsys.readouterr().err
    assert not out.exists()


def test_dask_missing_exit_2(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import fails as if not installed
    out = tmp_path / "out"
    assert main(["study", str(files / "pois.toml"), "--vary", "solver.dp=1e-4", "--out", str(out)]) == 2
    assert "dask" in capsys.readouterr().err and not out.exists()


def test_probe_series_metric_against_the_finest(files):
    """--metric probe:NAME: a velocity probe at mid-channel, two resolutions; the error is the RMS of
    the coarse series (interpolated on the fine one's times) minus the fine one, / the fine series'
    range. Start-up Poiseuille: the mid-channel speed rises monotonically to 0.71 v_max at t_end; the
    coarse L/6 profile is 1.4% off in L2 (test above), so its probe series is off by a few percent
    of the range, not 0 and not of order 1."""
    scene = SCENE + '[[probe]]\nname = "mid"\nquantity = "velocity"\nposition = [5e-4, 5e-4, 5e-4]\n'
    (files / "pois_probe.toml").write_text(scene)
    out = files / "study_probe"
    dps = [L / 6, L / 12]
    rc = main(["study", str(files / "pois_probe.toml"), "--vary", "solver.dp=" + ",".join(repr(v) for v in dps),
               "--metric", "probe:mid", "--out", str(out), "--workers", "2", "--no-progress"])
    assert rc == 0
    rows = _rows(out / "study.csv")
    err = [float(r["error"]) for r in rows]
    print("probe:mid series error against dp = L/12:", err)
    assert err[1] == 0.0                  # the reference member against itself
    assert 1e-4 < err[0] < 0.2


def test_series_error_and_hydrostatic_reference():
    """series_error on analytic signals: v = ref + 0.1 sin (an offset wave) on a shifted time grid ->
    RMS 0.1 / sqrt(2) of a range-2 reference (0.0354); hydrostatic_reference of wall_impact_small:
    rho0 g W H^2 / 2 = 2350 x 9.81 x 0.2 x 0.25^2 / 2 = 144.08 N."""
    import numpy as np

    from lavastruct.scene.loader import load_scene
    from lavastruct.study import metrics as M

    t_ref = np.linspace(0.0, 1.0, 2001)
    t = np.linspace(-0.1, 1.1, 5001)
    ref = np.sin(2 * np.pi * t_ref)
    v = np.sin(2 * np.pi * t) + 0.1 * np.sin(2 * np.pi * 20 * t)
    assert M.series_error(t, v, t_ref, ref) == pytest.approx(0.1 / math.sqrt(2) / 2.0, rel=2e-3)
    scene = load_scene(Path(__file__).resolve().parents[1] / "scenarios" / "wall_impact_small.toml")
    # rel 1e-6: the tile mesh (STL) stores float32 vertices, its bottom is at -7e-10 m, not 0
    assert M.hydrostatic_reference(scene) == pytest.approx(2350 * 9.81 * 0.2 * 0.25**2 / 2, rel=1e-6)


# -- Huppert front: an analytic reference ------------------------------------------------------------------
def test_huppert_front_study(tmp_path):
    """--metric huppert_front over solver.dp = 0.015, 0.01 of the Huppert (1982) current of
    validation/huppert.py (write_scene: the similarity profile at t0 = 0.445 s, x_N = 0.3 m, A = 0.0144 m^2,
    nu = 0.01 m^2/s, at rest, dummy walls, run to similarity time 2.5 t0; periodic width 0.09 m, the
    narrowest multiple of both dp at least twice the kernel support 4h = 0.078 m of dp = 0.015).

    Tolerance: the finest member (dp = 0.01, the dp of tests/test_lava_flows.py's Huppert test) must have its
    front within 5% of Huppert's x_N = 1.411 (g A^3 t / 3 nu)^(1/5), the tolerance that test asserts on the
    same front (leading particle + dp/2) at the same dp, and its justification (issue 4: a front a few
    particles thick, +4.2% measured there) holds here: this scene differs from it by its start at rest
    (no lubrication velocity: the nose starts slower, measured +2.85% at width 6 dp instead of +4.17%)
    and its width (periodic, the same quasi-2D current). Measured here: dp 0.015 +2.4%, dp 0.01 +2.8%:
    at these few-particle-thick noses the error does not fall with dp (benchmarks/huppert_resolution.py
    follows it to finer dp on a GPU), so only finiteness is asserted of the coarse member."""
    from lavastruct.scene import load_scene
    from lavastruct.validation import huppert as H

    scene = H.write_scene(tmp_path / "scene", dp=0.01, n_y=9)
    ref = H.scene_reference(load_scene(scene))
    # the mesh's area (200-point polygon of the concave profile) and front give t0 of huppert_scene back:
    # t0 ~ A^-3, the polygon's area is 0.07% short of A = 0.0144 -> 0.2%
    assert ref["t0"] == pytest.approx(H.start_time(0.3, 0.0144, 0.01), rel=5e-3)
    assert ref["width"] == pytest.approx(0.09) and ref["nu"] == 0.01
    out = tmp_path / "study"
    rc = main(["study", str(scene), "--vary", "solver.dp=0.015,0.01", "--metric", "huppert_front",
               "--out", str(out), "--workers", "2", "--no-progress"])
    assert rc == 0
    rows = _rows(out / "study.csv")
    print("huppert_front:", [(r["solver.dp"], r["error"], r["wall_s"], r["particles"]) for r in rows])
    assert [r["status"] for r in rows] == ["ok", "ok"]
    err = [float(r["error"]) for r in rows]
    assert all(math.isfinite(e) and e >= 0 for e in err)
    assert err[1] < 0.05
    assert json.loads((out / "study.json").read_text())["reference"] == "analytic"


def test_huppert_front_needs_a_current(files, tmp_path, capsys):
    """huppert_front on a scene that is not a Huppert current (Poiseuille: gravity along x): exit 2, nothing
    written."""
    out = tmp_path / "out"
    assert main(["study", str(files / "pois.toml"), "--vary", "solver.dp=1e-4", "--metric", "huppert_front",
                 "--out", str(out), "--no-progress"]) == 2
    assert "huppert_front" in capsys.readouterr().err and not out.exists()


# -- Parquet -------------------------------------------------------------------------------------------------
def test_sweep_parquet_matches_csv(full_sweep):
    """sweep.parquet (pyarrow, in the test and study extras) holds the rows of sweep.csv."""
    pq = pytest.importorskip("pyarrow.parquet")
    t = pq.read_table(full_sweep / "sweep.parquet").to_pylist()
    rows = _rows(full_sweep / "sweep.csv")
    assert [r["id"] for r in t] == [r["id"] for r in rows]
    assert [r["status"] for r in t] == [r["status"] for r in rows] == ["ok", "bad-input", "ok", "ok"]
    for a, b in zip(t, rows):
        assert a["material.viscosity.nu"] == float(b["material.viscosity.nu"])
        if b["status"] == "ok":
            assert a["poiseuille_l2"] == pytest.approx(float(b["poiseuille_l2"]), rel=1e-5)  # CSV: 6 digits
        else:
            assert a["poiseuille_l2"] is None and "material.viscosity.nu" in a["reason"]
    assert "pyarrow" not in (full_sweep / "sweep.md").read_text()


def test_parquet_note_without_pyarrow(tmp_path, monkeypatch):
    from lavastruct.study import tables as T

    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import fails as if not installed
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    note = T.write_parquet([{"a": 1.0}], ["a"], tmp_path / "x.parquet")
    assert "pip install pyarrow" in note and ".[study]" in note
    assert not (tmp_path / "x.parquet").exists()


def test_parquet_mixed_column(tmp_path):
    """A column whose values pyarrow cannot type as one (a grid axis of numbers and words) is written as
    text, not a crash after every member has run."""
    pq = pytest.importorskip("pyarrow.parquet")
    from lavastruct.study import tables as T

    rows = [{"k": 1.5, "s": "ok"}, {"k": "semi_implicit", "s": "ok"}, {"k": None, "s": None}]
    assert T.write_parquet(rows, ["k", "s"], tmp_path / "x.parquet") is None
    assert pq.read_table(tmp_path / "x.parquet").to_pydict() == {"k": ["1.5", "semi_implicit", None],
                                                               "s": ["ok", "ok", None]}


# -- --scheduler ADDRESS -------------------------------------------------------------------------------------
def test_study_on_an_existing_scheduler(files):
    """--scheduler: the members run as tasks on a cluster the caller started (here a LocalCluster of one
    in-process worker); a scheduler plugin records the tasks it saw finish; the cluster is not closed."""
    from dask.distributed import LocalCluster
    from distributed.diagnostics.plugin import SchedulerPlugin

    class Seen(SchedulerPlugin):
        def __init__(self):
            self.done = []

        def transition(self, key, start, finish, *args, **kwargs):
            if finish == "memory":
                self.done.append(str(key))

    seen = Seen()
    out = files / "study_scheduler"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        cluster.scheduler.add_plugin(seen)
        rc = main(["study", str(files / "pois.toml"), "--vary", f"solver.dp={L / 6!r},{L / 8!r}", "--out", str(out),
                   "--scheduler", cluster.scheduler_address, "--workers", "7", "--no-progress"])
        assert rc == 0
        assert cluster.scheduler.status.name == "running" and len(cluster.scheduler.workers) == 1
    rows = _rows(out / "study.csv")
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert sorted(k.rsplit("-", 1)[0] for k in seen.done) == [f"lavastruct-{r['id']}" for r in rows]


# -- one worker per GPU ---------------------------------------------------------------------------------------
def test_gpu_pinning_without_a_gpu():
    """--device cuda / cuda:N: which ordinals, and each worker's CUDA_VISIBLE_DEVICES (no GPU needed)."""
    from lavastruct.errors import LavastructError
    from lavastruct.study import runner as R

    assert R.parse_gpu_ids("cuda", 4) == [0, 1, 2, 3]
    assert R.parse_gpu_ids("cuda:2", 4) == [2]
    for bad, n in (("cuda:4", 4), ("cuda", 0), ("cuda:x", 2), ("cuda:-1", 2), ("gpu", 2)):
        with pytest.raises(LavastructError, match="--device"):
            R.parse_gpu_ids(bad, n)
    assert R.gpu_worker_env([0, 1]) == {"gpu0": {"CUDA_VISIBLE_DEVICES": "0"}, "gpu1": {"CUDA_VISIBLE_DEVICES": "1"}}
    # ordinals count over the driver's visible devices: with CUDA_VISIBLE_DEVICES=5,7 ordinal 1 is GPU 7
    assert R.gpu_worker_env([1], "5,7") == {"gpu1": {"CUDA_VISIBLE_DEVICES": "7"}}
    assert R.gpu_worker_env([0], "GPU-aa, GPU-bb") == {"gpu0": {"CUDA_VISIBLE_DEVICES": "GPU-aa"}}


def test_gpu_cluster_workers_get_their_env():
    """The cluster of gpu_cluster (the one --device cuda opens) on the CPU: one single-threaded worker
    process per entry, each seeing its own CUDA_VISIBLE_DEVICES; members are given cuda:0."""
    from dask.distributed import Client

    from lavastruct.study import runner as R

    with R.gpu_cluster(R.gpu_worker_env([0, 1], "3,5")) as cluster, Client(cluster) as client:
        client.wait_for_workers(2)
        env = client.run(lambda: os.environ.get("CUDA_VISIBLE_DEVICES"))
        threads = client.nthreads()
    assert sorted(env.values()) == ["3", "5"] and sorted(threads.values()) == [1, 1]
