"""Two-way coupling with Newton rigid bodies (issue 5): loads on tiles, buoyancy, a light
floating body, momentum bookkeeping, sliding / toppling of a resting tile.

All quasi-2D: thin slabs periodic in y (6 dp) with bodies spanning the slab (sampled as
infinite along y, see lavastruct/build/bodies.py)."""

import numpy as np
import pytest
import warp as wp

from conftest import DEVICE, column_in_tank, merge
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation.sphere_array import drag_factor, periodic_sphere_scene, superficial_velocity

RHO, G = 1000.0, 9.81


def _mean_force(sim, t_avg, chunk=20):
    """Run to t_end, averaging each body's fluid force over the last t_avg seconds (host syncs)."""
    cp = sim.coupling
    t_end = sim.scene.solver.t_end
    acc, n = 0.0, 0
    while sim.time() < t_end:
        sim.advance(chunk)
        sim.check_health()
        if sim.time() >= t_end - t_avg:
            acc = acc + cp.sync_rows(sim.time())["force"]
            n += 1
    return acc / n


def test_hydrostatic_load_on_fixed_tiles():
    """A settled column of depth H = 0.15 m against a wall of three fixed tiles 0.05 m high:
    each tile spanning depths d1..d2 receives rho g W (d2^2 - d1^2) / 2 (references.md,
    "Hydrostatics on a wall") within 3%, averaged over the last 0.05 s (acoustic ripple).
    nu = 0.05 m^2/s damps the start-up oscillation within the run (as in test_hydrostatic.py);
    dp = H/12; c0 = 8 m/s (the static pressure is the weight of the column above, rho0 g d,
    whatever c0).

    The bottom tile (depths 0.10..0.15, on the floor) is checked against the same reference
    but it is known low: within 2h of the floor corner part of the wall load is carried by
    the pairs of the corner fluid with the static floor particles (a kernel-support effect of
    order p(0) 0.2 dp W: measured -5.3% (tile particles take the dummy pressure; -4.7% when
    they had the dynamic-boundary one) at dp = H/12, against the middle tile's -0.6%), so it is held to 3%
    plus that estimate, 0.2 dp H / ((d2^2 - d1^2) / 2) = 6%, and reported."""
    dp, H, thick, tile_h, width = 0.0125, 0.15, 0.05, 0.05, 0.1
    wy = 6 * dp
    sc = column_in_tank(dp, width + thick, H, 0.2, nu=0.05, fluid_width=width, solver={"t_end": 0.25, "c0": 8.0})
    sc["body"] = [{"name": f"tile{i}", "type": "box", "size": [thick, wy, tile_h],
                   "position": [width + thick / 2, wy / 2, (i + 0.5) * tile_h], "mode": "fixed", "density": 2400.0}
                  for i in range(3)]
    sc["coupling"] = {"static_shapes": False}
    sim = Simulation(scene_from_dict(sc), DEVICE)
    F = _mean_force(sim, 0.05)
    for i in range(3):
        d1, d2 = max(H - (i + 1) * tile_h, 0.0), max(H - i * tile_h, 0.0)
        ref = RHO * G * wy * (d2**2 - d1**2) / 2
        print(f"tile{i} (depths {d1:.2f}..{d2:.2f} m): Fx = {F[i, 0]:.4f} N, rho g W (d2^2 - d1^2)/2 = {ref:.4f} N, "
              f"rel {F[i, 0] / ref - 1:+.4f}; Fz = {F[i, 2]:.4f} N")
    for i in (1, 2):  # the fluid pushes the tiles towards +x; the 3% bound of the issue
        d1, d2 = max(H - (i + 1) * tile_h, 0.0), max(H - i * tile_h, 0.0)
        assert F[i, 0] == pytest.approx(RHO * G * wy * (d2**2 - d1**2) / 2, rel=0.03)
    ref0 = RHO * G * wy * (H**2 - (H - tile_h) ** 2) / 2
    assert F[0, 0] == pytest.approx(ref0, rel=0.03 + 0.2 * dp * H / (ref0 / (RHO * G * wy)))


def _floating_scene(ratio, draft0, nu, t_end, vz0=0.0, **coupling):
    """A box (0.08 x slab x 0.08 m) floating in a 0.24 m wide tank of depth 0.1 m, dp = 0.01 m.
    c0 = 6 m/s (10 x the largest body/fluid speed; hydrostatic density change g D / c0^2 = 2.7%)."""
    dp, D, H, W = 0.01, 0.10, 0.08, 0.24
    sc = column_in_tank(dp, W, D, 0.16, nu=nu, solver={"t_end": t_end, "c0": 6.0})
    sc["body"] = [{"name": "block", "type": "box", "size": [0.08, 6 * dp, H],
                   "position": [W / 2, 3 * dp, D - draft0 + H / 2], "density": RHO * ratio, "mode": "free",
                   "velocity": [0.0, 0.0, vz0]}]
    sc["coupling"] = merge({"static_shapes": False, "substeps": 1}, coupling)
    return sc, dict(dp=dp, D=D, H=H, W=W, wb=0.08, wy=6 * dp)


def _draft(sim, g, z_bottom):
    """Draft from the fluid volume (N_f dp^3, fixed) and the body position: the free surface h
    of the incompressible fluid around the body, h (W - w_b) = A_f - z_b w_b (per unit y).
    Robust against the free-surface particle noise of WCSPH (a top-particle level is biased by
    ~dp/4)."""
    a_f = sim.model.n_fluid * g["dp"] ** 3 / g["wy"]
    h = (a_f - z_bottom * g["wb"]) / (g["W"] - g["wb"])
    return h - z_bottom


def _run_floating(sim, g, t_avg):
    cp = sim.coupling
    rows = []
    while sim.time() < sim.scene.solver.t_end:
        sim.advance(25)
        sim.check_health()
        r = cp.sync_rows(sim.time())
        zb = r["pose"][0, 2] - g["H"] / 2
        rows.append((sim.time(), _draft(sim, g, zb), r["force"][0, 2] / (cp.mass[0] * G), r["velocity"][0, 2],
                     np.abs(r["velocity"][0]).max()))
    rows = np.array(rows)
    late = rows[:, 0] >= rows[-1, 0] - t_avg
    return rows, late


def test_buoyancy_draft():
    """A box of density ratio 0.5 floats at draft 0.5 H (Archimedes; references.md "Floating
    body") within 5% after settling: released at rest 1 dp above it (draft 0.375 H), it sinks
    towards 0.5 H, overdamped at nu = 0.01 m^2/s (heave period T0 = 2 pi sqrt(m / (rho g A)) =
    0.40 s without added mass), and is measured at 1.0 s. Measured: 0.4787 H at 1.0 s, still
    sinking at 0.7 mm/s (0.4600 H at 0.31 s, 0.4732 H at 0.61 s). With dynamic-boundary pressure
    on the body particles (before fluid.boundary_state gave bodies the dummy pressure) the same
    box stalled: released at 0.2 H it stood still at 0.377 H."""
    sc, g = _floating_scene(0.5, 0.03, nu=0.01, t_end=1.0)
    sim = Simulation(scene_from_dict(sc), DEVICE)
    rows, late = _run_floating(sim, g, 0.1)
    draft = rows[late, 1].mean() / g["H"]
    print(f"buoyancy: draft {rows[0, 1] / g['H']:.4f} H -> {draft:.4f} H over the last 0.1 s (ref 0.5), "
          f"F_z / m g = {rows[late, 2].mean():.4f}, v_z = {rows[late, 3].mean():+.5f} m/s")
    assert draft == pytest.approx(0.5, rel=0.05)
    # overdamped approach from above the equilibrium: the draft grows (no overshoot past 0.5 H + 2%)
    assert np.all(np.diff(rows[::4, 1]) > -1e-4) and rows[:, 1].max() < 0.51 * g["H"]


def test_light_body_is_stable():
    """Density ratio 0.3, released 1 dp too deep (draft 0.375 H instead of 0.3 H), no
    relaxation (w = 1): the staggered coupling stays stable (bound in coupling/newton_coupling.py:
    rho_s/rho_f > w C2 h / (2 L) = 0.02 for L = 8 dp): no blow-up, speeds bounded by the
    free-rise estimate, the body rises monotonically on average, and the mean fluid force
    balances its weight within 10% over the last 0.1 s."""
    sc, g = _floating_scene(0.3, 0.03, nu=0.01, t_end=0.25)
    sim = Simulation(scene_from_dict(sc), DEVICE)
    rows, late = _run_floating(sim, g, 0.1)
    print(f"light body: draft {rows[0, 1] / g['H']:.4f} -> {rows[-1, 1] / g['H']:.4f} H (equilibrium 0.3), "
          f"max |v| {rows[:, 4].max():.4f} m/s, late F_z / m g = {rows[late, 2].mean():.4f}")
    assert np.isfinite(rows).all()
    # the excess buoyancy rho g A dp accelerates m (1 + added mass): |v| stays below sqrt(2 g dp / 0.3) ~ 0.8 m/s
    # by far; oscillation growth (instability) would show as speeds above 0.1 m/s
    assert rows[:, 4].max() < 0.1
    assert rows[-1, 1] < rows[0, 1] - 0.003  # rose by more than 0.3 dp
    assert rows[late, 2].mean() == pytest.approx(1.0, abs=0.10)


@pytest.mark.parametrize("scheme", ["explicit", "semi_implicit"])
def test_momentum_bookkeeping(scheme):
    """(1) Per body, the coupling's force equals minus the force its particles exert on the
    fluid in fluid_rates (the difference of sum m_i a_i over fluid particles with the body
    particles active and inactive), to float32 rounding (1e-4 of the force scale).
    (2) Zero gravity, periodic in x, y, z: a neutrally buoyant block moving at 0.05 m/s through
    fluid at rest; fluid + body momentum stays constant (1e-3 of the initial momentum, float32
    sums of ~10^3 terms over 200 steps) while the fluid takes up a large part of it. In the
    semi-implicit scheme the body's viscous force is the one of the corrector's implicit solve
    (u^(n+1) of the fluid), exact up to the linear solver's residual."""
    from lavastruct.coupling import kernels as CK
    from lavastruct.sph import fluid as F
    from lavastruct.sph.neighbours import query_only
    from lavastruct.sph.rows import make_rows

    dp = 0.01
    L = 12 * dp
    sc = {"name": "momentum", "gravity": [0.0, 0.0, 0.0],
          "domain": {"lo": [0.0, 0.0, 0.0], "hi": [L, 6 * dp, L], "periodic": ["x", "y", "z"]},
          "solver": {"dp": dp, "t_end": 0.05, "c0": 1.0, "scheme": scheme},
          "material": {"density": RHO, "viscosity": {"law": "constant", "nu": 0.002}},
          "fluid": [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [L, 6 * dp, L], "hydrostatic": False}],
          "body": [{"name": "block", "type": "box", "size": [4 * dp, 6 * dp, 4 * dp],
                    "position": [L / 2, 3 * dp, L / 2], "density": RHO, "mode": "free", "velocity": [0.05, 0.0, 0.0]}],
          "coupling": {"static_shapes": False}}
    sim = Simulation(scene_from_dict(sc), DEVICE)
    m, cp = sim.model, sim.coupling
    nf = m.n_fluid
    mass = m.mass.numpy()[:nf].astype(np.float64)

    def momentum():
        st = sim.state  # the current State (the stepper double-buffers two)
        v = st.v.numpy()[:nf].astype(np.float64)
        act = st.active.numpy()[:nf] > 0
        return (mass[act, None] * v[act]).sum(0), cp.mass[0] * cp.s0.body_qd.numpy()[0, :3].astype(np.float64)

    pf0, pb0 = momentum()
    sim.advance(200)
    sim.check_health()
    pf1, pb1 = momentum()
    p0 = (pf0 + pb0)[0]
    print(f"momentum x: fluid {pf0[0]:.6f} -> {pf1[0]:.6f}, body {pb0[0]:.6f} -> {pb1[0]:.6f} kg m/s; total drift "
          f"{(pf1 + pb1 - pf0 - pb0)[0] / p0:+.2e} of the initial")
    assert pf1[0] > 0.2 * p0  # the fluid took up momentum
    assert np.abs(pf1 + pb1 - pf0 - pb0).max() < 1e-3 * p0

    if scheme != "explicit":
        return  # (1) is a property of the shared pair terms, checked once
    # (1) exact equal and opposite at the current state (stage-0 arrays)
    solver = sim.solvers["explicit"]
    st = sim.state
    grid = solver.grid
    grid.build(st.x, solver.cell)
    nb = query_only(grid, m.device)  # the grid just built, without the solver's (stage) list
    a = wp.zeros(m.n, dtype=wp.vec3, device=m.device)
    drho = wp.zeros(m.n, dtype=float, device=m.device)
    dtt = wp.zeros(4, dtype=float, device=m.device)

    def fluid_force(active):
        rates = F.make_fluid_rates(True, int(m.params.diffusion), False, bool(m.dynamic_boundary))
        wp.launch(rates, dim=m.n, device=m.device,
                  inputs=[nb, m.params, st.x, st.v, st.rho, st.p, m.mass, m.kind, active, sim.work.mu, m.v_wall,
                          m.body_start, solver.wet], outputs=[a, drho, dtt, make_rows(m.n, 0, 1)])
        return (mass[:, None] * a.numpy()[:nf].astype(np.float64)).sum(0)

    act = st.active.numpy()
    off = act.copy()
    off[m.body_start:] = 0
    f_with = fluid_force(st.active)
    f_without = fluid_force(wp.array(off, dtype=wp.int32, device=m.device))
    wp.launch(CK.body_loads, dim=cp.nbb, device=m.device,
              inputs=[nb, m.params, st.x, st.v, st.rho, st.p, m.mass, m.kind, st.active, sim.work.mu, cp.start,
                      1],
              outputs=[cp.body_force])
    f_body = cp.body_force.numpy().astype(np.float64).sum(0)
    on_fluid = f_with - f_without
    scale = np.abs(cp.body_force.numpy()).sum()
    print(f"force on body {f_body}, minus force on fluid from it {-on_fluid}, scale {scale:.3e} N")
    assert np.abs(f_body + on_fluid).max() < 1e-4 * scale


# (label, tile thickness b [m], height [m], friction, expected status): hydrostatic load of a column
# H = 0.1 m on a slab W = 0.06 m: F = rho g W H^2 / 2 = 2.94 N at H/3 above the base.
# status: the bit mask of lavastruct/motion.py; "slid" = the slid bit without toppled, "toppled" = the toppled
# bit (a toppling tile's COM also moves sideways), "in_place" = no bit
SLIDE_CASES = [
    ("holds", 0.04, 0.12, 0.6, "in_place"),   # F / (mu m g) = 0.69, F H/3 / (m g b/2) = 0.69
    ("slides", 0.04, 0.12, 0.2, "slid"),      # F / (mu m g) = 2.08, tipping ratio 0.69
    ("topples", 0.02, 0.16, 0.8, "toppled"),  # F / (mu m g) = 0.78, tipping ratio 2.08
]


@pytest.mark.parametrize("label,b,ht,mu,expected", SLIDE_CASES, ids=[c[0] for c in SLIDE_CASES])
def test_resting_tile_slides_or_topples_only_beyond_statics(label, b, ht, mu, expected):
    """A resting tile (density 2500 kg/m^3) holding back a column of depth H = 0.1 m: it slides
    only when F > mu m g and topples only when F H/3 > m g b/2 (statics of a block on a plane;
    no uplift: nothing under the tile). Newton XPBD contacts with the tank (static shapes),
    friction mu for tile and ground (Newton averages them). 0.15 s at c0 = 8 m/s: a sliding tile
    moves (F - mu m g) / m t^2 / 2 = 2.4 cm (threshold dp/2), a toppling one tilts ~8 deg
    (threshold 5 deg); a holding one may creep by XPBD's friction drift ~ (F/m) dt_sub t = 0.1 mm."""
    dp, H, rho_s = 0.01, 0.1, 2500.0
    wy = 6 * dp
    x0 = 0.1
    sc = column_in_tank(dp, 0.1, H, 0.2, nu=0.01, fluid_width=x0, tank_width=0.26,
                        solver={"t_end": 0.15, "c0": 8.0})
    sc["body"] = [{"name": "tile", "type": "box", "size": [b, wy, ht], "position": [x0 + b / 2, wy / 2, ht / 2],
                   "mode": "resting", "density": rho_s, "friction": mu}]
    sc["coupling"] = {"ground_friction": mu, "topple_angle": 5.0}
    sim = Simulation(scene_from_dict(sc), DEVICE)
    cp = sim.coupling
    m = cp.mass[0]
    F_ref = RHO * G * wy * H**2 / 2
    F_early = []
    while sim.time() < 0.15:
        sim.advance(25)
        sim.check_health()
        r = cp.sync_rows(sim.time())
        if sim.time() < 0.03:
            F_early.append(r["force"][0, 0])
    F0 = float(np.mean(F_early))
    pose = r["pose"][0]
    tilt = np.degrees(2 * np.arccos(min(1.0, abs(pose[6]))))
    dx = pose[0] - (x0 + b / 2)
    print(f"{label}: F(early) = {F0:.3f} N (rho g W H^2/2 = {F_ref:.3f}); F/(mu m g) = {F0 / (mu * m * G):.2f}, "
          f"F H/3 / (m g b/2) = {F0 * H / 3 / (m * G * b / 2):.2f}; dx = {dx * 1e3:.2f} mm, tilt = {tilt:.2f} deg, "
          f"status {int(r['status'][0])}")
    from lavastruct.motion import BIT

    st = int(r["status"][0])
    if expected == "in_place":
        assert st == 0
        assert abs(dx) < 0.5 * dp and tilt < 1.0
    if expected == "slid":
        assert st & BIT["slid"] and not st & BIT["toppled"]
        assert tilt < 5.0 and dx > 0.5 * dp
    if expected == "toppled":
        assert st & BIT["toppled"]


def _periodic_block_scene(**extra):
    dp = 0.01
    L = 12 * dp
    sc = {"name": "periodic_block", "gravity": [0.0, 0.0, 0.0],
          "domain": {"lo": [0.0, 0.0, 0.0], "hi": [L, 6 * dp, L], "periodic": ["x", "y", "z"]},
          "solver": {"dp": dp, "t_end": 0.012, "c0": 1.0},
          "material": {"density": RHO, "viscosity": {"law": "constant", "nu": 0.002}},
          "fluid": [{"type": "box", "lo": [0.0, 0.0, 0.0], "hi": [L, 6 * dp, L], "hydrostatic": False}],
          "body": [{"name": "block", "type": "box", "size": [4 * dp, 6 * dp, 4 * dp],
                    "position": [L / 2, 3 * dp, L / 2], "density": RHO, "mode": "free", "velocity": [0.05, 0.0, 0.0]}],
          "coupling": {"static_shapes": False},
          "output": {"interval": 0.004}}
    return merge(sc, extra)


def test_run_file_body_layout(tmp_path):
    """The /bodies layout of README.md ("Rigid bodies"), which the load report reads: static
    attributes and datasets, one row per host sync, per-frame body_p / body_force / body_pose;
    the per-particle forces of a frame sum to the body force of the same sync; the impulse is
    the device-side sum of F dt over every step."""
    import json

    import h5py

    sim = Simulation(scene_from_dict(_periodic_block_scene()), DEVICE)
    sim.run(tmp_path, progress=False)
    with h5py.File(tmp_path / "result.h5", "r") as f:
        g = f["bodies"]
        assert json.loads(g.attrs["names"]) == ["block"]
        nbb = int(g.attrs["n_body_particles"])
        b = g["block"]
        assert b.attrs["kind"] == "floating" and b.attrs["mode"] == "free"
        assert b.attrs["mass"] == pytest.approx(RHO * 0.04 * 0.06 * 0.04)
        assert b.attrs["com0"] == pytest.approx([0.06, 0.03, 0.06])
        assert b.attrs["half_extents"] == pytest.approx([0.02, 0.03, 0.02])
        assert b.attrs["bounds"].shape == (2, 3) and b.attrs["base_axis"] == pytest.approx([0, 1, 0])
        n = int(b.attrs["n_particles"])
        assert b["particle_index"].shape == (n,) and b["x_local"].shape == (n, 3) and n == nbb
        assert b["normal_local"].shape == (n, 3) and b["depth"].shape == (n,)
        K = f["diagnostics/t"].shape[0] + 1  # + the row at t = 0
        for name, shape in (("t", (K,)), ("force", (K, 3)), ("torque_com", (K, 3)), ("torque_base", (K, 3)),
                            ("p_max", (K,)), ("impulse", (K, 3)), ("pose", (K, 7)), ("velocity", (K, 6)),
                            ("status", (K,)), ("force_mean", (K, 3)), ("torque_com_mean", (K, 3)),
                            ("torque_base_mean", (K, 3)), ("interval", (K,)), ("force_peak", (K, 3)),
                            ("t_peak", (K,))):
            assert b[name].shape == shape, name
        assert f.attrs["format_version"] == 2
        assert "bodies_wall" not in f                 # a floating block only: no wall of tiles
        assert b["t"][0] == 0.0 and np.all(np.diff(b["t"][()]) > 0)
        # interval records (format 2): the first row is zeros; after it, force_mean * interval is the
        # impulse gained over the interval. Both are float32 sums of the same F dt per step (float64 sum
        # of dt), so they agree to float32 rounding: each of the n steps of an interval rounds the running
        # sums by at most eps32/2 of their size, |diff| <= n eps32 (|J_k| + |J_k-1|) per component.
        t, J, Fm = b["t"][()], b["impulse"][()], b["force_mean"][()]
        T, Fp, tp = b["interval"][()], b["force_peak"][()], b["t_peak"][()]
        assert not Fm[0].any() and T[0] == 0.0 and not Fp[0].any() and tp[0] == 0.0
        n_steps = np.diff(np.concatenate([[0], f["diagnostics/step"][()]]))
        assert len(n_steps) == K - 1 and np.all(n_steps >= 1)
        eps = float(np.finfo(np.float32).eps)
        diff = np.abs(Fm[1:] * T[1:, None] - np.diff(J, axis=0))
        tol = n_steps[:, None] * eps * (np.abs(J[1:]) + np.abs(J[:-1])) + 1e-12
        print(f"interval mean vs impulse: max |diff| {diff.max():.3e} N s, max diff/tol {(diff / tol).max():.3f}")
        assert np.all(diff <= tol)
        assert T[1:] == pytest.approx(np.diff(t), rel=1e-9)          # sum of dt = the row spacing
        # the every-step peak is one of the interval's steps: within it, at least the last step's and
        # the mean's magnitude
        assert np.all((tp[1:] > t[:-1]) & (tp[1:] < t[1:]))
        Fp_mag = np.linalg.norm(Fp[1:], axis=1)
        assert np.all(Fp_mag >= np.linalg.norm(b["force"][1:], axis=1) * (1 - 1e-6))
        assert np.all(Fp_mag >= np.linalg.norm(Fm[1:], axis=1) * (1 - 1e-6))
        assert np.allclose(np.linalg.norm(b["pose"][:, 3:], axis=1), 1.0, atol=1e-5)
        frames = sorted(f["frames"].keys())
        last = f["frames"][frames[-1]]
        assert last["body_p"].shape == (nbb,) and last["body_force"].shape == (nbb, 3)
        assert last["body_pose"].shape == (1, 7)
        # a frame is written at a sync: its per-particle forces add up to that row's force
        k = int(np.argmin(np.abs(b["t"][()] - last.attrs["t"])))
        assert last["body_force"][()].astype(np.float64).sum(0) == pytest.approx(b["force"][k], rel=1e-4, abs=1e-9)
        # the block is decelerated by the fluid: impulse along -x, equal to the momentum it lost
        dp_body = b.attrs["mass"] * (b["velocity"][-1, 0] - b["velocity"][0, 0])
        assert b["impulse"][-1, 0] < 0
        assert b["impulse"][-1, 0] == pytest.approx(dp_body, rel=1e-3)
        last_pose, last_vel, t_last = b["pose"][-1], b["velocity"][-1], b["t"][-1]
    # the checkpoint (the last frame's state) keeps the body state of that sync
    with h5py.File(tmp_path / "checkpoint.h5", "r") as f:
        assert f.attrs["t"] == pytest.approx(t_last)
        c = f["bodies"]
        assert c["pose"][0] == pytest.approx(last_pose, abs=1e-6)
        assert c["body_qd"][0] == pytest.approx(last_vel, abs=1e-7)
        assert c["body_q"].shape == (1, 7) and c["F_app"].shape == (1, 3) and c["released"].shape == (1,)
        for name, shape in (("sum_F", (1, 3)), ("sum_dt", (1,)), ("peak_F", (1, 3)), ("peak_t", (1,)),
                            ("wall_peak_F", (1, 3))):
            assert c[name].shape == shape, name


def test_body_scene_errors():
    """A missing mesh file or a bad body key: the loader's clear message (exit code 2 in the CLI)."""
    from lavastruct.errors import SceneError

    with pytest.raises(SceneError, match=r"body\[0\].file: mesh file 'no_such_tile.stl' not found"):
        scene_from_dict(_periodic_block_scene(body=[{"name": "t", "type": "mesh", "file": "no_such_tile.stl",
                                                     "density": 2000.0}]))
    with pytest.raises(SceneError, match=r"body\[0\].densty: unknown key"):
        scene_from_dict(_periodic_block_scene(body=[{"name": "t", "type": "box", "size": [0.04, 0.06, 0.04],
                                                     "densty": 2000.0}]))
    with pytest.raises(SceneError, match=r"body\[0\]: give exactly one of density"):
        scene_from_dict(_periodic_block_scene(body=[{"name": "t", "type": "box", "size": [0.04, 0.06, 0.04]}]))
    with pytest.raises(SceneError, match=r"body\[0\].mode: expected one of"):
        scene_from_dict(_periodic_block_scene(body=[{"name": "t", "type": "box", "size": [0.04, 0.06, 0.04],
                                                     "density": 1.0, "mode": "glued"}]))


@pytest.mark.parametrize("relaxation,stable", [(1.0, False), (0.3, True)], ids=["w1-unstable", "w0.3-stable"])
def test_added_mass_stability_limit(relaxation, stable):
    """The staggered exchange's bound (coupling/newton_coupling.py, README): stable for
    rho_s / rho_f > w C2 h / (2 L) = 0.02 w here (C2 = 0.25, h = 1.3 dp, L = 8 dp). A box of
    density ratio 0.01, released 1 dp too deep: without relaxation (bound 0.02) it blows up
    within 0.03 s (body speed above 1 m/s; observed ~5 m/s); with w = 0.3 (bound 0.006) it rises
    smoothly (the free rise is below 0.2 m/s in that time)."""
    sc, g = _floating_scene(0.01, 0.03, nu=0.01, t_end=0.03, relaxation=relaxation)
    sim = Simulation(scene_from_dict(sc), DEVICE)
    cp = sim.coupling
    vmax = 0.0
    while sim.time() < 0.03:
        sim.advance(10)
        v = cp.s0.body_qd.numpy()[0, :3]
        vmax = max(vmax, float(np.linalg.norm(v)) if np.isfinite(v).all() else np.inf)
    print(f"density ratio 0.01, w = {relaxation}: max body speed {vmax:.4f} m/s")
    if stable:
        assert vmax < 0.2
    else:
        assert vmax > 1.0


def test_stokes_settling_in_a_periodic_array():
    """Stokes settling of a free sphere (a = 4 dp, rho_s / rho_f = 3, nu = 1 m^2/s, Re ~ 1e-4)
    in a fully periodic cube of side L = 6 a: a simple cubic array sedimenting (Hasimoto 1959,
    J. Fluid Mech. 5:317; series of Sangani & Acrivos 1982, Int. J. Multiphase Flow 8:343):

        D = 6 pi mu a K U,  K = 1 / (1 - 1.7601 phi^(1/3) + phi - 1.5593 phi^2 + 3.9799 phi^(8/3)),

    U the superficial velocity of the fluid relative to the sphere (fluid volume / L^3 times the
    mean relative velocity), phi = 4/3 pi a^3 / L^3 = 0.0194, K = 1.831: the periodic images are
    this test's walls (references.md gives the tube correction; the tube's hydrostatic column
    is a GPU validation, benchmarks/stokes_settling.py). The sphere carries its buoyant weight
    W = (rho_s - rho_f) V g as an external force and everything a uniform counter-acceleration
    W / (M_f + m_s) (the mean pressure gradient of a sedimenting array), so the total momentum
    stays zero. Checked: at steady state the fluid force on the sphere balances its drive
    (within 2%), and U against D / (6 pi mu a K) within the issue's 10%, over the last 0.01 s
    of 0.03 s (relaxation: sphere ~0.7 ms, viscous L^2 / (4 pi^2 nu) = 1.5 ms, compressive
    nu / c0^2 = 4.4 ms).

    Density diffusion is off: its steady mass flux, delta h c0 grad(rho) ~ delta h p / (c0 a),
    distorts the Stokes pressure by delta nu / (c0 a) ~ 0.2 here (the periodic fixed sphere of
    benchmarks/sphere_drag_periodic.py lost half its pressure drag with it, RESULTS.md); at
    Re << 1 viscosity damps the acoustic noise it is meant for.
    Measured: U / U_ref = 1.048, fluid force / drive = 1.0003 (99 s on the CPU). The fixed sphere
    of the benchmark gives 1.053 (RESULTS.md); it was 1.30 while the fluid lattice kept dp/2 from
    the body surface (a void 0.5 dp thick on average around the sphere)."""
    dp, a, L, nu, rho_s = 0.01, 0.04, 0.24, 1.0, 3000.0
    vs = 4 / 3 * np.pi * a**3
    w = (rho_s - RHO) * vs * G
    m_s, m_f = rho_s * vs, RHO * (L**3 - vs)
    g_up = w / (m_f + m_s)
    sc = periodic_sphere_scene(dp, a, L, nu, rho_s, "free", [0.0, 0.0, g_up], 15.0, external_force=[0.0, 0.0, -w],
                               solver={"t_end": 0.03, "density_diffusion": "none"})
    sim = Simulation(scene_from_dict(sc), DEVICE)
    cp = sim.coupling
    K = drag_factor(a, L)
    drive = w - cp.mass[0] * g_up  # external force + gravity on the sphere [N], downwards
    rows = []
    while sim.time() < 0.03:
        sim.advance(10)
        sim.check_health()
        r = cp.sync_rows(sim.time())
        vz = float(r["velocity"][0][2])
        rows.append((sim.time(), vz, superficial_velocity(sim, L, 2, vz), float(r["force"][0][2])))
    rows = np.array(rows)
    late = rows[:, 0] >= 0.02
    U = rows[late, 2].mean()
    U_ref = drive / (6 * np.pi * RHO * nu * a * K)
    f_fluid = rows[late, 3].mean()
    print(f"settling: v_s = {rows[late, 1].mean():+.5f} m/s, U = {U:.5f}, U_ref = {U_ref:.5f} (K = {K:.3f}), "
          f"U / U_ref = {U / U_ref:.4f}; fluid force / drive = {f_fluid / drive:.4f}; "
          f"U / U_ref over time {np.round(rows[:, 2] / U_ref, 3)}")
    assert f_fluid / drive == pytest.approx(1.0, abs=0.02)
    assert U / U_ref == pytest.approx(1.0, rel=0.10)
