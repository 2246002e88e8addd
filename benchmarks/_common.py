"""Helpers shared by the benchmark scripts (run.py, profile_step.py, explicit_vs_semi_implicit.py).

- ``commit()``, ``utc_now()``, ``machine_info(device)``: provenance (git commit, date, card, driver, warp).
- ``init_warp(device)``: quiet Warp init, returns the Device.
- ``variant_overrides(spec)``: ``scheme[:operator[:preset]]`` -> scene overrides.
- ``active_solver(sim)``: the solver of the scheme a Simulation steps now.
- ``particle_counts(sim)``: fluid / boundary / body / active fluid / wet (active) boundary.
- ``run_variant(...)``: build a scene, warm up, time a fixed number of steps or simulated window with a
  device sync only at chunk ends, and return one result row (the metrics below).
- ``add_ratios(rows, base, suffix)``: ratios of each row to a baseline row.
- ``write_json(path, doc)``: write-then-rename, so an interrupted run leaves the last complete file.

Metrics (``METRIC_DEFINITIONS`` is written into every JSON):
MIPPS = particles x steps / wall_s / 1e6, GPUSPH's "millions of (particle) iterations per second", i.e.
million particle-steps per second over all particles (fluid + boundary); ``mipps_fluid`` counts fluid only.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

METRIC_DEFINITIONS = {
    "mipps": "particles (fluid + boundary) x timed steps / timed wall s / 1e6: GPUSPH's MIPPS, million "
             "particle-steps (particle iterations) per second",
    "mipps_fluid": "as mipps with fluid particles only",
    "ms_per_step": "timed wall ms / timed steps (device synced at the end of every chunk of steps)",
    "wall_s_per_sim_s": "timed wall s / simulated s over the timed window",
    "sim_s_per_wall_s": "simulated s / timed wall s",
    "mean_dt_s": "simulated s / timed steps",
    "cg_iterations_per_step": "Krylov (CG or BiCGSTAB) iterations summed over the step's solves, per timed step",
    "wet_boundary": "boundary particles with fluid within the kernel support (solver wet mask, "
                    "solver.skip_dry_boundary); the others skip their neighbour loops",
    "cpu_threads": "threads of the CPU row launches (solver.cpu_threads resolved; solve/threads.py); 1 on CUDA",
    "peak_gpu_mem_bytes": "warp.get_mempool_used_mem_high(device): high-water mark of the CUDA memory pool "
                          "of the process (null on the CPU)",
    "gpu_process_mem_mib": "nvidia-smi --query-compute-apps used_memory of this process at the end (context "
                           "and allocations outside the pool included; null if not visible)",
}


def commit(root=None) -> str:
    """Short hash of HEAD of the source tree ``root`` (default this one), with "-dirty" when tracked files
    differ; else the first line of root/COMMIT, written where a tree is exported with git archive and by the
    sender of a checkout to the GPU machine, whose .git may be a stale copy (the 2026-12-21 calls were labelled
    with a HEAD four commits old): COMMIT wins where it names a commit that this git does not hold (the checkout
    is newer than its .git); a COMMIT left behind in a checkout whose git holds that commit is ignored; else
    "unknown"."""
    root = Path(root) if root is not None else ROOT
    f = root / "COMMIT"
    named = f.read_text().split("\n")[0].strip() if f.is_file() else ""
    try:
        h = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                           text=True).stdout.strip()
        if h and (root / ".git").exists():
            known = subprocess.run(["git", "cat-file", "-e", f"{named}^{{commit}}"], cwd=root,
                                   capture_output=True).returncode == 0 if named else True
            if not known:
                return named
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                   capture_output=True, text=True).stdout.strip()
            return h + ("-dirty" if dirty else "")
    except OSError:
        pass
    return named or "unknown"


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def init_warp(device: str):
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    wp.init()
    return wp.get_device(device)


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _nvidia_smi(args: list[str]) -> list[str] | None:
    try:
        r = subprocess.run(["nvidia-smi", *args], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout.strip().splitlines() if r.returncode == 0 else None


def machine_info(device: str) -> dict:
    """card, driver, GPU memory, CPU, host and versions; for the CPU device card is the CPU model and
    driver is null."""
    import warp as wp

    dev = wp.get_device(device)
    info = dict(device=str(device), warp=wp.__version__, python=platform.python_version(),
                host=platform.node(), cpu=_cpu_name(), cpu_count=os.cpu_count(), card=None, driver=None,
                gpu_memory_total_mib=None, cuda_driver=None)
    if dev.is_cuda:
        info["card"] = dev.name
        try:
            info["cuda_driver"] = ".".join(map(str, wp.get_cuda_driver_version()))
        except Exception:
            pass
        rows = _nvidia_smi(["-i", str(dev.ordinal), "--query-gpu=name,driver_version,memory.total",
                            "--format=csv,noheader,nounits"])
        if rows:
            f = [x.strip() for x in rows[0].split(",")]
            if len(f) >= 3:
                info.update(card=f[0], driver=f[1], gpu_memory_total_mib=float(f[2]))
    else:
        info["card"] = f"cpu ({info['cpu']}, {info['cpu_count']} cores)"
    return info


def gpu_memory(device: str) -> dict:
    """Peak pool memory of this process on a CUDA device (null on the CPU) and nvidia-smi's view."""
    import warp as wp

    dev = wp.get_device(device)
    out = dict(peak_gpu_mem_bytes=None, gpu_mem_current_bytes=None, gpu_process_mem_mib=None)
    if not dev.is_cuda:
        return out
    try:
        if wp.is_mempool_enabled(dev):
            out["peak_gpu_mem_bytes"] = int(wp.get_mempool_used_mem_high(dev))
            out["gpu_mem_current_bytes"] = int(wp.get_mempool_used_mem_current(dev))
    except Exception:
        pass
    rows = _nvidia_smi(["--query-compute-apps=pid,used_memory", "--format=csv,noheader,nounits"])
    for row in rows or []:
        f = [x.strip() for x in row.split(",")]
        if len(f) == 2 and f[0] == str(os.getpid()):
            try:
                out["gpu_process_mem_mib"] = float(f[1])
            except ValueError:
                pass
    return out


def variant_overrides(spec: str) -> list[str]:
    """``scheme[:operator[:preset]]`` (e.g. ``semi_implicit:assembled:optimal``) -> scene overrides; an
    empty scheme keeps the scene's."""
    parts = spec.split(":")
    ov = [f"solver.scheme={parts[0]}"] if parts[0] else []
    if len(parts) > 1 and parts[1]:
        ov.append(f"solver.linear.operator={parts[1]}")
    if len(parts) > 2 and parts[2]:
        ov.append(f"solver.linear.preset={parts[2]}")
    return ov


def _holder(sim):
    st = getattr(sim, "stepper", None)
    return st if st is not None and hasattr(st, "solvers") else sim


def active_solver(sim):
    h = _holder(sim)
    return h.solvers[h.scheme]


def particle_counts(sim) -> dict:
    """Particles of the model and, from the stepping solver's wet mask, the boundary that does neighbour
    work now (all of it when solver.skip_dry_boundary is off)."""
    import numpy as np

    m = sim.model
    solver = active_solver(sim)
    n_body = int(getattr(m, "n_body_particles", 0))
    wet = getattr(solver, "wet", None)
    skip = bool(getattr(solver, "skip_dry", False))
    n_wet = int(np.count_nonzero(wet.numpy()[m.n_fluid:])) if wet is not None else m.n - m.n_fluid
    return dict(particles=m.n, fluid_particles=m.n_fluid, boundary_particles=m.n - m.n_fluid,
                body_particles=n_body, active_fluid=int(np.count_nonzero(sim.state.active.numpy()[:m.n_fluid])),
                skip_dry_boundary=skip, wet_boundary=n_wet)


def run_variant(scene_path, overrides, device, steps=200, sim_time=0.0, warmup=5, chunk=50, max_wall=540.0) -> dict:
    """Build the scene with ``overrides``, warm up (JIT, CUDA graph capture), then time ``steps`` steps
    (or, with steps = 0, at least ``sim_time`` simulated seconds) in chunks of ``chunk`` steps with a
    device sync only at chunk ends; stops early past ``max_wall`` timed seconds. Host reads (time,
    health, wet mask) happen outside the timed chunks."""
    import warp as wp

    from lavastruct.model import kinetic_energy
    from lavastruct.scene import load_scene
    from lavastruct.simulation import Simulation

    if not steps and not sim_time:
        raise ValueError("give steps > 0 or sim_time > 0")
    scene = load_scene(scene_path, list(overrides))
    t_build = time.perf_counter()
    sim = Simulation(scene, device)
    build_s = time.perf_counter() - t_build
    t0 = time.perf_counter()
    done = 0
    while done < warmup:  # in chunks, as a run advances, so that the re-sorts due in the warm-up happen
        k = min(chunk, warmup - done)
        sim.advance(k)
        done += k
    reorder = getattr(getattr(sim, "stepper", None), "reorder", None)
    if warmup and reorder is not None and reorder.enabled:
        # one sort before the timed window: its kernels are compiled and the window starts in sorted order
        # (solver.resort_every; the window's own sorts are timed)
        steps_now = sim.stepper.total_steps()
        reorder.sort(sim.state.x, steps_now)
    coarse = getattr(getattr(sim, "stepper", None), "coarse", None)
    if warmup and coarse is not None:
        coarse.settle()  # a two-level refresh of the warm-up in flight (coarse_lag) is live in the timed window
    wp.synchronize_device(device)
    warm_s = time.perf_counter() - t0
    time0 = sim.time()
    lin0 = sim.linear_stats()
    counts0 = particle_counts(sim)
    wet_samples = []
    wall, n, chunks = 0.0, 0, 0
    stopped_by = "steps" if steps else "sim_time"
    while True:
        k = min(chunk, steps - n) if steps else chunk
        c = time.perf_counter()
        sim.advance(k)
        wp.synchronize_device(device)
        wall += time.perf_counter() - c
        n += k
        chunks += 1
        if hasattr(sim, "check_health"):
            sim.check_health()
        wet_samples.append(particle_counts(sim)["wet_boundary"])
        if steps and n >= steps:
            break
        if not steps and sim.time() - time0 >= sim_time:
            break
        if wall > max_wall:
            stopped_by = "max_wall"
            break
    simulated = sim.time() - time0
    lin = sim.linear_stats()
    counts = particle_counts(sim)
    nb = max(counts["boundary_particles"], 1)
    m = sim.model
    out = dict(scheme=scene.solver.scheme, dp=scene.solver.dp, **{k: counts[k] for k in (
                   "particles", "fluid_particles", "boundary_particles", "body_particles", "skip_dry_boundary")},
               active_fluid=counts["active_fluid"], wet_boundary_start=counts0["wet_boundary"],
               wet_boundary_end=counts["wet_boundary"], wet_boundary_mean=sum(wet_samples) / len(wet_samples),
               wet_boundary_share=sum(wet_samples) / len(wet_samples) / nb,
               steps=n, chunks=chunks, chunk=chunk, stopped_by=stopped_by, simulated_s=simulated,
               mean_dt_s=simulated / n, wall_s=wall, ms_per_step=1e3 * wall / n,
               mipps=m.n * n / wall / 1e6, mipps_fluid=m.n_fluid * n / wall / 1e6,
               sim_s_per_wall_s=simulated / wall, wall_s_per_sim_s=wall / simulated if simulated > 0 else None,
               build_s=build_s, warmup_s=warm_s, warmup_steps=warmup, c0=m.c0,
               dt_limits=dict(zip(("dt", "acceleration", "sound", "viscous", "thermal"),
                                  map(float, sim.work.dt_log.numpy()))),
               kinetic_energy_J=kinetic_energy(m, sim.state))
    # threads of the CPU row launches (solve/threads.py; 1 on CUDA and in trees before them)
    launchers = [getattr(s, "rows", None) for s in getattr(sim, "solvers", {}).values()]
    out["cpu_threads"] = max((r.parts for r in launchers if r is not None), default=1)
    if reorder is not None:  # the fluid's re-sorts (solve/reorder.py; absent in trees before them)
        out.update(resort_every=reorder.every, resorts=reorder.sorts)
    if lin:
        solves = lin["solves"] - lin0.get("solves", 0)
        its = lin["iterations"] - lin0.get("iterations", 0)
        out.update(cg_solves=solves, cg_iterations_per_step=its / n, cg_iterations_per_solve=its / max(solves, 1),
                   cg_max_iterations=lin["max_iterations"], cg_not_converged=lin["not_converged"],
                   cg_tolerance=lin["tolerance"], cg_method=lin.get("method"), operator=scene.solver.linear.operator,
                   preset=scene.solver.linear.preset,
                   preconditioner=getattr(scene.solver.linear, "preconditioner", "jacobi"))
    if coarse is not None:  # the two-level preconditioner (solve/coarse.py)
        out.update(coarse_size=coarse.n_coarse, coarse_refreshes=coarse.refreshes, coarse_cell_m=coarse.h_coarse,
                   coarse_every=coarse.every, coarse_lag=coarse.lag,
                   # host time a refresh stopped the run (assembly, transfers, a wait for the inversion), and the
                   # inversions' own (in a worker thread while the device steps on where coarse_lag > 0)
                   coarse_refresh_s_mean=coarse.refresh_seconds / max(coarse.refreshes, 1),
                   coarse_invert_s_mean=coarse.invert_seconds / max(coarse.refreshes, 1))
    out.update(gpu_memory(device))
    return out


def add_ratios(rows: list[dict], base: dict, suffix: str) -> None:
    """Per row: ms/step, wall s per simulated s, MIPPS and iterations per step over the baseline's, and the
    speed-up (baseline wall s per simulated s / the row's). Rows with an error are left alone."""
    def ratio(a, b):
        return a / b if a is not None and b not in (None, 0) else None

    for r in rows:
        if "error" in r or "error" in base:
            continue
        r[f"ms_per_step_ratio_{suffix}"] = ratio(r["ms_per_step"], base["ms_per_step"])
        r[f"wall_per_sim_ratio_{suffix}"] = ratio(r["wall_s_per_sim_s"], base["wall_s_per_sim_s"])
        r[f"speedup_{suffix}"] = ratio(base["wall_s_per_sim_s"], r["wall_s_per_sim_s"])
        r[f"mipps_ratio_{suffix}"] = ratio(r["mipps"], base["mipps"])
        r[f"mean_dt_ratio_{suffix}"] = ratio(r["mean_dt_s"], base["mean_dt_s"])
        if "cg_iterations_per_step" in r and "cg_iterations_per_step" in base:
            r[f"cg_iterations_ratio_{suffix}"] = ratio(r["cg_iterations_per_step"], base["cg_iterations_per_step"])


def write_json(path, doc) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    os.replace(tmp, path)
