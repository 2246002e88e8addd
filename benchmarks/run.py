"""One scene, several variants, one invocation: ms/step, MIPPS, wall s per simulated s, and ratios to the
first (baseline) variant. JSON is rewritten after every variant, so a cut-off run keeps what it measured.

    python benchmarks/run.py scenarios/dam_break.toml --variant explicit --variant semi_implicit --steps 200
    python benchmarks/run.py scenarios/crucible_incline.toml --device cuda:0 --dp 0.008 --set fluid.0.temperature=1100 \
        --variant explicit --variant semi_implicit --sim-time 0.01 --out "$OUT"
    python benchmarks/run.py scenarios/dam_break.toml --scheme explicit --steps 100 \
        --variant skip= --set solver.skip_dry_boundary=true --variant noskip= --set solver.skip_dry_boundary=false

Variants: ``--variant [LABEL=][SCHEME][:OPERATOR[:PRESET]]`` (e.g. ``semi_implicit:assembled:optimal``; an
empty SCHEME takes --scheme, else the scene's). ``--set KEY=VALUE`` given before the first --variant applies
to every variant; given after a --variant it applies to that variant only (the resolved overrides of each
variant are printed and saved). ``--dp`` sets solver.dp for all. Without --variant: one variant (--scheme).

Timed window: ``--steps N`` steps, or with ``--steps 0`` at least ``--sim-time T`` simulated seconds, after
``--warmup`` steps (JIT compile, CUDA graph capture), in chunks of ``--chunk`` steps with a device sync only
at chunk ends; a variant stops early past ``--max-wall`` timed seconds (stopped_by = "max_wall").

Before/after a change in one invocation: ``--tree DIR`` after a --variant runs that variant with the source
tree DIR (its own benchmarks/run.py and lavastruct package, e.g. ``git worktree add /tmp/before REV``, or
``git archive REV | tar x -C DIR``), so a baseline and the working tree are timed on the same machine in the
same call; the row records the tree and its commit.

Each variant runs in its own Python process (default; ``--no-isolate`` runs them in this one), so the peak
GPU memory (Warp's mempool high-water mark) is the variant's own and a failing variant costs only its row.
Per variant: particles (fluid / boundary / body / active fluid / wet boundary doing neighbour work), steps,
mean dt, Krylov iterations per step, ms/step, MIPPS (particles x steps / wall s / 1e6, GPUSPH's metric),
wall s per simulated s and its inverse, peak GPU memory; per file: card, driver, commit, date, Warp version,
and the metric definitions.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (METRIC_DEFINITIONS, ROOT, add_ratios, commit, init_warp, machine_info,  # noqa: E402
                     run_variant, utc_now, variant_overrides, write_json)

RESULT_TAG = "@@RESULT "


class _Variant(argparse.Action):
    def __call__(self, parser, ns, value, option_string=None):
        label, _, spec = value.partition("=") if "=" in value else ("", "", value)
        ns.variants.append(dict(label=label, spec=spec, set=[]))


class _Tree(argparse.Action):
    def __call__(self, parser, ns, value, option_string=None):
        if not ns.variants:
            parser.error("--tree applies to the --variant before it")
        ns.variants[-1]["tree"] = str(Path(value).resolve())


class _Set(argparse.Action):
    def __call__(self, parser, ns, value, option_string=None):
        (ns.variants[-1]["set"] if ns.variants else ns.global_set).append(value)


def measure(job: dict) -> dict:
    """One variant in this process: init Warp, run, and add the machine's provenance."""
    init_warp(job["device"])
    r = run_variant(job["scene"], job["overrides"], job["device"], job["steps"], job["sim_time"], job["warmup"],
                    job["chunk"], job["max_wall"])
    return dict(result=r, machine=machine_info(job["device"]))


def measure_isolated(job: dict, timeout: float | None, tree: str | None = None) -> dict:
    """One variant in a child process: this tree's run.py, or (``tree``) another source tree's, with that
    tree first on PYTHONPATH."""
    import os

    root = Path(tree) if tree else ROOT
    cmd = [sys.executable, str(root / "benchmarks" / "run.py"), "--child", json.dumps(job)]
    env = dict(os.environ)
    if tree:
        env["PYTHONPATH"] = os.pathsep.join([str(root)] + [q for q in env.get("PYTHONPATH", "").split(os.pathsep)
                                                           if q and Path(q).resolve() != ROOT])
    try:
        p = subprocess.run(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           timeout=timeout, env=env)
    except subprocess.TimeoutExpired as e:
        err = e.stderr.decode(errors="replace") if isinstance(e.stderr, bytes) else (e.stderr or "")
        return dict(error=f"timed out after {timeout} s", stderr_tail=err[-2000:])
    for line in p.stdout.splitlines():
        if line.startswith(RESULT_TAG):
            return json.loads(line[len(RESULT_TAG):])
        print(line)
    sys.stderr.write(p.stderr[-4000:])
    return dict(error=f"child exited with status {p.returncode}", stderr_tail=p.stderr[-2000:])


def _fmt(x, f):
    return "-" if x is None else format(x, f)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", help="scene file (scenarios/*.toml)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dp", type=float, default=None, help="solver.dp for every variant")
    ap.add_argument("--scheme", default=None, help="scheme of the variants that name none (explicit, semi_implicit, "
                                                   "auto)")
    ap.add_argument("--variant", action=_Variant, dest="variants", default=[], metavar="[LABEL=]SCHEME[:OP[:PRESET]]")
    ap.add_argument("--tree", action=_Tree, default=None, metavar="DIR",
                    help="run the --variant before it with the source tree DIR (a baseline commit)")
    ap.add_argument("--set", action=_Set, dest="global_set", default=[], metavar="KEY=VALUE",
                    help="scene override: before the first --variant for all, after one for that variant")
    ap.add_argument("--steps", type=int, default=200, help="timed steps per variant (0: use --sim-time)")
    ap.add_argument("--sim-time", type=float, default=0.0, help="timed simulated seconds per variant (--steps 0)")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=50, help="steps between device syncs in the timed window")
    ap.add_argument("--max-wall", type=float, default=540.0, help="stop a variant's timed window past this [s]")
    ap.add_argument("--timeout", type=float, default=None, help="kill an isolated variant after this many s")
    ap.add_argument("--no-isolate", action="store_true", help="run the variants in this process")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"), help="directory, or a .json file")
    ap.add_argument("--tag", default="")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)

    if a.child is not None:  # one isolated variant: the result on one stdout line
        res = measure(json.loads(a.child))
        print(RESULT_TAG + json.dumps(res), flush=True)
        return res
    if a.scene is None:
        ap.error("the scene file is required")
    if a.steps <= 0 and a.sim_time <= 0:
        ap.error("give --steps N or --steps 0 --sim-time T")
    if a.steps > 0 and a.sim_time > 0:
        print("note: --steps > 0 takes precedence over --sim-time (pass --steps 0 to time a simulated window)")
    variants = a.variants or [dict(label="", spec="", set=[])]
    common = ([f"solver.dp={a.dp!r}"] if a.dp is not None else []) + list(a.global_set)
    jobs, labels = [], []
    for i, v in enumerate(variants):
        spec = v["spec"]
        if a.scheme and not spec.split(":")[0]:
            spec = a.scheme + spec
        ov = common + variant_overrides(spec) + v["set"]
        label = v["label"] or " ".join([spec or "scene"] + v["set"])
        if label in labels:
            label = f"{label} #{i}"
        labels.append(label)
        jobs.append(dict(label=label, spec=spec, variant_overrides=variant_overrides(spec) + v["set"],
                         tree=v.get("tree"), job=dict(
            scene=str(a.scene), overrides=ov, device=a.device, steps=a.steps if a.steps > 0 else 0,
            sim_time=a.sim_time, warmup=a.warmup, chunk=a.chunk, max_wall=a.max_wall)))
    from lavastruct.errors import SceneError
    from lavastruct.scene import load_scene

    bad = []
    if a.no_isolate and any(j["tree"] for j in jobs):
        sys.exit("--tree needs isolated variants (drop --no-isolate)")
    for j in jobs:  # every variant's scene is valid before anything runs
        if j["tree"] and not (Path(j["tree"]) / "benchmarks" / "run.py").is_file():
            sys.exit(f"variant {j['label']!r}: --tree {j['tree']} has no benchmarks/run.py")
        try:
            load_scene(a.scene, j["job"]["overrides"])
        except SceneError as e:
            bad.append(f"variant {j['label']!r}: {e}")
    if bad:
        sys.exit("\n".join(bad))
    out = Path(a.out)
    if out.suffix != ".json":
        out = out / f"run_{Path(a.scene).stem}{('_' + a.tag) if a.tag else ''}.json"
    doc = dict(benchmark="run", scene=str(a.scene), dp=a.dp, global_overrides=common, device=a.device, card=None,
               driver=None, commit=commit(), date=utc_now(), warp=None, machine=None, isolated=not a.no_isolate,
               window=dict(steps=a.steps, sim_time=a.sim_time if a.steps <= 0 else None, warmup=a.warmup,
                           chunk=a.chunk, max_wall_s=a.max_wall),
               baseline=jobs[0]["label"], definitions=METRIC_DEFINITIONS, results=[])
    if a.no_isolate:
        doc["peak_gpu_mem_note"] = "one process: the mempool high-water mark includes the variants run before"
    print(f"{Path(a.scene).name} on {a.device}; global overrides: {common or '-'}")
    for j in jobs:
        print(f"  variant {j['label']!r}: {j['job']['overrides']}")
    for j in jobs:
        if a.no_isolate:
            try:
                res = measure(j["job"])
            except Exception as e:  # a blow-up or a bad override: record it, go on with the next variant
                traceback.print_exc()
                res = dict(error=f"{type(e).__name__}: {e}")
        else:
            res = measure_isolated(j["job"], a.timeout, j["tree"])
        row = dict(variant=j["label"], spec=j["spec"], overrides=j["variant_overrides"],
                   tree=j["tree"], tree_commit=commit(j["tree"]) if j["tree"] else None,
                   **(res["result"] if "result" in res else res))
        if "machine" in res and doc["machine"] is None:
            m = res["machine"]
            doc.update(machine=m, card=m["card"], driver=m["driver"], warp=m["warp"])
        doc["results"].append(row)
        ok = [r for r in doc["results"] if "error" not in r]
        if ok:
            base = doc["results"][0] if "error" not in doc["results"][0] else ok[0]
            doc["baseline"] = base["variant"]
            add_ratios(doc["results"], base, "vs_baseline")
        write_json(out, doc)
        if "error" in row:
            print(f"{row['variant']:40s} FAILED: {row['error']}", flush=True)
            continue
        print(f"{row['variant']:40s} N={row['particles']} ({row['fluid_particles']} fluid, "
              f"{row['boundary_particles']} boundary, {row['wet_boundary_mean']:.0f} wet) steps={row['steps']} "
              f"dt={row['mean_dt_s']:.3g} s ms/step={row['ms_per_step']:.3f} MIPPS={row['mipps']:.3f} "
              f"wall/sim={_fmt(row['wall_s_per_sim_s'], '.4g')}"
              + (f" it/step={row['cg_iterations_per_step']:.1f}" if "cg_iterations_per_step" in row else ""),
              flush=True)
    print(f"\nratios to the baseline {doc['baseline']!r} (card: {doc['card']}, commit {doc['commit']}):")
    print(f"  {'variant':40s} {'ms/step':>9s} {'x base':>7s} {'MIPPS':>9s} {'wall/sim s':>11s} {'speed-up':>9s}"
          f" {'it/step':>8s}")
    for r in doc["results"]:
        if "error" in r:
            print(f"  {r['variant']:40s} failed")
            continue
        print(f"  {r['variant']:40s} {r['ms_per_step']:9.3f} {_fmt(r.get('ms_per_step_ratio_vs_baseline'), '7.3f')} "
              f"{r['mipps']:9.4f} {_fmt(r['wall_s_per_sim_s'], '11.4g')} {_fmt(r.get('speedup_vs_baseline'), '9.3g')}"
              f" {_fmt(r.get('cg_iterations_per_step'), '8.1f')}")
    print(f"saved {out}")
    return doc


if __name__ == "__main__":
    main()
