"""What the linear solves' tolerance costs and buys (issue 12's 30 s target; the mission's "what accuracy costs"):
one scene run for the same steps at the default preset (customized: |r|/|b| at float32 epsilon, 1.19e-7) and at
custom tolerances, from the same state; per variant the Krylov iterations a step (they do not depend on the
device, so a CPU run gives the GPU's count) and the fluid's velocity and position at the end against the
default's (in build order: solver.resort_every), relative to the largest speed and to dp.

    python benchmarks/solver_tolerance.py scenarios/crucible_incline.toml --set solver.dp=0.016 \
        --set fluid.0.temperature=1100 --steps 40
    python benchmarks/solver_tolerance.py scenarios/crucible_incline.toml --set fluid.0.temperature=1100 --steps 20
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import ROOT, commit, init_warp, machine_info, utc_now, write_json  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], help="scene override for every variant")
    ap.add_argument("--tolerances", type=float, nargs="+", default=[1e-6, 1e-5, 1e-4])
    ap.add_argument("--steps", type=int, default=20, help="steps compared, after --warmup")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    init_warp(a.device)

    from lavastruct.scene.loader import load_scene
    from lavastruct.simulation import Simulation

    variants = [("customized", [])] + [(f"custom {t:g}", ['solver.linear.preset="custom"',
                                                          f"solver.linear.tolerance={t!r}"]) for t in a.tolerances]
    path = Path(a.out) if a.out else ROOT / "benchmarks" / "results" / f"solver_tolerance_{Path(a.scene).stem}.json"
    out = dict(benchmark="solver_tolerance", scene=a.scene, overrides=a.set, steps=a.steps, warmup=a.warmup,
               commit=commit(), date=utc_now(), machine=machine_info(a.device), rows=[])
    ref = None
    for label, ov in variants:
        sim = Simulation(load_scene(a.scene, overrides=a.set + ov), a.device)
        sim.advance(a.warmup)
        lin0 = sim.linear_stats()
        if not lin0:
            raise SystemExit(f"{a.scene}: no linear solve (the scheme is not semi-implicit)")
        t0 = time.perf_counter()
        done = 0
        while done < a.steps:
            k = min(20, a.steps - done)
            sim.advance(k)
            done += k
        sim.check_health()
        wall = time.perf_counter() - t0
        lin = sim.linear_stats()
        nf = sim.model.n_fluid
        v = sim.in_build_order(sim.state.v.numpy())[:nf].astype(np.float64)
        x = sim.in_build_order(sim.state.x.numpy())[:nf].astype(np.float64)
        if ref is None:
            ref = (v, x, np.abs(v).max(), sim.model.dp)
        rv, rx, vmax, dp = ref
        row = dict(variant=label, iterations_per_step=(lin["iterations"] - lin0["iterations"]) / a.steps,
                   not_converged=lin["not_converged"], tolerance=lin["tolerance"], ms_per_step=1e3 * wall / a.steps,
                   dv_max_over_vmax=float(np.abs(v - rv).max() / vmax),
                   dv_rms_over_vmax=float(np.sqrt(((v - rv) ** 2).mean()) / vmax),
                   dx_max_over_dp=float(np.abs(x - rx).max() / dp), particles=sim.model.n, fluid=nf)
        out["rows"].append(row)
        write_json(path, out)
        print(f"{label:>14}: {row['iterations_per_step']:6.1f} iterations/step, not converged "
              f"{row['not_converged']}, |dv|max {row['dv_max_over_vmax']:.2e} vmax, rms {row['dv_rms_over_vmax']:.2e}, "
              f"|dx|max {row['dx_max_over_dp']:.2e} dp, {row['ms_per_step']:.1f} ms/step", flush=True)
    print(f"saved {path}")


if __name__ == "__main__":
    main()
