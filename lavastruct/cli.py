"""Command line: ``lavastruct run|validate|report|schema|study|sweep``.

Every user mistake (bad scene, missing file, bad override) prints one message naming the
key or file and what was expected, exits with code 2, and writes nothing.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from .errors import BlowUpError, LavastructError

log = logging.getLogger("lavastruct")


def _setup_logging(out_dir: Path | None = None, verbose: bool = False):
    root = logging.getLogger("lavastruct")
    root.setLevel(logging.DEBUG if verbose else logging.INFO)
    root.handlers.clear()
    h = logging.StreamHandler(sys.stderr)
    h.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%H:%M:%S"))
    root.addHandler(h)
    if out_dir is not None:
        fh = logging.FileHandler(out_dir / "run.log")
        fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        root.addHandler(fh)


def _init_warp(device: str):
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    wp.init()
    try:
        wp.get_device(device)
    except Exception:
        raise LavastructError(f"--device: {device!r} is not available (have: "
                              f"{', '.join(str(d) for d in wp.get_devices())})")


def cmd_validate(args) -> int:
    from .effects import plan_effects
    from .model import build, estimate_memory
    from .scene import load_scene

    scene = load_scene(args.scene, args.set)
    _init_warp(args.device)
    model, state, work = build(scene, args.device)  # refuses a scene whose memory estimate does not fit (exit 2)
    mem = estimate_memory(model)
    plan = plan_effects(scene)
    s = scene.solver
    from .solve.integrators import ExplicitSolver, make_extensions
    solver = ExplicitSolver(model, work, make_extensions(model, state, work))  # lava effects: mu, the thermal dt
    dt_expl, dt_semi = solver.estimate_dt(state)
    info = dict(scene=str(args.scene), particles=dict(fluid=model.n_fluid, boundary=model.n_boundary, total=model.n),
                dp=model.dp, h=model.h, c0=model.c0, scheme=s.scheme,
                dt_estimate=dict(explicit=dt_expl, semi_implicit=dt_semi),
                steps_estimate=dict(explicit=int(s.t_end / dt_expl) + 1, semi_implicit=int(s.t_end / dt_semi) + 1),
                memory_bytes=mem["device"], memory=mem, effects=plan.names,
                fields=[dict(name=f.name, dtype=f.dtype, unit=f.unit, shape=f.shape, advanced=f.advanced)
                        for f in plan.fields],
                kernels=plan.kernels)
    if args.json:
        print(json.dumps(_finite(info), indent=2, allow_nan=False))  # strict JSON: a non-finite value is null
        return 0
    print(f"scene       {args.scene}  ({scene.name})")
    print(f"particles   {model.n_fluid} fluid + {model.n_boundary} boundary = {model.n}")
    print(f"resolution  dp = {model.dp:g} m, h = {model.h:g} m, c0 = {model.c0:.4g} m/s")
    print(f"time step   explicit {dt_expl:.3g} s ({info['steps_estimate']['explicit']} steps), "
          f"semi-implicit {dt_semi:.3g} s ({info['steps_estimate']['semi_implicit']} steps) to t_end = {s.t_end:g} s")
    print(f"memory      ~{mem['device'] / 2**20:.1f} MiB on {args.device} ({mem['device_arrays'] / 2**20:.1f} MiB of "
          f"arrays, {mem['device_grid'] / 2**20:.1f} MiB of hash grids), host peak while building "
          f"~{mem['host'] / 2**20:.1f} MiB ({mem['lattice_points']} lattice points)")
    print("effects     " + ", ".join(plan.names))
    print("fields      " + ", ".join(f"{f.name} [{f.unit}]" for f in plan.fields))
    print("state       " + ", ".join(f.name for f in plan.fields if f.advanced)
          + "  (per State; a run double-buffers two, the rest is allocated once)")
    print("kernels     " + ", ".join(plan.kernels))
    return 0


#: what a run writes in its directory (an existing one is refused unless --resume or --overwrite)
RUN_FILES = ("result.h5", "result.xdmf", "checkpoint.h5", "checkpoint.h5.tmp", "scene.resolved.json", "run.log",
             "FAILED.txt", "result.xdmf.tmp")


def check_out_dir(out: Path, resume: bool = False, overwrite: bool = False) -> list[Path]:
    """Refuse an output directory the run cannot use, before anything is built or written: a file,
    a path under a file, a place that cannot be written, an existing run (unless ``resume`` or
    ``overwrite``). Returns the files ``overwrite`` will remove."""
    if resume and overwrite:
        raise LavastructError("--resume and --overwrite: give one (continue the run in --out, or replace it)")
    if out.exists() and not out.is_dir():
        raise LavastructError(f"--out: {out} exists and is not a directory; expected a run directory")
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise LavastructError(f"--out: {out} lies under {probe}, which is a file, not a directory")
    try:  # can a directory be created there? (a temporary one, removed at once)
        import tempfile

        Path(tempfile.mkdtemp(prefix=".lavastruct-", dir=probe)).rmdir()
    except OSError as e:
        raise LavastructError(f"--out: cannot write to {probe} ({e.strerror or e}); expected a writable place "
                              f"for {out}") from None
    present = [out / f for f in RUN_FILES if (out / f).exists() or (out / f).is_symlink()]
    if resume:
        for name in ("checkpoint.h5", "result.h5"):
            if not (out / name).is_file():
                why = "is not a file" if (out / name).exists() else "not found"
                raise LavastructError(f"--resume: {out / name} {why}; expected the directory of a run started with "
                                      f"output.checkpoint = true")
        return []
    dirs = [p for p in present if p.is_dir() and not p.is_symlink()]
    if dirs:
        raise LavastructError(f"--out: {dirs[0]} is a directory where the run writes a file; remove it or choose "
                              f"another --out")
    if present and not overwrite:
        raise LavastructError(f"--out: {out} already holds a run ({', '.join(p.name for p in present)}); pass "
                              f"--resume to continue it from checkpoint.h5 or --overwrite to replace it")
    return present


def default_out(scene) -> Path:
    """runs/<scene name>; the loader rejects names with separators, so it stays inside runs/."""
    base = Path("runs").resolve()
    out = (base / scene.name).resolve()
    if out.parent != base:
        raise LavastructError(f"name: {scene.name!r} would write outside runs/ ({out}); give --out or a plain name")
    return Path("runs") / scene.name


def _finite(x):
    """Replace non-finite floats by None (JSON has no NaN or inf)."""
    import math

    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def cmd_run(args) -> int:
    import signal

    from .scene import load_scene
    from .simulation import Simulation

    scene = load_scene(args.scene, args.set)
    out = Path(args.out) if args.out else default_out(scene)
    stale = check_out_dir(out, args.resume, args.overwrite)  # before building: nothing is written on a refusal
    _init_warp(args.device)
    sim = Simulation(scene, args.device)  # may still reject the scene (e.g. an empty region): nothing written yet
    if args.resume:
        run = sim.restore(out / "checkpoint.h5")  # a checkpoint of another scene is refused here (exit 2)
        stale = [out / "FAILED.txt"] if (out / "FAILED.txt").is_file() else []  # the resumed run decides anew
    for p in stale:  # --overwrite: the previous run's files go, so nothing of it is presented as this run's
        p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    _setup_logging(out, args.verbose)
    log.info("%s: %d fluid + %d boundary particles, dp = %g m, c0 = %.4g m/s, scheme %s, device %s", scene.name,
             sim.model.n_fluid, sim.model.n_boundary, sim.model.dp, sim.model.c0, scene.solver.scheme, args.device)
    if args.resume:
        log.info("resuming from %s at t = %.6g s, step %d", out / "checkpoint.h5", run["t"], sim.steps())

    def stop(signum, frame):
        if sim.stop_signal is not None:  # a second signal: stop now, without a final checkpoint
            raise KeyboardInterrupt
        sim.stop_signal = signum
        log.warning("signal %d: stopping at the next sync (checkpoint, status 'interrupted')", signum)

    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary = sim.run(out, progress=None if not args.no_progress else False, resume=args.resume)
    except BlowUpError as e:
        log.error("%s", e)
        log.error("stopped. %s", sim.checkpoint_note())
        return 3
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    if summary.status == "interrupted":
        log.warning("%s; %d steps, %d frames -> %s. %s", summary.message, summary.steps, summary.frames,
                    out / "result.h5", sim.checkpoint_note())
        return 128 + int(sim.stop_signal)
    log.info("done: t = %.5g s in %d steps, %.1f s wall (%.2f ms/step), %d frames -> %s", summary.t, summary.steps,
             summary.wall_s, summary.ms_per_step, summary.frames, out / "result.h5")
    if summary.linear:
        ls = summary.linear
        log.info("linear solves: %d, mean %.1f iterations, max %d, not converged %d", ls["solves"],
                 ls["mean_iterations"], ls["max_iterations"], ls["not_converged"])
    return 0


def cmd_report(args) -> int:
    from .report import make_report

    normal = None
    if args.normal:
        try:
            normal = [float(v) for v in args.normal.split(",")]
            assert len(normal) == 3
        except (ValueError, AssertionError):
            raise LavastructError(f"--normal: expected three numbers nx,ny,nz, got {args.normal!r}") from None
    times = None
    if args.times:
        try:
            times = [float(v) for v in args.times.split(",")]
        except ValueError:
            raise LavastructError(f"--times: expected numbers t1,t2,... [s], got {args.times!r}") from None
    rep = make_report(args.run, out=args.out, times=times, normal=normal, figures=not args.no_figures,
                      color_by=args.color_by, progress=False if args.no_progress else None,
                      **({} if args.filter_ms is None else {"filter_ms": args.filter_ms}))
    st = rep.run_status or {}
    if st.get("status", "ok") != "ok":  # issue 14: an unfinished run is flagged (also in summary.json run_status)
        log.warning("run status %r%s: the series stop early%s", st["status"],
                    "" if st.get("t") is None else f" at t = {st['t']:.6g} s", f" ({st['message']})" if st.get(
                        "message") else "")
    wall = (rep.summary or {}).get("wall")
    if wall and wall.get("peak_resultant"):
        pk = wall["peak_resultant"]
        h = pk["height_of_application"]
        log.info("wall of %d tiles: peak resultant %.4g N (normal %.4g N) at t = %.4g s, applied %s above the base",
                 len(wall["tiles"]), pk["magnitude"], pk["normal"], pk["t"], "n/a" if h is None else f"{h:.4g} m")
        fp = wall.get("filtered_peak")
        if fp:
            log.info("filtered (W = %.4g ms) peak normal force %.4g N at t = %.4g s (quasi-static design load)",
                     rep.summary["filter"]["width_ms"], fp["normal"], fp["t"])
        moved = {k: v for k, v in wall["moved"].items() if v}
        log.info("tiles moved: %s", ", ".join(f"{k}: {' '.join(v)}" for k, v in moved.items()) if moved else "none")
    if rep.figures_skipped:
        log.warning("figures skipped: %s", rep.figures_skipped)
    for f in rep.files:
        print(f)
    return 0


def cmd_schema(args) -> int:
    from .scene.loader import schema_rows

    print("| key | type | unit | default | meaning |\n|---|---|---|---|---|")
    for key, tp, unit, default, doc in schema_rows():
        print(f"| `{key}` | {tp} | {unit} | {default} | {doc} |")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="lavastruct", description="WCSPH lava on structures (Warp + Newton)")
    sub = p.add_subparsers(dest="cmd", required=True)
    for name, fn, help_ in (("run", cmd_run, "run a scene"), ("validate", cmd_validate, "check a scene, run nothing")):
        q = sub.add_parser(name, help=help_)
        q.add_argument("scene", help="scene file (TOML)")
        q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene key, e.g. --set solver.dp=0.01 (repeatable)")
        q.add_argument("--device", default="cpu", help="cpu or cuda:N")
        q.set_defaults(fn=fn)
        if name == "run":
            q.add_argument("--out", help="output directory (default runs/<scene name>)")
            g = q.add_mutually_exclusive_group()
            g.add_argument("--resume", action="store_true",
                           help="continue the run in --out from its checkpoint.h5 (same scene and --set options)")
            g.add_argument("--overwrite", action="store_true", help="replace the run already in --out")
            q.add_argument("--no-progress", action="store_true", help="plain log lines instead of a progress bar")
            q.add_argument("-v", "--verbose", action="store_true")
        else:
            q.add_argument("--json", action="store_true", help="machine-readable output")
    q = sub.add_parser("report", help="structural load report from a stored run (loads.csv, summary.json, PNGs)")
    q.add_argument("run", help="run directory (or its result.h5)")
    q.add_argument("--out", help="output directory (default: beside the run)")
    q.add_argument("--times", metavar="T1,T2,...",
                   help="output times [s] for the flow view (default: first, peak, last)")
    q.add_argument("--normal", metavar="NX,NY,NZ",
                   help="wall normal (default: from the wetted tile faces, see README 'Load report')")
    q.add_argument("--filter-ms", type=float, default=None, metavar="W",
                   help="width [ms] of the centred moving average of the loads: filtered peak, impact (default 10)")
    q.add_argument("--color-by", choices=("force", "pressure"), default="force",
                   help="wall front view: normal force or force / tile area")
    q.add_argument("--no-figures", action="store_true", help="tables only")
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(fn=cmd_report)
    q = sub.add_parser("schema", help="print the scene key reference (markdown)")
    q.set_defaults(fn=cmd_schema)
    from .study.commands import add_parsers  # study, sweep (dask.distributed, imported only when they run)

    add_parsers(sub)
    args = p.parse_args(argv)
    if args.cmd != "run":
        _setup_logging()
    try:
        return args.fn(args)
    except LavastructError as e:
        print(f"lavastruct: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C outside a run's loop (loading, building, compiling): nothing to save
        print("lavastruct: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
