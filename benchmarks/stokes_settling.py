"""Stokes settling of a sphere on the axis of a closed tube (issue 5's reference; too slow for the
CPU suite at a useful resolution, so a validation run for the GPU).

Sphere of radius a (geometry/sphere_unit.stl scaled), density ratio rho_s / rho_f, free Newton
body, released at rest on the axis of the tube of geometry/make_settling_tube.py (radius R_t,
fluid depth 2 L, sphere centre at L above the bottom), semi-implicit viscosity. Reference: the
Haberman & Sayre wall-corrected Stokes velocity v = 2 (rho_s - rho_f) g a^2 / (9 mu K(a / R_t))
(shared notes/references.md). Prints the sphere velocity against it and saves JSON (particles,
steps, wall time, ms/step, the mean velocity over the last third of the run, card, commit).

    python benchmarks/stokes_settling.py --device cuda:0 --a-dp 3 4 6 --t-end 0.15
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def scene(a, Rt, L, nu, ratio, dp, t_end, d):
    spec = importlib.util.spec_from_file_location("tube", HERE.parent / "geometry" / "make_settling_tube.py")
    g = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(g)
    g.settling_tube(Rt, 3 * dp, 2 * L + 3 * dp).export(f"{d}/tube.stl")
    g.fluid_column(Rt, 2 * L).export(f"{d}/fluid.stl")
    w = Rt + 4 * dp
    return {"name": "stokes", "gravity": [0, 0, -9.81],
            "domain": {"lo": [-w, -w, -4 * dp], "hi": [w, w, 2 * L + 5 * dp]},
            "solver": {"dp": dp, "t_end": t_end, "c0": 10 * np.sqrt(2 * 9.81 * 2 * L), "scheme": "semi_implicit"},
            "material": {"density": 1000.0, "viscosity": {"law": "constant", "nu": nu}},
            "fluid": [{"type": "mesh", "file": f"{d}/fluid.stl"}],
            "boundary": [{"type": "mesh", "file": f"{d}/tube.stl"}],
            "body": [{"name": "sphere", "type": "mesh", "file": str(HERE.parent / "geometry" / "sphere_unit.stl"),
                      "scale": a, "position": [0, 0, L], "density": 1000.0 * ratio, "mode": "free"}],
            "coupling": {"static_shapes": False, "substeps": 1}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--a-dp", type=float, nargs="+", default=[3.0], help="sphere radius in particle spacings")
    ap.add_argument("--a", type=float, default=0.03, help="sphere radius [m]")
    ap.add_argument("--lam", type=float, default=1 / 3, help="a / R_t")
    ap.add_argument("--nu", type=float, default=0.5, help="kinematic viscosity [m^2/s]")
    ap.add_argument("--ratio", type=float, default=3.0, help="rho_s / rho_f")
    ap.add_argument("--t-end", type=float, default=0.15)
    ap.add_argument("--set", action="append", default=[], help="scene override, e.g. solver.density_diffusion=none")
    ap.add_argument("--out", default=str(HERE / "results" / "stokes_settling.json"))
    args = ap.parse_args(argv)

    import warp as wp

    from explicit_vs_semi_implicit import commit
    from lavastruct.scene import scene_from_dict
    from lavastruct.scene.loader import apply_overrides
    from lavastruct.simulation import Simulation
    from lavastruct.validation.analytic import haberman_sayre_K

    wp.init()
    dev = wp.get_device(args.device)
    a, Rt = args.a, args.a / args.lam
    L = 1.5 * Rt  # the disturbance of a tube end decays as exp(-4.47 z / R_t): 1e-3 at 1.5 R_t
    K = haberman_sayre_K(args.lam)
    v_ref = 2 * (args.ratio - 1) * 9.81 * a**2 / (9 * args.nu) / K
    rows = []
    for adp in args.a_dp:
        dp = a / adp
        with tempfile.TemporaryDirectory() as d:
            raw = scene(a, Rt, L, args.nu, args.ratio, dp, args.t_end, d)
            apply_overrides(raw, args.set)
            sim = Simulation(scene_from_dict(raw), args.device)
        cp = sim.coupling
        ts, vs, vf = [], [], []
        nf = sim.model.n_fluid
        w0 = time.perf_counter()
        while sim.time() < args.t_end:
            sim.advance(20)
            sim.check_health()
            r = cp.sync_rows(sim.time())
            ts.append(sim.time())
            vs.append(-float(r["velocity"][0][2]))
            vf.append(-float(sim.state.v.numpy()[:nf, 2].mean()))
        wall = time.perf_counter() - w0
        ts, vs = np.array(ts), np.array(vs)
        late = ts >= ts[-1] * 2 / 3
        v = float(vs[late].mean())
        row = dict(a_over_dp=adp, dp=dp, particles=sim.model.n, fluid=sim.model.n_fluid, steps=sim.steps(),
                   wall_s=wall, ms_per_step=1e3 * wall / sim.steps(), sim_s_per_wall_s=sim.time() / wall,
                   v_ref=v_ref, K=K, v_late=v, ratio_to_ref=v / v_ref, v_late_std=float(vs[late].std()),
                   overrides=args.set, fluid_mean_descent_late=float(np.mean(np.array(vf)[late])),
                   trace=[[float(t), float(x), float(y)] for t, x, y in zip(ts, vs, vf)])
        rows.append(row)
        print(f"a = {adp:g} dp ({sim.model.n} particles, {sim.steps()} steps, {row['ms_per_step']:.1f} ms/step): "
              f"v = {v:.5f} m/s, v_ref = {v_ref:.5f} (K = {K:.3f}), ratio {v / v_ref:.3f} +- "
              f"{row['v_late_std'] / v_ref:.3f}; fluid mean descent {row['fluid_mean_descent_late'] / v_ref:.3f} v_ref",
              flush=True)
    out = dict(benchmark="stokes_settling", device=args.device, card=dev.name if dev.is_cuda else "cpu",
               commit=commit(), date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               a=a, R_t=Rt, nu=args.nu, ratio=args.ratio, runs=rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print("wrote", args.out)


if __name__ == "__main__":
    main()
