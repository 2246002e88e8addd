"""How stale the two-level preconditioner's coarse inverse may grow (solver.linear.coarse_every,
lavastruct/solve/coarse.py): one scene run with the preconditioner refreshed every 10, every 100 steps and once
(after the first chunk), the same steps; per run the Krylov iterations a solve in each quarter of the run and the
mean host time of a refresh. Iterations do not depend on the device, so a CPU run gives the GPU's count.

    python benchmarks/coarse_refresh.py scenarios/crucible_incline.toml --set solver.dp=0.016 \
        --set fluid.0.temperature=1100 --steps 400
    python benchmarks/coarse_refresh.py scenarios/dam_break_viscous.toml --set solver.dp=0.02 --steps 2000
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import ROOT, active_solver, commit, init_warp, machine_info, utc_now, write_json  # noqa: E402

ONCE = 1 << 30  # a refresh interval no run reaches: refreshed once, after the first chunk


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], help="scene override for every run")
    ap.add_argument("--steps", type=int, default=400, help="steps of each run (a multiple of --chunk)")
    ap.add_argument("--chunk", type=int, default=10)
    ap.add_argument("--every", type=int, nargs="+", default=[10, 100, ONCE])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    init_warp(a.device)

    from lavastruct.scene.loader import load_scene
    from lavastruct.simulation import Simulation

    path = Path(a.out) if a.out else ROOT / "benchmarks" / "results" / f"coarse_refresh_{Path(a.scene).stem}.json"
    out = dict(benchmark="coarse_refresh", scene=a.scene, overrides=a.set, steps=a.steps, chunk=a.chunk,
               commit=commit(), date=utc_now(), machine=machine_info(a.device), rows=[])
    for every in a.every:
        # lag 0: each refresh live at once, so that coarse_every is the staleness studied (CUDA's auto lag is 400)
        ov = a.set + ['solver.linear.preconditioner="two_level"', f"solver.linear.coarse_every={every}",
                      "solver.linear.coarse_lag=0"]
        sim = Simulation(load_scene(a.scene, overrides=ov), a.device)
        lin = active_solver(sim).linear
        per_chunk = []
        for _ in range(a.steps // a.chunk):
            sim.advance(a.chunk)
            per_chunk.append(lin.read_history()[:, 0].mean())
        sim.check_health()
        per_chunk = np.array(per_chunk)
        q = np.array_split(per_chunk, 4)
        cz = lin.coarse
        row = dict(coarse_every=every if every < ONCE else "once", refreshes=cz.refreshes, coarse_size=cz.n_coarse,
                   iterations_per_solve_by_quarter=[float(c.mean()) for c in q],
                   refresh_s_mean=cz.refresh_seconds / max(cz.refreshes, 1),
                   invert_s_mean=cz.invert_seconds / max(cz.refreshes, 1), coarse_lag=cz.lag,
                   not_converged=int(lin.stats.numpy()[3]))
        out["rows"].append(row)
        print(f"coarse_every {row['coarse_every']}: iterations a solve by quarter "
              f"{[round(v, 2) for v in row['iterations_per_solve_by_quarter']]}, refreshes {cz.refreshes}, "
              f"{row['refresh_s_mean']:.3f} s a refresh, {cz.n_coarse} aggregates", flush=True)
        write_json(path, out)
    print(f"saved {path}")


if __name__ == "__main__":
    main()
