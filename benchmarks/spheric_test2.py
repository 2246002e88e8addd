"""SPHERIC Test 2 (Kleefsman et al. 2005, dam break against a box) at several resolutions: do the
first impact at P1 and the water heights H1..H4 converge to the MARIN measurements as dp -> 0?
(tests/test_spheric_test2.py runs the coarse CPU version to 0.8 s.)

For each dp: scenarios/spheric_test2.toml with solver.dp = dp and solver.t_end = --t-end, run with
its probes into a run directory; from RUN/result.h5 /probes: P1..P4 arrival time (10% of the measured
peak) and first-impact peak (raw and 10 ms mean) against the experiment, and the RMS error of H1..H4
over [0, 2 s] relative to the measured range (lavastruct/validation/spheric_test2.py). Records
particles (fluid, boundary), steps, wall time (after one warm-up step that compiles the kernels),
ms/step, simulated seconds per wall second, card and commit; the JSON is rewritten after every dp,
and a convergence table is printed at the end.

    python benchmarks/spheric_test2.py --device cuda:0 --dp 0.04 0.02 0.01
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenarios" / "spheric_test2.toml"


def run_one(dp: float, device: str, t_end: float, run_dir: Path, extra: list[str]) -> dict:
    import warp as wp

    from lavastruct.scene import load_scene
    from lavastruct.simulation import Simulation
    from lavastruct.validation import spheric_test2 as S

    overrides = [f"solver.dp={dp}", f"solver.t_end={t_end}", f"output.interval={t_end}",
                 "output.checkpoint=false", *extra]
    scene = load_scene(SCENE, overrides)
    sim = Simulation(scene, device)
    dev = wp.get_device(device)
    # one step outside the timing compiles the kernels and sizes the hash grid; its probe sample
    # (t = 0, before any water moves) is drained so the ring of sync_interval rows never overflows
    sim.advance(1)
    if sim.probes is not None:
        sim.probes.read()
    wp.synchronize_device(dev)
    summary = sim.run(run_dir, progress=False)
    m = S.compare_run(run_dir)
    steps = summary.steps + 1
    r = dict(dp=dp, fluid=sim.model.n_fluid, boundary=sim.model.n - sim.model.n_fluid, steps=steps,
             t=summary.t, wall_s=summary.wall_s, ms_per_step=1e3 * summary.wall_s / max(summary.steps, 1),
             sim_s_per_wall_s=summary.t / summary.wall_s, status=summary.status, metrics=m,
             overrides=overrides)
    p1 = m["P1"]
    print(f"dp {dp:.4f}: {r['fluid']} fluid + {r['boundary']} boundary, {steps} steps, {r['ms_per_step']:.2f} ms/step, "
          f"{r['sim_s_per_wall_s']:.3g} sim s / wall s; P1 arrival {p1['arrival_sph']:.4f} s "
          f"(exp {p1['arrival_exp']:.4f}), peak {p1['peak_sph']:.0f} Pa (exp {p1['peak_exp']:.0f}, "
          f"x{p1['peak_ratio']:.2f}), 10 ms mean {p1['peak_smoothed_sph']:.0f} Pa (x{p1['peak_smoothed_ratio']:.2f}); "
          + ", ".join(f"{g} {m[g]['rms_rel']:.1%}" for g in S.HEIGHT_GAUGES), flush=True)
    return r


def table(rows: list[dict]) -> str:
    from lavastruct.validation.spheric_test2 import HEIGHT_GAUGES

    head = (f"{'dp':>7} {'fluid':>8} {'steps':>6} {'ms/step':>8} {'P1 t_arr':>9} {'dt_arr':>7} {'P1 peak':>8} "
            f"{'ratio':>6} {'mean10':>7} " + " ".join(f"{g + ' rms':>7}" for g in HEIGHT_GAUGES))
    lines = [head]
    for r in rows:
        p1 = r["metrics"]["P1"]
        lines.append(f"{r['dp']:7.4f} {r['fluid']:8d} {r['steps']:6d} {r['ms_per_step']:8.2f} {p1['arrival_sph']:9.4f} "
                     f"{p1['arrival_error']:+7.4f} {p1['peak_sph']:8.0f} {p1['peak_ratio']:6.2f} "
                     f"{p1['peak_smoothed_ratio']:7.2f} "
                     + " ".join(f"{r['metrics'][g]['rms_rel']:7.1%}" for g in HEIGHT_GAUGES))
    if rows:
        p1 = rows[0]["metrics"]["P1"]
        lines.append(f"experiment: P1 arrival {p1['arrival_exp']:.4f} s, peak {p1['peak_exp']:.0f} Pa at "
                     f"{p1['peak_time_exp']:.4f} s, 10 ms mean peak {p1['peak_smoothed_exp']:.0f} Pa")
    return "\n".join(lines)


def _finite(x):
    """JSON has no NaN: a metric that could not be computed (no arrival) is written as null."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dp", type=float, nargs="+", default=[0.04])
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="further scene overrides (as lavastruct run --set)")
    ap.add_argument("--runs", default=None, help="keep the run directories under this folder (default: temporary)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "spheric_test2.json"))
    args = ap.parse_args(argv)

    import warp as wp

    from explicit_vs_semi_implicit import commit

    wp.init()
    dev = wp.get_device(args.device)
    out = dict(benchmark="spheric_test2", device=args.device, card=dev.name if dev.is_cuda else "cpu",
               commit=commit(), date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               t_end=args.t_end, reference="lavastruct/validation/data/spheric_test2/README.md", runs=[])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    for dp in args.dp:
        with tempfile.TemporaryDirectory() as tmp:
            run_dir = Path(args.runs) / f"dp{dp:g}" if args.runs else Path(tmp) / "run"
            try:
                out["runs"].append(run_one(dp, args.device, args.t_end, run_dir, args.set))
            except Exception as e:  # a blow-up or an out-of-memory at one dp keeps the others
                print(f"dp {dp}: failed: {e}", flush=True)
                out["runs"].append(dict(dp=dp, status="failed", error=str(e)))
        Path(args.out).write_text(json.dumps(_finite(out), indent=2))
    print(table([r for r in out["runs"] if "metrics" in r]))
    print("wrote", args.out)


if __name__ == "__main__":
    main()
