"""Drag on a fixed sphere in a periodic array (Hasimoto 1959, J. Fluid Mech. 5:317; series of
Sangani & Acrivos 1982, Int. J. Multiphase Flow 8:343): the CPU-sized drag check behind issue 5's
Stokes reference, without a container (no curved walls, no hydrostatics).

A sphere (geometry/sphere_unit.stl scaled to a) held fixed at the centre of a fully periodic cube
of side L, the fluid driven by a body force g_x. At steady state the fluid force on the sphere
equals the driving force F = M_f g_x, and the superficial velocity U (fluid momentum / (rho L^3))
should be F / (6 pi mu a K), K = 1 / (1 - 1.7601 phi^(1/3) + phi - 1.5593 phi^2 + 3.9799 phi^(8/3)),
phi = 4/3 pi a^3 / L^3. Prints U / U_ref and F_body / F every 10 steps; saves JSON.

    python benchmarks/sphere_drag_periodic.py --a-dp 4 --l-dp 24 --steps 150
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--a-dp", type=float, default=4.0, help="sphere radius in particle spacings")
    ap.add_argument("--l-dp", type=int, default=24, help="cube side in particle spacings")
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--nu", type=float, default=1.0, help="kinematic viscosity [m^2/s]")
    ap.add_argument("--gx", type=float, default=0.05, help="driving acceleration [m/s^2]")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--t-end", type=float, default=0.0, help="stop at this simulated time instead of --steps [s]")
    ap.add_argument("--c0", type=float, default=15.0, help="sound speed [m/s] (compressive modes relax at c0^2 / nu)")
    ap.add_argument("--set", action="append", default=[], help="scene override, e.g. solver.noslip=adami2012")
    ap.add_argument("--out", default=str(HERE / "results" / "sphere_drag_periodic.json"))
    args = ap.parse_args(argv)

    import warp as wp

    from explicit_vs_semi_implicit import commit
    from lavastruct.scene import scene_from_dict
    from lavastruct.scene.loader import apply_overrides
    from lavastruct.simulation import Simulation
    from lavastruct.validation.sphere_array import drag_factor, periodic_sphere_scene, superficial_velocity

    wp.init()
    dev = wp.get_device(args.device)
    dp, a, L = args.dp, args.a_dp * args.dp, args.l_dp * args.dp
    raw = periodic_sphere_scene(dp, a, L, args.nu, 3000.0, "fixed", [args.gx, 0.0, 0.0], args.c0)
    apply_overrides(raw, args.set)
    sim = Simulation(scene_from_dict(raw), args.device)
    nf = sim.model.n_fluid
    phi = 4 / 3 * np.pi * a**3 / L**3
    K = drag_factor(a, L)
    F = nf * 1000.0 * dp**3 * args.gx
    U_ref = F / (6 * np.pi * 1000.0 * args.nu * a * K)
    print(f"{sim.model.n} particles ({nf} fluid), phi = {phi:.4f}, K = {K:.3f}, F = {F:.4e} N, U_ref = {U_ref:.4e} m/s")
    trace = []
    w0 = time.perf_counter()
    while (sim.time() < args.t_end) if args.t_end > 0 else (sim.steps() < args.steps):
        sim.advance(10)
        sim.check_health()
        r = sim.coupling.sync_rows(sim.time())
        U = superficial_velocity(sim, L, 0)
        trace.append([sim.time(), U / U_ref, float(r["force"][0, 0]) / F])
        print(f"t = {sim.time():.4f} s, {sim.steps()} steps: U / U_ref = {U / U_ref:.4f}, "
              f"F_body / F = {trace[-1][2]:.4f}", flush=True)
    wall = time.perf_counter() - w0
    f_p = pressure_share(sim, wp) / F
    print(f"pressure part of the force on the sphere: {f_p:.4f} F (isolated Stokes sphere: 1/3)")
    out = dict(benchmark="sphere_drag_periodic", device=args.device, card=dev.name if dev.is_cuda else "cpu",
               commit=commit(), date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               a_over_dp=args.a_dp, L_over_dp=args.l_dp, nu=args.nu, overrides=args.set, particles=sim.model.n,
               steps=sim.steps(), wall_s=wall, ms_per_step=1e3 * wall / sim.steps(),
               sim_s_per_wall_s=sim.time() / wall, pressure_share=f_p, phi=phi, K=K, U_ref=U_ref, trace=trace)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print("wrote", args.out)


def pressure_share(sim, wp) -> float:
    """x-force of the pressure term alone on the body particles at the current state [N]."""
    from lavastruct.coupling import kernels as CK
    from lavastruct.sph.neighbours import query_only

    st, m, cp = sim.state, sim.model, sim.coupling
    solver = next(iter(sim.solvers.values()))
    solver.grid.build(st.x, solver.cell)
    wp.launch(CK.body_loads, dim=cp.nbb, device=m.device,
              inputs=[query_only(solver.grid, m.device), m.params, st.x, st.v, st.rho, st.p, m.mass, m.kind,
                      st.active, sim.work.mu, cp.start, 0],
              outputs=[cp.body_force])
    return float(cp.body_force.numpy().astype(np.float64).sum(0)[0])


if __name__ == "__main__":
    main()
