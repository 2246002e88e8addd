"""CPU row launches on 1 and N threads (issue 12, solver.cpu_threads; lavastruct/solve/threads.py): each scene
is run once per thread count in this process, its state after the timed steps compared bit for bit with the
one-thread run's, and ms/step, MIPPS and the speed-up printed and saved (JSON rewritten after every run).
For ratios against another tree use benchmarks/run.py --tree (alternated variants).

    python benchmarks/cpu_threads.py scenarios/dam_break_viscous.toml scenarios/wall_impact_small.toml \
        --threads 1 2 --steps 10
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import ROOT, commit, init_warp, machine_info, utc_now, write_json  # noqa: E402

FIELDS = ("x", "v", "rho", "p", "t")


def run(scene, overrides, threads, steps, warmup):
    from lavastruct.scene.loader import load_scene
    from lavastruct.simulation import Simulation

    sim = Simulation(load_scene(scene, list(overrides) + [f"solver.cpu_threads={threads}"]), "cpu")
    sim.advance(warmup)
    sim0 = sim.time()
    t0 = time.perf_counter()
    sim.advance(steps)
    wall = time.perf_counter() - t0
    simulated = sim.time() - sim0
    state = {k: getattr(sim.state, k).numpy().copy() for k in FIELDS}
    if sim.coupling is not None:
        state["body_q"] = sim.coupling.s0.body_q.numpy().copy()
    m = sim.model
    row = dict(threads=threads, particles=m.n, fluid_particles=m.n_fluid, steps=steps, wall_s=wall,
               ms_per_step=1e3 * wall / steps, mipps=m.n * steps / wall / 1e6,
               simulated_s=simulated, sim_s_per_wall_s=simulated / wall)
    return row, state


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], help="scene override for every run")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "cpu_threads_cpu.json"))
    a = ap.parse_args(argv)
    import numpy as np

    init_warp("cpu")
    doc = dict(benchmark="cpu_threads", overrides=a.set, commit=commit(), date=utc_now(), machine=machine_info("cpu"),
               card=machine_info("cpu")["card"], rows=[])
    for scene in a.scenes:
        ref = None
        for threads in a.threads:
            row, state = run(scene, a.set, threads, a.steps, a.warmup)
            row["scene"] = Path(scene).name
            if ref is None:
                ref = (row, state)
            row["speed_up"] = ref[0]["ms_per_step"] / row["ms_per_step"]
            row["bit_identical_to_first"] = all(np.array_equal(ref[1][k], state[k]) for k in state)
            doc["rows"].append(row)
            write_json(a.out, doc)
            print(f"{row['scene']:28s} threads {threads}: {row['ms_per_step']:8.1f} ms/step  "
                  f"MIPPS {row['mipps']:.3f}  x{row['speed_up']:.2f}  identical: {row['bit_identical_to_first']}",
                  flush=True)
    print(f"saved {a.out}")


if __name__ == "__main__":
    main()
