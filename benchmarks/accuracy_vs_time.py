"""What accuracy costs in time: start-up Poiseuille flow of a very viscous fluid (nu = 1 m^2/s,
10 cm channel, 20 particles across) against its series solution, for the explicit scheme and
for the semi-implicit one at several solver tolerances and time steps.

Each variant runs to the same simulated time (3 tau, tau = L^2 / (pi^2 nu)) and reports the
L2 error of the velocity profile (relative to v_max), the steps, CG/BiCGSTAB iterations per
step, ms per step and wall seconds per simulated second; JSON goes to benchmarks/results/.

    python benchmarks/accuracy_vs_time.py [--device cuda:0]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

L, NU, F = 0.1, 1.0, 8.0
VMAX = F * L * L / (8 * NU)
TAU = L * L / (np.pi**2 * NU)


def variant(name, scheme, c0, linear=None):
    return dict(name=name, scheme=scheme, c0=c0, linear=linear or {})


VARIANTS = [
    variant("explicit (viscous dt)", "explicit", 3.08),
    variant("semi-implicit dt=100x, optimal", "semi_implicit", 3.08, {"preset": "optimal"}),
    variant("semi-implicit dt=100x, customized (eps32)", "semi_implicit", 3.08, {"preset": "customized"}),
    variant("semi-implicit dt=100x, tol 1e-4", "semi_implicit", 3.08, {"preset": "custom", "tolerance": 1e-4}),
    variant("semi-implicit dt=100x, tol 1e-2", "semi_implicit", 3.08, {"preset": "custom", "tolerance": 1e-2}),
    variant("semi-implicit dt=30x, customized", "semi_implicit", 10.0, {"preset": "customized"}),
    variant("semi-implicit dt=10x, customized", "semi_implicit", 30.8, {"preset": "customized"}),
]


def run(v, device):
    import warp as wp
    from conftest import channel

    from lavastruct.scene import scene_from_dict
    from lavastruct.simulation import Simulation
    from lavastruct.validation.analytic import poiseuille_series

    d = channel(L / 20, L, NU, F, solver={"scheme": v["scheme"], "c0": v["c0"], "dt_max": 1.0, "linear": v["linear"]})
    sim = Simulation(scene_from_dict(d), device)
    sim.advance(1)  # compile
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    n = 0
    while sim.time() < 3 * TAU:
        sim.advance(1)
        n += 1
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    nf = sim.model.n_fluid
    z, u = sim.state.x.numpy()[:nf, 2], sim.state.v.numpy()[:nf, 0]
    err = float(np.sqrt(np.mean((u - poiseuille_series(z, sim.time(), L, NU, F)) ** 2)) / VMAX)
    ls = sim.linear_stats()
    return dict(variant=v["name"], scheme=v["scheme"], particles=sim.model.n, steps=n + 1, dt_s=sim.dt(),
                dt_over_viscous_limit=sim.dt() / float(sim.work.dt_log.numpy()[3]), l2_error=err,
                wall_s=wall, ms_per_step=1e3 * wall / max(n, 1), wall_s_per_sim_s=wall / (sim.time() - 0.0),
                iterations_per_step=(ls["iterations"] / (n + 1)) if ls else 0.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    wp.init()
    from explicit_vs_semi_implicit import commit

    rows = []
    for v in VARIANTS:
        r = run(v, args.device)
        rows.append(r)
        print(f"{r['variant']:44s} dt={r['dt_s']:.3g}s ({r['dt_over_viscous_limit']:.0f}x) steps={r['steps']:5d} "
              f"it/step={r['iterations_per_step']:5.1f} ms/step={r['ms_per_step']:7.2f} "
              f"wall/sim={r['wall_s_per_sim_s']:.4g} L2={r['l2_error']:.4f}", flush=True)
    dev = wp.get_device(args.device)
    doc = dict(benchmark="accuracy_vs_time", case="start-up Poiseuille, nu=1 m^2/s, L=0.1 m, 20 across, t=3 tau",
               device=args.device, card=dev.name if dev.is_cuda else "cpu", commit=commit(),
               date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), results=rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"accuracy_vs_time_{'gpu' if dev.is_cuda else 'cpu'}.json").write_text(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
