"""How far the fluid's memory order drifts from the Z-order of its cells as a scene flows (issue 12,
solver.resort_every): the scene runs with the re-sort off, and every --every simulated seconds the locality
proxy of benchmarks/particle_order.py (build/particles.py neighbour_blocks: distinct blocks of 32 and of 8
consecutive indices among a fluid particle's neighbours within 2h; lower is better) is taken for the order the
run has and for the order a re-sort would give then (solve/reorder.py's keys, cell_keys_host). Also the largest
and median displacement of the fluid since t = 0, in cells of 2h. Needs scipy.

    python benchmarks/particle_drift.py scenarios/dam_break.toml --t-end 1.5
    python benchmarks/particle_drift.py scenarios/crucible_incline.toml --set solver.dp=0.016 --t-end 0.8
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import ROOT, commit, init_warp, machine_info, utc_now, write_json  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], help="scene override")
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated seconds [s]")
    ap.add_argument("--every", type=float, default=0.1, help="sample interval [s] (simulated)")
    ap.add_argument("--chunk", type=int, default=20, help="steps between checks of the time")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    init_warp(a.device)

    from lavastruct.build.particles import neighbour_blocks
    from lavastruct.scene.loader import load_scene
    from lavastruct.simulation import Simulation
    from lavastruct.solve.reorder import cell_keys_host

    sim = Simulation(load_scene(a.scene, overrides=a.set + ["solver.resort_every=0"]), a.device)
    m, r = sim.model, sim.stepper.reorder
    nf, radius = m.n_fluid, m.support
    x0 = sim.state.x.numpy()[:nf].astype(np.float64)
    out = dict(benchmark="particle_drift", scene=a.scene, overrides=a.set, commit=commit(), date=utc_now(),
               machine=machine_info(a.device), particles=m.n, fluid=nf, cell=r.cell, rows=[])
    path = Path(a.out) if a.out else ROOT / "benchmarks" / "results" / f"particle_drift_{Path(a.scene).stem}.json"
    print(f"{Path(a.scene).name}: {m.n} particles ({nf} fluid), cell 2h = {r.cell:.4g} m")
    print(f"{'t [s]':>7} {'step':>7} {'b32 now':>8} {'resorted':>9} {'b8 now':>7} {'resorted':>9} "
          f"{'disp max':>9} {'median':>7}")
    next_t, wall0 = 0.0, time.perf_counter()
    while True:
        t = sim.time()
        if t >= next_t - 1e-12 or t >= a.t_end * (1 - 1e-9):
            x = sim.state.x.numpy().astype(np.float64)
            perm = np.argsort(cell_keys_host(x[:nf], r.cell, r.origin), kind="stable")
            xs = x.copy()
            xs[:nf] = x[perm]
            row = dict(t=t, step=sim.steps(), wall_s=time.perf_counter() - wall0)
            for b in (32, 8):
                row[f"blocks{b}_now"] = neighbour_blocks(SimpleNamespace(x=x, n=m.n, n_fluid=nf), radius, b)
                row[f"blocks{b}_resorted"] = neighbour_blocks(SimpleNamespace(x=xs, n=m.n, n_fluid=nf), radius, b)
            d = np.linalg.norm(x[:nf] - x0, axis=1) / r.cell
            row.update(disp_max_cells=float(d.max()), disp_median_cells=float(np.median(d)))
            out["rows"].append(row)
            write_json(path, out)
            print(f"{t:7.3f} {row['step']:7d} {row['blocks32_now']:8.2f} {row['blocks32_resorted']:9.2f} "
                  f"{row['blocks8_now']:7.2f} {row['blocks8_resorted']:9.2f} {row['disp_max_cells']:9.2f} "
                  f"{row['disp_median_cells']:7.2f}", flush=True)
            next_t += a.every
            if t >= a.t_end * (1 - 1e-9):
                break
        sim.advance(a.chunk)
        sim.check_health()
    worst = max(row["blocks32_now"] / row["blocks32_resorted"] for row in out["rows"])
    out["worst_ratio_blocks32"] = worst
    write_json(path, out)
    print(f"largest drifted / re-sorted ratio (blocks of 32): {worst:.3f}; saved {path}")


if __name__ == "__main__":
    main()
