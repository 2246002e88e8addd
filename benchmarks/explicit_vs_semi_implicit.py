"""Explicit vs semi-implicit on the same scene, in one invocation (the source's performance test).

For each variant: build, warm up (JIT compile, CUDA graph capture), then time ``--steps``
steps (or ``--sim-time`` seconds) with a device sync only at the end of each timed chunk.
Prints a table and saves JSON with particles, steps, mean dt, CG iterations per step, wall
time, ms/step, MIPPS, simulated seconds per wall second, wall seconds per simulated second, the
card, the commit, and ratios against the explicit run. The general form (any variants, per-variant
overrides, baseline = first variant) is benchmarks/run.py; both use benchmarks/_common.py.

    python benchmarks/explicit_vs_semi_implicit.py scenarios/crucible_incline.toml --device cuda:0
    python benchmarks/explicit_vs_semi_implicit.py scenarios/poiseuille.toml --steps 50 \
        --set solver.dp=... --variants explicit semi_implicit semi_implicit:matrix_free
A variant is ``scheme[:operator][:preset]``, e.g. ``semi_implicit:assembled:optimal``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (METRIC_DEFINITIONS, ROOT, add_ratios, commit, init_warp, machine_info,  # noqa: E402
                     run_variant, utc_now, variant_overrides, write_json)

__all__ = ["commit", "run_variant", "main"]  # commit: imported from here by the other benchmarks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--steps", type=int, default=200, help="timed steps per variant (0: use --sim-time)")
    ap.add_argument("--sim-time", type=float, default=0.0, help="timed simulated seconds per variant")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--variants", nargs="+", default=["explicit", "semi_implicit"])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--tag", default="")
    args = ap.parse_args(argv)

    import warp as wp

    init_warp(args.device)
    info = machine_info(args.device)
    results = []
    for v in args.variants:
        r = dict(variant=v, **run_variant(args.scene, list(args.set) + variant_overrides(v), args.device,
                                          args.steps, args.sim_time, args.warmup))
        results.append(r)
        print(f"{v:36s} N={r['particles']:8d} steps={r['steps']:6d} dt={r['mean_dt_s']:.3g}s "
              f"ms/step={r['ms_per_step']:8.3f} wall s per sim s={r['wall_s_per_sim_s']:.4g}"
              + (f" CG it/step={r['cg_iterations_per_step']:.1f}" if "cg_iterations_per_step" in r else ""),
              flush=True)
    base = next((r for r in results if r["scheme"] == "explicit"), results[0])
    add_ratios(results, base, "vs_explicit")
    doc = dict(benchmark="explicit_vs_semi_implicit", scene=args.scene, overrides=args.set, device=args.device,
               card=info["card"], driver=info["driver"], commit=commit(), date=utc_now(), warp=wp.__version__,
               machine=info, definitions=METRIC_DEFINITIONS, results=results)
    for r in results:
        print(f"  {r['variant']:36s} speed-up vs explicit (wall per simulated s): {r['speedup_vs_explicit']:.3g}x")
    name = f"explicit_vs_semi_implicit_{Path(args.scene).stem}{('_' + args.tag) if args.tag else ''}.json"
    write_json(Path(args.out) / name, doc)
    print(f"saved {Path(args.out) / name}")
    return doc


if __name__ == "__main__":
    main()
