"""Members as dask.distributed tasks: the cluster, one member's run, the "done" marker.

A member runs in ``DIR/members/<id>/`` (result.h5, run.log, summary.json when a load report is needed).
It is finished once ``done`` exists there: a JSON record written last, atomically (temporary file, fsync,
rename), read back instead of rerunning when the study or sweep is started again. A member that blows
up keeps only its run.log (with the diagnosis) and ``done``; one with bad input only its run.log (written
by the driver before anything runs, and rewritten identically on a restart); one that fails otherwise
("error") keeps its files for inspection and gets no ``done``, so a restart tries it again.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
import traceback
from pathlib import Path

DONE = "done"
LOG = "run.log"
DASK_MISSING = ("dask.distributed is not installed; studies and sweeps run their members on it: "
                "pip install 'dask[distributed]' (or pip install -e '.[study]')")


def require_dask():
    from ..errors import LavastructError

    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise LavastructError(DASK_MISSING) from None


def write_atomic(path: Path, text: str):
    from ..io.hdf5 import fsync_replace

    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    fsync_replace(tmp, path)


def read_done(member_dir: Path) -> dict | None:
    p = Path(member_dir) / DONE
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def _clear(member_dir: Path, keep=(LOG,)):
    for p in Path(member_dir).iterdir():
        if p.name in keep:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def card_name(device: str) -> str:
    import warp as wp

    d = wp.get_device(device)
    return "cpu" if d.is_cpu else str(getattr(d, "name", device))


def run_member(spec: dict) -> dict:
    """One member, inside a dask worker. ``spec``: id, params, scene, overrides, dir, device, metrics, report.
    Returns the record that ``done`` holds (also for an error, which writes no ``done``)."""
    from ..errors import BlowUpError, SceneError
    from ..scene import load_scene
    from . import metrics as M

    d = Path(spec["dir"])
    d.mkdir(parents=True, exist_ok=True)
    old = read_done(d)
    if old is not None:
        return old
    _clear(d, keep=())                          # what an interrupted attempt left
    rec = dict(id=spec["id"], params=spec["params"], status="ok", reason="", card=None, wall_s=None,
               wall_total_s=None, steps=None, t=None, particles=None, iterations=None, values={}, tile_peaks={})
    lg = logging.getLogger("lavastruct")
    fh = logging.FileHandler(d / LOG, mode="w")
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    saved = lg.level, lg.propagate             # restored below: a worker may be a thread of the caller
    lg.addHandler(fh)
    lg.setLevel(logging.INFO)
    lg.propagate = False
    t0 = time.perf_counter()
    try:
        lg.info("member %s: %s", spec["id"], " ".join(spec["overrides"]) or "(scene as is)")
        scene = load_scene(spec["scene"], spec["overrides"])
        import warp as wp

        if hasattr(wp, "LOG_WARNING"):
            wp.config.log_level = wp.LOG_WARNING
        wp.init()
        from ..simulation import Simulation

        rec["card"] = card_name(spec["device"])
        sim = Simulation(scene, spec["device"])
        rec["particles"] = int(sim.model.n)
        lg.info("%d fluid + %d boundary particles on %s", sim.model.n_fluid, sim.model.n_boundary, rec["card"])
        s = sim.run(d, progress=False)
        rec.update(wall_s=s.wall_s, steps=s.steps, t=s.t)
        if s.status != "ok":
            raise RuntimeError(f"run ended with status {s.status!r}: {s.message}")
        rec["iterations"] = M.linear_iterations(d)
        summary = None
        if spec.get("report") or M.NEEDS_REPORT & set(spec["metrics"]):
            from ..report import make_report

            summary = make_report(d, figures=False, progress=False).summary
            rec["tile_peaks"] = M.tile_peaks(summary)
        for name in spec["metrics"]:
            rec["values"][name] = M.compute(name, scene, d, summary)
        lg.info("done: %d steps, %.3f s wall; %s", s.steps, s.wall_s,
                ", ".join(f"{k} = {v:.6g}" for k, v in rec["values"].items()))
    except SceneError as e:
        rec.update(status="bad-input", reason=str(e))
    except BlowUpError as e:
        rec.update(status="blow-up", reason=str(e))
    except Exception as e:  # noqa: BLE001 - recorded, the sweep goes on
        rec.update(status="error", reason=f"{type(e).__name__}: {e}")
        lg.error("%s", traceback.format_exc())
    finally:
        rec["wall_total_s"] = time.perf_counter() - t0
        if rec["status"] != "ok":
            lg.error("member %s: %s: %s", spec["id"], rec["status"], rec["reason"])
        lg.removeHandler(fh)
        lg.setLevel(saved[0])
        lg.propagate = saved[1]
        fh.close()
    if rec["status"] in ("blow-up", "bad-input"):
        _clear(d)                               # only the log stays (and the marker below)
    if rec["status"] in ("ok", "blow-up"):
        write_atomic(d / DONE, json.dumps(rec, indent=1, sort_keys=True, allow_nan=True))
    return rec


def check_device(device: str) -> str:
    """``--device`` is cpu, cuda or cuda:N (checked before anything is written; the GPU count when the
    cluster opens)."""
    from ..errors import LavastructError

    if device in ("cpu", "cuda") or (device.startswith("cuda:") and device[len("cuda:"):].isdigit()):
        return device
    raise LavastructError(f"--device: {device!r}: expected cpu, cuda or cuda:N")


def parse_gpu_ids(device: str, n: int) -> list[int]:
    """CUDA ordinals (as this process sees them, n devices) that ``--device`` names: all for "cuda", N for
    "cuda:N"."""
    from ..errors import LavastructError

    check_device(device)
    ids = list(range(n)) if device == "cuda" else [int(device[len("cuda:"):])]
    if not ids or max(ids) >= n:
        raise LavastructError(f"--device: {device!r}: {n} CUDA device(s) found")
    return ids


def gpu_ids(device: str) -> list[int]:
    import warp as wp

    wp.init()
    return parse_gpu_ids(device, wp.get_cuda_device_count())


def gpu_worker_env(ids: list[int], visible: str | None = None) -> dict[str, dict[str, str]]:
    """{worker name: environment} of one worker per GPU: CUDA_VISIBLE_DEVICES of the worker of ordinal i is
    that one device, so the member inside sees it as cuda:0 (CUDA: ordinals renumber from 0 over the visible
    devices). Ordinal i counts over this process's visible devices: with CUDA_VISIBLE_DEVICES set here
    (``visible``, e.g. "2,3" or GPU UUIDs under SLURM) the worker gets its i-th entry, not physical GPU i."""
    vis = [v.strip() for v in visible.split(",")] if visible else None
    return {f"gpu{i}": {"CUDA_VISIBLE_DEVICES": vis[i] if vis else str(i)} for i in ids}


def gpu_cluster(envs: dict[str, dict[str, str]]):
    """A SpecCluster of one single-threaded Nanny worker (a process) per entry of ``envs``, with that
    environment (set in the worker process before the member imports Warp); scheduler on 127.0.0.1."""
    from dask.distributed import Nanny, Scheduler, SpecCluster

    local = {"host": "127.0.0.1", "dashboard": False, "dashboard_address": None}
    spec = {name: {"cls": Nanny, "options": {"nthreads": 1, "env": env, **local}} for name, env in envs.items()}
    return SpecCluster(workers=spec, scheduler={"cls": Scheduler, "options": local}, silence_logs=logging.ERROR)


def open_client(workers: int, scheduler: str | None, device: str):
    """(client, member device). Existing cluster at ``scheduler`` (the device as given: its workers' own
    pinning); else a LocalCluster of ``workers`` CPU processes (one thread each), or with a CUDA device one
    worker per GPU pinned by CUDA_VISIBLE_DEVICES (gpu_worker_env), whose members run on cuda:0."""
    from dask.distributed import Client, LocalCluster

    quiet = dict(silence_logs=logging.ERROR, dashboard_address=None)
    if scheduler:
        return Client(scheduler), device
    if device.startswith("cuda"):
        cluster = gpu_cluster(gpu_worker_env(gpu_ids(device), os.environ.get("CUDA_VISIBLE_DEVICES")))
        return Client(cluster), "cuda:0"
    # the cores shared among the member processes: each member's CPU launches get cores // workers threads
    # (solve/threads.py), unless the variable is set already
    from ..solve.threads import usable_cores

    threads = os.environ.get("LAVASTRUCT_CPU_THREADS") or str(max(1, usable_cores() // max(workers, 1)))
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           env={"LAVASTRUCT_CPU_THREADS": threads}, **quiet)
    return Client(cluster), device


def run_all(specs: list[dict], workers: int, scheduler: str | None, device: str, progress: bool = True) -> dict:
    """Run the unfinished members as tasks; return {id: record} of all of them (finished ones from ``done``)."""
    out = {}
    todo = []
    for s in specs:
        rec = read_done(s["dir"])
        if rec is not None:
            out[s["id"]] = rec
        else:
            todo.append(s)
    if not todo:
        return out
    from dask.distributed import as_completed
    from tqdm import tqdm

    client, member_device = open_client(workers, scheduler, device)
    try:
        futs = [client.submit(run_member, dict(s, device=member_device), key=f"lavastruct-{s['id']}-{os.getpid()}",
                              pure=False) for s in todo]
        bar = tqdm(total=len(specs), initial=len(specs) - len(todo), unit="member", disable=not progress,
                   desc="members")
        for f in as_completed(futs):
            try:
                rec = f.result()
            except Exception as e:  # noqa: BLE001 - a worker that died: the member is an error
                sid = f.key.split("-")[1]
                rec = dict(id=sid, params=next(s["params"] for s in todo if s["id"] == sid), status="error",
                           reason=f"{type(e).__name__}: {e}", values={}, tile_peaks={})
            out[rec["id"]] = rec
            bar.update(1)
        bar.close()
    finally:
        cluster = client.cluster
        client.close()
        if cluster is not None:
            cluster.close()
    return out
