"""Explicit vs semi-implicit on the same scene, in one invocation (the source's performance test).

For each variant: build, warm up (JIT compile, CUDA graph capture), then time ``--steps``
steps (or ``--sim-time`` seconds) with a device sync only at the end of each timed chunk.
Prints a table and saves JSON with particles, steps, mean dt, CG iterations per step, wall
time, ms/step, simulated seconds per wall second, wall seconds per simulated second, the
card, the commit, and ratios against the explicit run.

    python benchmarks/explicit_vs_semi_implicit.py scenarios/crucible_incline.toml --device cuda:0
    python benchmarks/explicit_vs_semi_implicit.py scenarios/poiseuille.toml --steps 50 \
        --set solver.dp=... --variants explicit semi_implicit semi_implicit:matrix_free
A variant is ``scheme[:operator][:preset]``, e.g. ``semi_implicit:assembled:optimal``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def run_variant(scene_path, overrides, variant, device, steps, sim_time, warmup):
    import warp as wp

    from lavastruct.model import kinetic_energy
    from lavastruct.scene import load_scene
    from lavastruct.simulation import Simulation

    parts = variant.split(":")
    ov = list(overrides) + [f"solver.scheme={parts[0]}"]
    if len(parts) > 1:
        ov.append(f"solver.linear.operator={parts[1]}")
    if len(parts) > 2:
        ov.append(f"solver.linear.preset={parts[2]}")
    scene = load_scene(scene_path, ov)
    t_build = time.perf_counter()
    sim = Simulation(scene, device)
    build_s = time.perf_counter() - t_build
    t0 = time.perf_counter()
    sim.advance(warmup)
    wp.synchronize_device(device)
    warm_s = time.perf_counter() - t0
    time0 = sim.time()
    lin0 = sim.linear_stats()
    wall = 0.0
    n = 0
    chunk = min(50, steps) if steps else 50
    while True:
        c = time.perf_counter()
        sim.advance(chunk)
        wp.synchronize_device(device)
        wall += time.perf_counter() - c
        n += chunk
        sim.check_health()
        if steps and n >= steps:
            break
        if sim_time and sim.time() - time0 >= sim_time:
            break
        if wall > 540:  # stay inside one device call
            break
    simulated = sim.time() - time0
    lin = sim.linear_stats()
    out = dict(variant=variant, scheme=parts[0], particles=sim.model.n, fluid_particles=sim.model.n_fluid,
               steps=n, simulated_s=simulated, mean_dt_s=simulated / n, wall_s=wall, ms_per_step=1e3 * wall / n,
               sim_s_per_wall_s=simulated / wall, wall_s_per_sim_s=wall / simulated if simulated > 0 else None,
               build_s=build_s, warmup_s=warm_s, warmup_steps=warmup, c0=sim.model.c0,
               dt_limits=dict(zip(("dt", "acceleration", "sound", "viscous", "thermal"),
                                  map(float, sim.state.dt_log.numpy()))),
               kinetic_energy_J=kinetic_energy(sim.model, sim.state))
    if lin:
        solves = lin["solves"] - lin0.get("solves", 0)
        its = lin["iterations"] - lin0.get("iterations", 0)
        out.update(cg_solves=solves, cg_iterations_per_step=its / n, cg_iterations_per_solve=its / max(solves, 1),
                   cg_max_iterations=lin["max_iterations"], cg_not_converged=lin["not_converged"],
                   cg_tolerance=lin["tolerance"], operator=scene.solver.linear.operator,
                   preset=scene.solver.linear.preset)
    return out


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

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    wp.init()
    dev = wp.get_device(args.device)
    card = dev.name if dev.is_cuda else f"cpu ({platform.processor() or platform.machine()})"
    results = []
    for v in args.variants:
        r = run_variant(args.scene, args.set, v, args.device, args.steps, args.sim_time, args.warmup)
        results.append(r)
        print(f"{v:36s} N={r['particles']:8d} steps={r['steps']:6d} dt={r['mean_dt_s']:.3g}s "
              f"ms/step={r['ms_per_step']:8.3f} wall s per sim s={r['wall_s_per_sim_s']:.4g}"
              + (f" CG it/step={r['cg_iterations_per_step']:.1f}" if "cg_iterations_per_step" in r else ""),
              flush=True)
    base = next((r for r in results if r["scheme"] == "explicit"), results[0])
    for r in results:
        r["speedup_vs_explicit"] = base["wall_s_per_sim_s"] / r["wall_s_per_sim_s"]
        r["ms_per_step_ratio_vs_explicit"] = r["ms_per_step"] / base["ms_per_step"]
    doc = dict(benchmark="explicit_vs_semi_implicit", scene=args.scene, overrides=args.set, device=args.device,
               card=card, commit=commit(), date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               warp=wp.__version__, results=results)
    for r in results:
        print(f"  {r['variant']:36s} speed-up vs explicit (wall per simulated s): {r['speedup_vs_explicit']:.3g}x")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"explicit_vs_semi_implicit_{Path(args.scene).stem}{('_' + args.tag) if args.tag else ''}.json"
    (out / name).write_text(json.dumps(doc, indent=2))
    print(f"saved {out / name}")
    return doc


if __name__ == "__main__":
    main()
