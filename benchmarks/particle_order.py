"""The particles' memory order (issue 12, solver.particle_order): how many distinct blocks of consecutive
indices a fluid particle's neighbours within 2h fall in, for the lattice order and the cell (Z-order) order,
from the built particles (no step is run; build/particles.py neighbour_blocks; needs scipy). A block of 32
particles is 384 B of float32 positions, of 8 a 96 B line: a proxy for what the gathers of a pair kernel read.

    python benchmarks/particle_order.py scenarios/crucible_incline.toml --dp 0.016 0.012 0.008
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import ROOT, commit, machine_info, utc_now, write_json  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default=str(ROOT / "scenarios" / "crucible_incline.toml"))
    ap.add_argument("--dp", type=float, nargs="+", default=[0.016, 0.012, 0.008])
    ap.add_argument("--blocks", type=int, nargs="+", default=[32, 8])
    ap.add_argument("--set", action="append", default=[], help="scene overrides for every build")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "particle_order.json"))
    a = ap.parse_args(argv)

    from lavastruct.build.particles import build_particles, neighbour_blocks
    from lavastruct.scene.loader import load_scene

    out = dict(benchmark="particle_order", scene=a.scene, overrides=a.set, commit=commit(), date=utc_now(),
               machine=machine_info("cpu"), rows=[])
    print(f"{'dp':>8} {'particles':>10} {'fluid':>8} " + " ".join(f"{f'b{b} lattice':>11} {f'b{b} cells':>9} "
                                                                   f"{'ratio':>6}" for b in a.blocks))
    for dp in a.dp:
        row = dict(dp=dp)
        for order in ("lattice", "cells"):
            t0 = time.perf_counter()
            sc = load_scene(a.scene, a.set + [f"solver.dp={dp}", f'solver.particle_order="{order}"'])
            parts = build_particles(sc)
            row.update(particles=parts.n, fluid=parts.n_fluid)
            for b in a.blocks:
                row[f"blocks{b}_{order}"] = neighbour_blocks(parts, 2.0 * sc.solver.h_factor * dp, b)
            row[f"build_s_{order}"] = time.perf_counter() - t0
        for b in a.blocks:
            row[f"ratio{b}"] = row[f"blocks{b}_cells"] / row[f"blocks{b}_lattice"]
        out["rows"].append(row)
        write_json(a.out, out)
        print(f"{dp:>8g} {row['particles']:>10} {row['fluid']:>8} " + " ".join(
            f"{row[f'blocks{b}_lattice']:>11.2f} {row[f'blocks{b}_cells']:>9.2f} {row[f'ratio{b}']:>6.3f}"
            for b in a.blocks))
    print(f"saved {a.out}")


if __name__ == "__main__":
    main()
