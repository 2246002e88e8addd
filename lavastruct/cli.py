"""Command line: ``lavastruct run|validate|report|schema``.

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
    model, state = build(scene, args.device)
    plan = plan_effects(scene)
    s = scene.solver
    from .solve.integrators import ExplicitSolver, make_extensions
    solver = ExplicitSolver(model, state, make_extensions(model, state))  # lava effects set mu and the thermal dt
    solver._begin()
    solver._rates(state.x, state.v, state.rho, state.p, 1, 1)
    solver._choose_dt(1)
    dt_expl = solver.predicted_dt(viscous=True)
    dt_semi = solver.predicted_dt(viscous=False)
    info = dict(scene=str(args.scene), particles=dict(fluid=model.n_fluid, boundary=model.n_boundary, total=model.n),
                dp=model.dp, h=model.h, c0=model.c0, scheme=s.scheme,
                dt_estimate=dict(explicit=dt_expl, semi_implicit=dt_semi),
                steps_estimate=dict(explicit=int(s.t_end / dt_expl) + 1, semi_implicit=int(s.t_end / dt_semi) + 1),
                memory_bytes=estimate_memory(model), effects=plan.names,
                fields=[dict(name=f.name, dtype=f.dtype, unit=f.unit, shape=f.shape) for f in plan.fields],
                kernels=plan.kernels)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"scene       {args.scene}  ({scene.name})")
    print(f"particles   {model.n_fluid} fluid + {model.n_boundary} boundary = {model.n}")
    print(f"resolution  dp = {model.dp:g} m, h = {model.h:g} m, c0 = {model.c0:.4g} m/s")
    print(f"time step   explicit {dt_expl:.3g} s ({info['steps_estimate']['explicit']} steps), "
          f"semi-implicit {dt_semi:.3g} s ({info['steps_estimate']['semi_implicit']} steps) to t_end = {s.t_end:g} s")
    print(f"memory      ~{info['memory_bytes'] / 2**20:.1f} MiB of particle arrays")
    print("effects     " + ", ".join(plan.names))
    print("fields      " + ", ".join(f"{f.name} [{f.unit}]" for f in plan.fields))
    print("kernels     " + ", ".join(plan.kernels))
    return 0


def cmd_run(args) -> int:
    from .scene import load_scene
    from .simulation import Simulation

    scene = load_scene(args.scene, args.set)
    _init_warp(args.device)
    sim = Simulation(scene, args.device)  # may still reject the scene (e.g. an empty region): nothing written yet
    out = Path(args.out) if args.out else Path("runs") / scene.name
    out.mkdir(parents=True, exist_ok=True)
    _setup_logging(out, args.verbose)
    log.info("%s: %d fluid + %d boundary particles, dp = %g m, c0 = %.4g m/s, scheme %s, device %s", scene.name,
             sim.model.n_fluid, sim.model.n_boundary, sim.model.dp, sim.model.c0, scene.solver.scheme, args.device)
    try:
        summary = sim.run(out, progress=None if not args.no_progress else False)
    except BlowUpError as e:
        log.error("%s", e)
        log.error("stopped; the last healthy state is %s", out / "checkpoint.h5")
        return 3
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
                      color_by=args.color_by, progress=False if args.no_progress else None)
    wall = (rep.summary or {}).get("wall")
    if wall and wall.get("peak_resultant"):
        pk = wall["peak_resultant"]
        h = pk["height_of_application"]
        log.info("wall of %d tiles: peak resultant %.4g N (normal %.4g N) at t = %.4g s, applied %s above the base",
                 len(wall["tiles"]), pk["magnitude"], pk["normal"], pk["t"], "n/a" if h is None else f"{h:.4g} m")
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
            q.add_argument("--no-progress", action="store_true", help="plain log lines instead of a progress bar")
            q.add_argument("-v", "--verbose", action="store_true")
        else:
            q.add_argument("--json", action="store_true", help="machine-readable output")
    q = sub.add_parser("report", help="structural load report from a stored run (loads.csv, summary.json, PNGs)")
    q.add_argument("run", help="run directory (or its result.h5)")
    q.add_argument("--out", help="output directory (default: beside the run)")
    q.add_argument("--times", metavar="T1,T2,...", help="output times [s] for the flow view (default: first, peak, last)")
    q.add_argument("--normal", metavar="NX,NY,NZ", help="wall normal (default: the mean direction of the force on the tiles)")
    q.add_argument("--color-by", choices=("force", "pressure"), default="force",
                   help="wall front view: normal force or force / tile area")
    q.add_argument("--no-figures", action="store_true", help="tables only")
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(fn=cmd_report)
    q = sub.add_parser("schema", help="print the scene key reference (markdown)")
    q.set_defaults(fn=cmd_schema)
    args = p.parse_args(argv)
    if args.cmd != "run":
        _setup_logging()
    try:
        return args.fn(args)
    except LavastructError as e:
        print(f"lavastruct: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
