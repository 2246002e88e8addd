"""A wall of tiles a structural engineer can trust (issue 11): a dry stack stays put, still lava
loads it hydrostatically without moving it, and a surge gives no spurious load spike.

The spike of the shipped wall_impact scene (4.5 kN against ~100 N of surge load, a dry top tile
launched at 25 m/s) came from Newton's triangle-mesh contacts between the stacked tiles, not from
the fluid: with no fluid anywhere near, the same 3 x 3 stack rocked at 0.01-0.02 rad/s and a top
tile jumped 6 mm at t = 0.36 s. Convex meshes now collide as convex hulls, the tank floor is a
half-space, and XPBD's contact relaxation is 1 (lavastruct/coupling/newton_coupling.py;
benchmarks/RESULTS.md "Wall tiles at rest").
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import DEVICE

from lavastruct.motion import quat_matrix, rotation_angle_deg
from lavastruct.scene import scene_from_dict
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
G = 9.81


def test_dry_wall_stays_in_place():
    """The 3 x 3 wall of scenarios/wall_impact.toml, every tile resting (the bottom course on the
    tank floor, not jointed), no fluid within reach (a 4 cm puddle 0.7 m away: the fluid force is
    exactly zero, so Newton alone is stepped, through the coupling's own `advance_bodies`), for
    2 s: every tile within 0.1 mm and 0.05 degrees of its start, and slower than 1 mm/s (the
    issue's bounds). Speed = COM displacement over each 5 ms divided by 5 ms: XPBD leaves a
    sub-micrometre position jitter per substep, which read as an instantaneous velocity
    (body_qd) is up to 4 mm/s while nothing moves. Fluid step dt = 1 ms (4 substeps of 0.25 ms),
    four times the scene's explicit dt, which makes each substep's gravity overlap g h^2 16 times
    larger than in the run: a harder test. Measured: 2.5 um, 0 deg, 0.5 mm/s."""
    from lavastruct.coupling.newton_coupling import NewtonCoupling
    from lavastruct.model import build

    ov = ["fluid.0.hi=[0.1,0.3,0.04]"] + [f'body.{k}.mode="resting"' for k in range(3)]
    scene = load_scene(ROOT / "scenarios" / "wall_impact.toml", overrides=ov)
    model, state, work = build(scene, DEVICE)
    cp = NewtonCoupling(model, state, work)
    dt, window = 1e-3, 5
    P0 = cp.poses()
    prev = P0
    worst = np.zeros(3)
    for k in range(2000):
        cp.advance_bodies(dt)
        if (k + 1) % window == 0:
            P = cp.poses()
            d = np.linalg.norm(P[:, :3] - P0[:, :3], axis=1)
            speed = np.linalg.norm(P[:, :3] - prev[:, :3], axis=1) / (window * dt)
            prev = P
            worst = np.maximum(worst, [d.max(), rotation_angle_deg(P[:, 3:], P0[:, 3:]).max(), speed.max()])
    print(f"dry wall over 2 s: max displacement {worst[0] * 1e3:.4f} mm, tilt {worst[1]:.5f} deg, "
          f"speed {worst[2] * 1e3:.4f} mm/s")
    assert worst[0] < 1e-4 and worst[1] < 0.05 and worst[2] < 1e-3


def _wall_slab(dp: float, H: float, t_end: float, c0: float) -> dict:
    """One column of the 3 x 3 wall of scenarios/wall_impact.toml (the chamfered 0.1 m bricks,
    density 2400, friction 0.6; bottom tile jointed with break_force 150 N, the two above resting)
    at x = 0.8..0.9 m with still lava (2350 kg/m^3, nu = 0.025 m^2/s) of depth H behind it from
    x = 0.5 m, in a slab periodic in y of one tile's width (0.1 m): an infinitely long wall, so no
    side wall shares the load at the tile's sides (in a 0.1 m channel the two side corners took
    about 2 x 0.2 dp / W = 8% of it, measured -13..-17% on the bottom tile)."""
    raw = tomllib.loads((ROOT / "scenarios" / "wall_impact.toml").read_text())
    by = {b["name"]: b for b in raw["body"]}
    raw["name"] = "wall_slab"
    raw["domain"] = {"lo": [0.5, 0.0, 0.0], "hi": [1.0, 0.1, 0.4], "periodic": ["y"]}
    raw["solver"] = {"dp": dp, "scheme": "explicit", "t_end": t_end, "c0": c0}
    raw["fluid"] = [{"type": "box", "lo": [0.5, 0.0, 0.0], "hi": [0.8, 0.1, H]}]
    raw["boundary"] = [{"type": "tank", "lo": [0.5, -1.0, 0.0], "hi": [1.0, 2.0, 0.4],
                        "open_faces": ["+z", "-y", "+y"]}]
    raw["body"] = [dict(by[f"tile_r{r}c1"], position=[0.85, 0.05, 0.05 + 0.1 * r]) for r in range(3)]
    raw["output"] = {}
    return raw


def test_still_lava_against_the_wall():
    """Still lava of depth H = 0.15 m (12 dp: the lattice fills whole layers, so the fluid's top is H)
    behind a column of the wall for 1 s: no tile moves (status in
    place, COM within dp/10 and 0.5 deg of its start) and every load sample (the mean fluid force
    over each 20-step sync interval, lavastruct/coupling: force_mean) is within 5% of the
    hydrostatic value rho g W (d2^2 - d1^2) / 2 (references.md, "Hydrostatics on a wall").
    Statics: the lava pushes 25.9 N; the bottom tile's joint holds up to 150 N; the middle tile
    (2.9 N) rests under the top one on the bottom one: friction capacity 0.6 x 2 x 23.3 N = 28 N.
    Samples from t = 0.1 s: the lattice start is not an SPH equilibrium and its acoustic start-up
    (period 4 H / c0 = 0.08 s) decays within about one period (measured).
    The bottom tile (depths 0.05..0.15 m, on the floor) is held to 5% plus the documented share of
    the load the floor's particles carry at the corner, 0.2 dp H / ((d2^2 - d1^2) / 2) (README
    "Rigid bodies"; tests/test_coupling.py::test_hydrostatic_load_on_fixed_tiles). dp = 0.0125 m
    (tiles 8 dp: a periodic axis must span 4h, which rules out the scene's 0.02 m in a 0.1 m slab),
    c0 = 8 m/s (g H / c0^2 = 2.5% density change)."""
    from lavastruct.motion import IN_PLACE, most_severe

    dp, H, rho, W = 0.0125, 0.15, 2350.0, 0.1
    sim = Simulation(scene_from_dict(_wall_slab(dp, H, 1.0, 8.0)), DEVICE)
    cp = sim.coupling
    P0 = cp.poses()
    rows = []
    while sim.time() < 1.0 - 1e-9:
        sim.advance(20)
        sim.check_health()
        r = cp.sync_rows(sim.time())
        rows.append((sim.time(), r["force_mean"][:, 0].copy(), r["pose"].copy(), r["status"].copy()))
    ref = np.array([rho * G * W * (max(H - 0.1 * i, 0.0) ** 2 - max(H - 0.1 * (i + 1), 0.0) ** 2) / 2
                    for i in range(3)])
    t = np.array([row[0] for row in rows])
    Fx = np.array([row[1] for row in rows])
    late = t >= 0.1
    rel = Fx[late, :2] / ref[:2] - 1
    for k in range(0, len(t), max(1, len(t) // 12)):
        print(f"  t = {t[k]:.3f} s: Fx / reference - 1 = {np.round(Fx[k, :2] / ref[:2] - 1, 4)}")
    corner = 0.2 * dp * H / (ref[0] / (rho * G * W))
    P = rows[-1][2]
    disp = np.linalg.norm(P[:, :3] - P0[:, :3], axis=1)
    tilt = rotation_angle_deg(P[:, 3:], P0[:, 3:])
    print(f"still lava: reference {np.round(ref, 3)} N; bottom tile {rel[:, 0].min():+.4f}..{rel[:, 0].max():+.4f} "
          f"(bound 0.05 + corner {corner:.4f}), middle tile {rel[:, 1].min():+.4f}..{rel[:, 1].max():+.4f}; "
          f"top tile |F| <= {np.abs(Fx[late, 2]).max():.4f} N; displacement {np.round(disp * 1e3, 4)} mm, "
          f"tilt {np.round(tilt, 4)} deg, statuses {[most_severe(s) for s in rows[-1][3]]}")
    assert all(most_severe(s) == IN_PLACE for s in rows[-1][3])
    assert disp.max() < 0.1 * dp and tilt.max() < 0.5
    assert np.all(np.abs(rel[:, 1]) < 0.05)
    assert np.all(np.abs(rel[:, 0]) < 0.05 + corner)
    assert np.all(np.abs(Fx[late, 2]) < 0.05 * ref[1])  # the dry top tile carries nothing


@pytest.mark.parametrize("hold", ["off", "on"])
def test_surge_on_the_wall_has_no_spurious_spike(hold):
    """The CPU-sized lava wall impact (scenarios/wall_impact_small.toml, the README's first run: a
    0.25 m lava column onto 2 x 3 tiles) through the impact: the flow moves the tiles, never the
    other way round, so (1) no tile moves faster than twice the fastest fluid particle (a tile's
    fastest point: |v_COM| + |omega| r_max, r_max its half diagonal), (2) the bodies' kinetic
    energy never exceeds the fluid's, (3) no wall-resultant sample (|sum of the tiles' interval-mean
    forces|, one per 20-step sync interval, ~7 ms) exceeds 3 times the median of the 21 samples
    centred on it (+-10 samples, ~+-70 ms: a physical load rise over a few samples keeps its median
    near itself, an isolated spike does not); samples under 10% of the wall's largest one are the
    noise floor and are not ratio-tested. Before the contact fix the full wall_impact scene had a
    4.5 kN sample against ~100 N around it, and a dry tile at 25 m/s against ~2 m/s of lava.
    Run twice: with the adaptive dt, and with the dt held over each 20-step chunk (solver.dt_hold,
    what a coupled scene uses on CUDA to be captured in a graph); held, (4) no step of the impact
    takes a held dt above its own limit (safety 0.9 covers the load rise: measured 0 of 1,860)."""
    import warp as wp

    from lavastruct.model import kinetic_energy

    scene = load_scene(ROOT / "scenarios" / "wall_impact_small.toml", [f'solver.dt_hold="{hold}"'])
    sim = Simulation(scene, DEVICE)
    assert sim.stepper.hold == (hold == "on")
    cp, w_ = sim.coupling, sim.work
    inertia = cp.nm.body_inertia.numpy().astype(np.float64)          # (Nbody,3,3) body frame [kg m^2]
    r_max = np.array([np.linalg.norm(b.half_extents) for b in cp.bodies])
    rows = []
    while sim.time() < scene.solver.t_end - 1e-9:
        w_.vmax.zero_()
        sim.advance(20)
        sim.check_health()
        r = cp.sync_rows(sim.time())
        qd = r["velocity"].astype(np.float64)
        v, w = qd[:, :3], qd[:, 3:]
        R = [quat_matrix(q) for q in r["pose"][:, 3:]]
        ke_b = sum(0.5 * cp.mass[k] * v[k] @ v[k] + 0.5 * w[k] @ (R[k] @ inertia[k] @ R[k].T) @ w[k]
                   for k in range(cp.nb))
        tiles = [k for k, b in enumerate(cp.bodies) if b.kind == "tile"]
        rows.append((sim.time(), float(w_.vmax.numpy()[0]), np.max(np.linalg.norm(v, axis=1)
                     + np.linalg.norm(w, axis=1) * r_max), ke_b, kinetic_energy(sim.model, sim.state),
                     np.linalg.norm(r["force_mean"][tiles].sum(axis=0))))
    wp.synchronize()
    t, v_fluid, v_tile, ke_b, ke_f, F = (np.array(c) for c in zip(*rows))
    floor = 0.1 * F.max()
    ratio = np.array([F[k] / max(np.median(F[max(0, k - 10):k + 11]), 1e-30) for k in range(len(F))])
    tested = F >= floor
    print(f"surge: fastest fluid {v_fluid.max():.3f} m/s, fastest tile point {v_tile.max():.4f} m/s; "
          f"kinetic energy bodies <= {ke_b.max():.4g} J (ratio to the fluid's <= {np.max(ke_b / ke_f):.3g}); "
          f"wall peak sample {F.max():.2f} N at {t[F.argmax()]:.3f} s, largest ratio to the local "
          f"median {ratio[tested].max():.3f} ({tested.sum()} of {len(F)} samples above 10% of the peak)")
    assert F.max() > 10.0  # the surge reached the wall (measured 35 N)
    assert np.all(v_tile <= 2.0 * v_fluid)
    assert np.all(ke_b <= ke_f)
    assert np.all(ratio[tested] <= 3.0)
    assert (sim.stepper.held > 0) == (hold == "on")  # the held run did hold a dt
    assert sim.health.held_over_limit == 0
