"""Where a step's time goes: per kernel, launches per step, ms per step and share of the step, plus the
host time that is no kernel's and the host synchronisations per step.

    python benchmarks/profile_step.py scenarios/wall_impact_small.toml --steps 3
    python benchmarks/profile_step.py scenarios/dam_break.toml --set solver.scheme="semi_implicit" \
        --set material.viscosity.nu=1.0 --steps 3
    python benchmarks/profile_step.py scenarios/crucible_incline.toml --device cuda:0 --steps 5 --out "$OUT"

The scene runs with solver.cuda_graph = false (every launch from the host, so each can be attributed):
--warmup steps first (JIT compile, hash-grid sizing), then --steps steps as one chunk (sim.advance(steps),
then one device sync), so a host read the stepper makes once per chunk counts 1/steps per step. Without
graphs, solver.dt_hold = "auto" is off: a coupled step reads dt on the host every step (pass
--set solver.dt_hold=\"on\" to profile the held-dt path of a captured run).

Kernel times. CUDA: Warp's activity timing (wp.timing_begin(wp.TIMING_ALL) / wp.timing_end), the GPU time
of every kernel, builtin kernel (hash grid, scan, sort), memcpy and memset, in a second pass over --steps
more steps (the first pass, without activity timing, gives the step's wall time). CPU: the wall time of
every wp.launch call (synchronous on the CPU; Warp's per-launch argument packing is included; the CPU runs on
one thread unless --set solver.cpu_threads=N is given, as the row launches split over threads re-issue
recorded launches that no wp.launch wrapper sees, and their parts overlap in time: solve/threads.py), of
HashGrid.build, Mesh.refit, wp.copy and array zero_/fill_/assign, in the same pass as the step's wall time.
The row "(host: Python, launch overhead, syncs)" is step wall time minus the summed times above.

Host synchronisations, counted during the timed steps with their call sites: array.numpy() (a device-to-
host copy and wait on CUDA, a view on the CPU: counted on both so the CPU shows what CUDA will do),
wp.synchronize*, and wp.copy to the host from a CUDA array. The Krylov loops' condition reads of an
uncaptured wp.capture_while (one per iteration; a conditional graph node, no host read, when captured)
are counted apart.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (ROOT, commit, init_warp, machine_info, particle_counts, utc_now,  # noqa: E402
                     variant_overrides, write_json)

HOST_ROW = "(host: Python, launch overhead, syncs)"
_HASH = re.compile(r"_[0-9a-f]{8}$")


def _short(key: str) -> str:
    """A closure kernel's key (``factory__locals__kernel``) -> ``kernel``."""
    return key.rsplit("__locals__", 1)[-1].strip("_") or key


def _site(skip_files) -> str:
    """file:line (function) of the first caller outside Warp and this script."""
    f = sys._getframe(2)
    while f is not None:
        fn = f.f_code.co_filename
        if not any(s in fn for s in skip_files):
            p = Path(fn)
            try:
                rel = str(p.resolve().relative_to(ROOT))
            except ValueError:
                parts = p.parts
                rel = "/".join(parts[parts.index("site-packages") + 1:]) if "site-packages" in parts else fn
            return f"{rel}:{f.f_lineno} ({f.f_code.co_name})"
        f = f.f_back
    return "?"


class Instrument:
    """Patches warp's launch / copy / sync entry points while active; counts (and on the CPU times)."""

    def __init__(self, wp, time_cpu: bool):
        self.wp, self.time_cpu = wp, time_cpu
        self.launches = Counter()       # name -> launches
        self.ms = defaultdict(float)    # name -> ms (CPU timing)
        self.module_of = {}             # name -> module
        self.kind_of = {}               # name -> kernel / host op
        self.mangled = {}               # mangled CUDA name -> name
        self.syncs = Counter()          # category -> count
        self.sites = Counter()          # (category, site) -> count
        self.cw_reads = 0               # capture_while condition reads (uncaptured)
        self.cw_loops = 0
        self._depth_time = 0
        self._depth_count = 0
        self._saved = []
        self.enabled = False
        self._skip = (os.sep + "warp" + os.sep, str(Path(__file__).resolve()))

    # -- patching -------------------------------------------------------------------------
    def _patch(self, obj, name, make):
        orig = getattr(obj, name, None)
        if orig is None:
            return
        self._saved.append((obj, name, orig))
        setattr(obj, name, make(orig))

    def install(self):
        wp = self.wp
        import warp._src.context as ctx

        launch = self._wrap_launch(wp.launch)
        for obj in (wp, ctx):
            self._saved.append((obj, "launch", getattr(obj, "launch")))
            setattr(obj, "launch", launch)
        for name in ("synchronize", "synchronize_device", "synchronize_stream", "synchronize_event"):
            self._patch(wp, name, lambda o, n=name: self._wrap_sync(o, f"wp.{n}"))
        self._patch(wp.array, "numpy", lambda o: self._wrap_sync(o, "array.numpy"))
        self._patch(wp, "copy", self._wrap_copy)
        self._patch(wp, "capture_while", self._wrap_cw)
        for obj, name, label in ((wp.HashGrid, "build", "[HashGrid.build]"), (wp.Mesh, "refit", "[Mesh.refit]"),
                                 (wp.array, "zero_", "[array.zero_]"), (wp.array, "fill_", "[array.fill_]"),
                                 (wp.array, "assign", "[array.assign]")):
            self._patch(obj, name, lambda o, lab=label: self._wrap_host_op(o, lab))
        return self

    def uninstall(self):
        for obj, name, orig in reversed(self._saved):
            setattr(obj, name, orig)
        self._saved.clear()

    # -- wrappers -------------------------------------------------------------------------
    def _timed(self, name, orig, args, kwargs):
        if not (self.enabled and self.time_cpu) or self._depth_time:
            return orig(*args, **kwargs)
        self._depth_time += 1
        t = time.perf_counter()
        try:
            return orig(*args, **kwargs)
        finally:
            self.ms[name] += 1e3 * (time.perf_counter() - t)
            self._depth_time -= 1

    def _wrap_launch(self, orig):
        def launch(kernel, *args, **kwargs):
            if not self.enabled or kwargs.get("record_cmd") or self._depth_time:
                return orig(kernel, *args, **kwargs)
            name = _short(getattr(kernel, "key", str(kernel)))
            self.launches[name] += 1
            self.kind_of[name] = "kernel"
            out = self._timed(name, orig, (kernel, *args), kwargs)
            if name not in self.module_of:
                self.module_of[name] = getattr(getattr(kernel, "func", None), "__module__", None) or \
                    getattr(getattr(kernel, "module", None), "name", "")
                try:
                    self.mangled[kernel.get_mangled_name()] = name
                except Exception:
                    pass
            return out
        return launch

    def _wrap_host_op(self, orig, label):
        def op(*args, **kwargs):
            if self.enabled and not self._depth_time:
                self.launches[label] += 1
                self.kind_of[label] = "host op"
                self.module_of[label] = "warp"
            return self._timed(label, orig, args, kwargs)
        return op

    def _count(self, category):
        self.syncs[category] += 1
        self.sites[(category, _site(self._skip))] += 1

    def _wrap_sync(self, orig, category):
        def sync(*args, **kwargs):
            if self.enabled and not self._depth_count:
                self._count(category)
            self._depth_count += 1
            try:
                return orig(*args, **kwargs)
            finally:
                self._depth_count -= 1
        return sync

    def _wrap_copy(self, orig):
        host_op = self._wrap_host_op(orig, "[wp.copy]")

        def copy(dest, src, *args, **kwargs):
            if self.enabled and not self._depth_count:
                try:
                    if dest.device.is_cpu and src.device.is_cuda:
                        self._count("wp.copy device-to-host")
                except AttributeError:
                    pass
            self._depth_count += 1
            try:
                return host_op(dest, src, *args, **kwargs)
            finally:
                self._depth_count -= 1
        return copy

    def _wrap_cw(self, orig):
        def capture_while(condition, while_body, *args, **kwargs):
            dev = getattr(condition, "device", None)
            if not self.enabled or dev is None or getattr(dev, "is_capturing", False) or not callable(while_body):
                return orig(condition, while_body, *args, **kwargs)
            self.cw_loops += 1
            self.cw_reads += 1  # the read that ends the loop

            def body(**kw):
                self.cw_reads += 1
                saved, self._depth_count = self._depth_count, 0
                try:
                    return while_body(**kw)
                finally:
                    self._depth_count = saved
            self._depth_count += 1  # the loop's own condition copy / stream sync: counted as cw reads
            try:
                return orig(condition, body, *args, **kwargs)
            finally:
                self._depth_count -= 1
        return capture_while

    def display(self, cuda_name: str) -> str:
        """Warp activity name -> the launch wrapper's name (kernel key) where known."""
        n = cuda_name
        for p in ("forward kernel ", "backward kernel "):
            if n.startswith(p):
                raw = n[len(p):]
                return self.mangled.get(raw, _short(_HASH.sub("", raw)))
        return n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override")
    ap.add_argument("--dp", type=float, default=None, help="solver.dp")
    ap.add_argument("--scheme", default=None, help="solver.scheme[:operator[:preset]]")
    ap.add_argument("--steps", type=int, default=3, help="profiled steps")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"), help="directory, or a .json file")
    ap.add_argument("--tag", default="")
    a = ap.parse_args(argv)
    if not any(o.startswith("solver.cpu_threads") for o in a.set):
        a.set.append("solver.cpu_threads=1")  # per-kernel CPU times are those of one thread (module docstring)

    dev = init_warp(a.device)
    import warp as wp

    from lavastruct.scene import load_scene
    from lavastruct.simulation import Simulation

    ov = ([f"solver.dp={a.dp!r}"] if a.dp is not None else []) + (variant_overrides(a.scheme) if a.scheme else []) \
        + list(a.set) + ["solver.cuda_graph=false"]
    scene = load_scene(a.scene, ov)
    sim = Simulation(scene, a.device)
    sync = wp.synchronize_device
    sim.advance(a.warmup)
    sync(a.device)
    lin0 = sim.linear_stats()
    inst = Instrument(wp, time_cpu=not dev.is_cuda).install()
    try:
        inst.enabled = True
        t = time.perf_counter()
        sim.advance(a.steps)  # one chunk, as between two syncs of a run
        sync(a.device)
        wall = time.perf_counter() - t
        inst.enabled = False
        lin = sim.linear_stats()
        cuda_rows = None
        if dev.is_cuda:  # second pass: GPU time of every activity
            wp.timing_begin(cuda_filter=wp.TIMING_ALL)
            t = time.perf_counter()
            sim.advance(a.steps)
            sync(a.device)
            timed_wall = time.perf_counter() - t
            cuda_rows = wp.timing_end()
    finally:
        inst.uninstall()
    n = a.steps
    wall_ms = 1e3 * wall / n
    rows = []
    if cuda_rows is None:
        method = "cpu: wall time of each wp.launch / host op (synchronous on the CPU)"
        for name, cnt in inst.launches.items():
            rows.append(dict(name=name, module=inst.module_of.get(name, ""), kind=inst.kind_of.get(name, ""),
                             launches_per_step=cnt / n, ms_per_step=inst.ms[name] / n))
    else:
        method = "cuda: wp.timing_begin(TIMING_ALL) GPU activity times, second pass"
        kinds = {wp.TIMING_KERNEL: "kernel", wp.TIMING_KERNEL_BUILTIN: "builtin kernel",
                 wp.TIMING_MEMCPY: "memcpy", wp.TIMING_MEMSET: "memset", wp.TIMING_GRAPH: "graph"}
        agg = defaultdict(lambda: [0, 0.0, ""])
        for r in cuda_rows:
            name = inst.display(r.name)
            agg[name][0] += 1
            agg[name][1] += r.elapsed
            agg[name][2] = kinds.get(r.filter, str(r.filter))
        for name, (cnt, ms, kind) in agg.items():
            rows.append(dict(name=name, module=inst.module_of.get(name, ""), kind=kind, launches_per_step=cnt / n,
                             ms_per_step=ms / n))
    device_ms = sum(r["ms_per_step"] for r in rows)
    rows.sort(key=lambda r: -r["ms_per_step"])
    rows.append(dict(name=HOST_ROW, module="", kind="host", launches_per_step=None,
                     ms_per_step=max(wall_ms - device_ms, 0.0)))
    for r in rows:
        r["share"] = r["ms_per_step"] / wall_ms if wall_ms > 0 else None
        r["ms_per_launch"] = r["ms_per_step"] / r["launches_per_step"] if r["launches_per_step"] else None
    kernel_launches = sum(c for k, c in inst.launches.items() if inst.kind_of.get(k) == "kernel") / n
    syncs = {k: v / n for k, v in sorted(inst.syncs.items())}
    sites = sorted(((c, s, v / n) for (c, s), v in inst.sites.items()), key=lambda x: -x[2])
    counts = particle_counts(sim)
    info = machine_info(a.device)
    doc = dict(benchmark="profile_step", scene=a.scene, overrides=ov, device=a.device, card=info["card"],
               driver=info["driver"], commit=commit(), date=utc_now(), warp=wp.__version__, machine=info,
               scheme=scene.solver.scheme, dp=scene.solver.dp, **counts, warmup_steps=a.warmup, steps=n,
               method=method, wall_ms_per_step=wall_ms,
               timed_pass_wall_ms_per_step=1e3 * timed_wall / n if cuda_rows is not None else None,
               device_ms_per_step=device_ms, kernel_launches_per_step=kernel_launches,
               host_syncs_per_step=sum(syncs.values()), host_syncs_by_kind_per_step=syncs,
               host_sync_sites_per_step=[dict(kind=c, site=s, per_step=v) for c, s, v in sites],
               capture_while_loops_per_step=inst.cw_loops / n, capture_while_condition_reads_per_step=inst.cw_reads / n,
               rows=rows,
               definitions=dict(
                   ms_per_step="summed time of the row's launches / profiled steps (" + method + ")",
                   share="ms_per_step / wall_ms_per_step (the host row: the rest of the step's wall time)",
                   wall_ms_per_step="wall time of sim.advance(steps) + one device sync, uncaptured, / steps",
                   host_syncs_per_step="array.numpy + wp.synchronize* + device-to-host wp.copy calls per step "
                                       "(capture_while condition reads excluded)"))
    if lin0 or lin:
        doc["cg_iterations_per_step"] = (lin["iterations"] - lin0.get("iterations", 0)) / n
        doc["cg_solves_per_step"] = (lin["solves"] - lin0.get("solves", 0)) / n
    out = Path(a.out)
    if out.suffix != ".json":
        out = out / f"profile_{Path(a.scene).stem}{('_' + a.tag) if a.tag else ''}.json"
    write_json(out, doc)

    print(f"{Path(a.scene).name} on {info['card']}: {counts['particles']} particles "
          f"({counts['fluid_particles']} fluid, {counts['boundary_particles']} boundary, "
          f"{counts['wet_boundary']} wet), {scene.solver.scheme}, dp {scene.solver.dp:g}, "
          f"{n} steps uncaptured after {a.warmup}")
    print(f"step wall {wall_ms:.3f} ms; kernels and ops {device_ms:.3f} ms; {kernel_launches:.1f} kernel launches "
          f"per step" + (f"; {doc['cg_iterations_per_step']:.1f} Krylov iterations per step" if "cg_iterations_per_step"
                         in doc else ""))
    print(f"  {'name':44s} {'launches':>9s} {'ms/step':>10s} {'share':>7s} {'us/launch':>10s}  module")
    for r in rows:
        lps = "" if r["launches_per_step"] is None else f"{r['launches_per_step']:.1f}"
        upl = "" if r["ms_per_launch"] is None else f"{1e3 * r['ms_per_launch']:.1f}"
        print(f"  {r['name'][:44]:44s} {lps:>9s} {r['ms_per_step']:10.3f} {100 * r['share']:6.1f}% {upl:>10s}  "
              f"{r['module']}")
    print(f"host syncs per step: {doc['host_syncs_per_step']:g} {syncs or ''}; capture_while condition reads per "
          f"step: {doc['capture_while_condition_reads_per_step']:g} ({doc['capture_while_loops_per_step']:g} loops)")
    for c, s, v in sites:
        print(f"  {v:6.2f}/step  {c:24s} {s}")
    print(f"saved {out}")
    return doc


if __name__ == "__main__":
    main()
