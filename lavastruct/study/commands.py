"""``lavastruct study`` and ``lavastruct sweep``: parse and validate everything, then run the members on dask.

Nothing is written before every member's scene has been validated (bad input: exit 2 naming the key).
"""

from __future__ import annotations

import json
import logging
import math
import sys
from pathlib import Path

from ..errors import LavastructError, SceneError
from . import grid as G
from . import metrics as M
from . import runner as R
from . import tables as T

log = logging.getLogger("lavastruct")
MEMBERS = "members"


def _out_dir(args, scene, suffix: str) -> Path:
    out = Path(args.out) if args.out else Path("runs") / f"{scene.name}-{suffix}"
    p = out
    while not p.exists() and p.parent != p:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise LavastructError(f"--out: {out} is or lies under a file ({p}); expected a directory")
    return out


def _check_same_plan(out: Path, plan: dict):
    """A restart must be the same command: the members (ids and overrides) must match the stored ones."""
    p = out / "plan.json"
    if p.is_file():
        try:
            old = json.loads(p.read_text())
        except ValueError:
            old = None
        if old is not None and (old.get("members") != plan["members"] or old.get("scene") != plan["scene"]):
            raise LavastructError(f"--out: {out} holds a {old.get('command', 'study')} of other members; give the "
                                  f"same command to continue it, or another --out")


def _specs(members, scene_path, base_set, out, metrics_, report):
    return [dict(id=m.id, params=m.params, scene=str(Path(scene_path).resolve()), overrides=base_set + m.overrides,
                 dir=str((out / MEMBERS / m.id).resolve()), metrics=metrics_, report=report) for m in members]


def _plan_record(command, args, members, extra) -> dict:
    return dict(command=command, scene=str(Path(args.scene).resolve()), set=list(args.set),
                members=[dict(id=m.id, params=m.params, overrides=m.overrides) for m in members], **extra)


def _label(params: dict) -> str:
    return " ".join(f"{k.rsplit('.', 1)[-1]}={v:.3g}" if isinstance(v, float) else f"{k.rsplit('.', 1)[-1]}={v}"
                    for k, v in params.items())


def _finest(members, scenes) -> int:
    """Index of the finest / tightest member: smallest dp, then tolerance, then C2, then the last given."""
    def key(i):
        s = scenes[i].solver
        return (s.dp, s.linear.tolerance, s.cfl.C2, -i)
    return min(range(len(members)), key=key)


def _check_workers(args):
    if args.workers < 1:
        raise LavastructError(f"--workers: expected an integer >= 1, got {args.workers}")
    R.check_device(args.device)


def cmd_study(args) -> int:
    from ..scene import load_scene

    R.require_dask()
    _check_workers(args)
    scene = load_scene(args.scene, args.set)
    if args.plan and args.vary:
        raise G.PlanError("--plan and --vary: give one (a [study] table, or --vary KEY=V1,V2,...)")
    plan = G.study_plan(args.plan) if args.plan else dict(vary=G.parse_vary(args.vary), metric=None, reference=None)
    if not plan["vary"]:
        raise G.PlanError("--vary: nothing to vary; give --vary KEY=V1,V2,... (repeatable) or --plan FILE")
    metric = M.check_metric(args.metric or plan["metric"] or M.default_metric(scene))
    kind = M.metric_kind(metric)
    reference = args.reference or plan["reference"] or ("analytic" if kind == "analytic" else "finest")
    if reference not in ("analytic", "finest"):
        raise G.PlanError(f"--reference: expected analytic or finest, got {reference!r}")
    if reference == "analytic" and kind != "analytic":
        raise G.PlanError(f"--reference analytic: metric {metric!r} has no analytic reference; use --reference finest "
                          f"(analytic: {', '.join(k for k, v in M.METRICS.items() if v[0] == 'analytic')})")
    if reference == "finest" and kind == "analytic":
        raise G.PlanError(f"--reference finest: metric {metric!r} is already an error against its analytic "
                          f"solution; use --reference analytic")
    members = G.grid_members(plan["vary"])
    scenes = []
    for m in members:
        try:
            scenes.append(load_scene(args.scene, list(args.set) + m.overrides))
        except SceneError as e:
            raise G.PlanError(f"--vary {' '.join(m.overrides)} (member {m.id}): {e}") from None
        M.check_scene(metric, scenes[-1])
        if kind == "series" and metric[len("probe:"):] not in [pr.name for pr in scenes[-1].probe]:
            raise G.PlanError(f"--metric {metric}: the scene has no [[probe]] named {metric[len('probe:'):]!r}")
    out = _out_dir(args, scene, "study")
    rec = _plan_record("study", args, members, dict(metric=metric, reference=reference))
    _check_same_plan(out, rec)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(rec, indent=1))
    specs = _specs(members, args.scene, list(args.set), out, [metric], M.has_tiles(scene))
    results = R.run_all(specs, args.workers, args.scheduler, args.device, progress=not args.no_progress)
    rows = []
    for m, s in zip(members, scenes):
        r = results[m.id]
        rows.append(dict(id=m.id, **m.params, label=f"{m.id} {_label(m.params)}", status=r["status"],
                         reason=r.get("reason", ""), card=r.get("card"), wall_s=r.get("wall_s"), steps=r.get("steps"),
                         iterations=r.get("iterations"), particles=r.get("particles"), dp=s.solver.dp,
                         value=r.get("values", {}).get(metric, math.nan)))
    ref_id = None
    if reference == "finest":
        i = _finest(members, scenes)
        ref_id = members[i].id
        vref = rows[i]["value"]
        if kind == "series":                   # probe:NAME: the series against the reference member's
            pname = metric[len("probe:"):]
            ref_ok = rows[i]["status"] == "ok"
            t_ref, v_ref = M.probe_series(out / MEMBERS / ref_id, pname) if ref_ok else (None, None)
        for r in rows:
            if kind == "series":
                if ref_ok and r["status"] == "ok":
                    t, v = M.probe_series(out / MEMBERS / r["id"], pname)
                    r["error"] = M.series_error(t, v, t_ref, v_ref)
                else:
                    r["error"] = math.nan
                continue
            ok = r["status"] == "ok" and vref is not None and math.isfinite(vref) and vref != 0
            r["error"] = abs(r["value"] - vref) / abs(vref) if ok else math.nan
    else:
        for r in rows:
            r["error"] = r["value"]
    cand = [r for r in rows if r["status"] == "ok" and r["id"] != ref_id and r["error"] is not None
            and math.isfinite(r["error"]) and r["error"] > 0 and r["wall_s"] and r["wall_s"] > 0]
    for r, flag in zip(cand, T.pareto_flags([(r["error"], r["wall_s"]) for r in cand])):
        r["pareto"] = flag
    for r in rows:
        r.setdefault("pareto", None)
    what = M.METRICS[M.metric_entry(metric)][1]
    notes = [f"metric {metric}: {what}",
             "error: the metric itself (analytic reference)" if reference == "analytic" else
             f"error: |value - value(ref)| / |value(ref)|, reference member {ref_id} (finest dp, then tightest "
             f"tolerance, then smallest C2); it is left out of the Pareto front",
             "wall_s: wall time of the run loop (building the particles excluded; loading, on a cold cache compiling, "
             "the Warp modules included); pareto: no other member has "
             "both a smaller error and a smaller wall time"]
    order = _observed_order(rows)
    if order is not None:
        notes.append(f"observed order of the error in dp (least squares of log error on log dp over the ok members "
                     f"of the finest-to-coarsest dp values): {order:.2f}")
    cols = ["id", *plan["vary"], "status", "card", "wall_s", "steps", "iterations", "particles", "value", "error",
            "pareto", "reason"]
    T.write_csv(rows, cols, out / "study.csv")
    T.write_md(rows, cols, out / "study.md", title=f"Study of {Path(args.scene).name}: {metric}", notes=notes)
    fig_note = T.pareto_png(rows, out / "pareto.png", metric)
    if fig_note:
        notes.append(fig_note)
    T.write_json(dict(scene=str(args.scene), metric=metric, reference=reference, reference_member=ref_id,
                      observed_order=order, notes=notes, rows=rows), out / "study.json")
    for f in ("study.csv", "study.md", "study.json", "pareto.png"):
        if (out / f).exists():
            print(out / f)
    bad = [r for r in rows if r["status"] != "ok"]
    for r in bad:
        log.warning("member %s: %s: %s", r["id"], r["status"], r["reason"])
    return 0


def _observed_order(rows) -> float | None:
    """Slope of log(error) against log(dp) over ok members (only when dp takes >= 2 values)."""
    pts = [(r["dp"], r["error"]) for r in rows if r["status"] == "ok" and r["error"] and r["error"] > 0
           and math.isfinite(r["error"])]
    if len({p[0] for p in pts}) < 2:
        return None
    import numpy as np

    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def cmd_sweep(args) -> int:
    from ..scene import load_scene

    R.require_dask()
    _check_workers(args)
    if args.samples is not None and args.samples < 1:
        raise G.PlanError(f"--samples: expected an integer >= 1, got {args.samples}")
    scene = load_scene(args.scene, args.set)
    if not args.plan:
        raise G.PlanError("--plan: a sweep needs a plan file with a [sweep] table")
    plan = G.sweep_plan(args.plan, args.samples, args.method, args.seed)
    names = plan.metrics or [M.default_metric(scene)]
    for n in names:
        M.check_metric(n, "[sweep].metrics")
    members = G.sweep_members(plan)
    bad = {}
    for m in members:
        try:
            sc = load_scene(args.scene, list(args.set) + m.overrides)
            for n in names:
                M.check_scene(n, sc)
        except SceneError as e:
            if G.key_error(str(e)) or str(e).startswith("--metric"):  # the key or the metric is wrong: exit 2
                raise G.PlanError(f"[sweep.params] (member {m.id}: {' '.join(m.overrides)}): {e}") from None
            bad[m.id] = str(e)
    out = _out_dir(args, scene, "sweep")
    rec = _plan_record("sweep", args, members, dict(metrics=names, method=plan.method, seed=plan.seed,
                                                    samples=plan.samples))
    _check_same_plan(out, rec)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(rec, indent=1))
    specs = _specs(members, args.scene, list(args.set), out, names, M.has_tiles(scene))
    for s in specs:  # bad input: its directory holds only its log, which says why
        if s["id"] in bad:
            d = Path(s["dir"])
            d.mkdir(parents=True, exist_ok=True)
            (d / R.LOG).write_text(f"member {s['id']}: {' '.join(s['overrides'])}\nbad-input: {bad[s['id']]}\n")
    results = R.run_all([s for s in specs if s["id"] not in bad], args.workers, args.scheduler, args.device,
                        progress=not args.no_progress)
    rows = []
    for m in members:
        r = results.get(m.id) or dict(status="bad-input", reason=bad.get(m.id, ""))
        row = dict(id=m.id, **m.params, status=r["status"], reason=r.get("reason", ""), card=r.get("card"),
                   wall_s=r.get("wall_s"), steps=r.get("steps"), particles=r.get("particles"))
        for n in names:
            row[n] = r.get("values", {}).get(n)
        tp = r.get("tile_peaks") or {}
        row["peak_tile_load"] = max(tp.values()) if tp else None
        row["tile_peaks"] = tp
        rows.append(row)
    cols = ["id", *plan.grid, *plan.dists, "status", "card", "wall_s", "steps", "particles", *names, "peak_tile_load",
            "reason"]
    notes = []
    T.write_csv(rows, cols, out / "sweep.csv")
    pq_note = T.write_parquet(rows, cols, out / "sweep.parquet")
    if pq_note:
        notes.append(pq_note)
    T.write_md(rows, cols, out / "sweep.md", title=f"Sweep of {Path(args.scene).name}", notes=notes)
    if M.has_tiles(scene):
        n2 = T.exceedance_png(rows, out / "exceedance.png")
        if n2:
            notes.append(n2)
    T.write_json(dict(scene=str(args.scene), metrics=names, method=plan.method, seed=plan.seed,
                      samples=plan.samples, distributions={k: list(v) for k, v in plan.dists.items()},
                      grid=plan.grid, notes=notes, rows=rows), out / "sweep.json")
    for f in ("sweep.csv", "sweep.parquet", "sweep.md", "sweep.json", "exceedance.png"):
        if (out / f).exists():
            print(out / f)
    for nt in notes:
        print(f"note: {nt}", file=sys.stderr)
    for r in rows:
        if r["status"] != "ok":
            log.warning("member %s: %s: %s", r["id"], r["status"], r["reason"])
    return 0


def add_parsers(sub):
    """Register ``study`` and ``sweep`` on the CLI's subparsers."""
    for name in ("study", "sweep"):
        q = sub.add_parser(name, help="accuracy against wall time over a grid of scene keys (dask)" if name == "study"
                           else "parameter ensemble: grid, Latin hypercube or Monte Carlo (dask)")
        q.add_argument("scene", help="scene file (TOML)")
        if name == "study":
            q.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                           help="values of a scene key (repeatable; the full grid is run)")
            q.add_argument("--plan", help="TOML file with a [study] table instead of --vary")
            q.add_argument("--metric", help=f"one of {', '.join(M.METRICS)} (default: poiseuille_l2 for a Poiseuille "
                                            f"channel, wall_peak with tiles, else front)")
            q.add_argument("--reference", choices=("analytic", "finest"), help="error against the analytic solution "
                           "or against the finest / tightest member")
        else:
            q.add_argument("--plan", required=True, help="TOML file with a [sweep] table")
            q.add_argument("--samples", type=int, help="number of samples of the distributions")
            q.add_argument("--method", choices=G.METHODS, help="lhs (Latin hypercube, default) or mc")
            q.add_argument("--seed", type=int, help="random seed (default 0)")
        q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every member")
        q.add_argument("--out", help=f"output directory (default runs/<scene name>-{name})")
        q.add_argument("--workers", type=int, default=2, help="local CPU worker processes (default 2)")
        q.add_argument("--scheduler", help="address of an existing dask scheduler (e.g. tcp://host:8786)")
        q.add_argument("--device", default="cpu", help="cpu, cuda (one worker per GPU) or cuda:N")
        q.add_argument("--no-progress", action="store_true", help="no progress bar")
        q.set_defaults(fn=cmd_study if name == "study" else cmd_sweep)
