"""`lavastruct report RUN`: loads read back from stored results (issue 6).

Synthetic run files follow the result.h5 contract of README "Output layout": a wall of tiles
under hydrostatic load, for which the report's numbers are known exactly
(shared/notes/references.md, "Hydrostatics on a wall"):
  tile spanning depths d1..d2, width W: F = rho g W (d2^2 - d1^2) / 2;
  whole wall of wetted height H: F = rho g W H^2 / 2 acting H/3 above the base.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from lavastruct.report import ReportError, loads as L, make_report

ROOT = Path(__file__).resolve().parents[1]
RHO, G = 2700.0, 9.81
H_FLUID = 2.0          # wetted height [m]
THICK = 0.1            # tile thickness along the normal [m]
X_FACE = 1.0           # wall mid-plane x [m]; fluid on -x, normal +x


def tile_load(W, z1, z2, H=H_FLUID):
    """Hydrostatic force on a tile spanning heights z1..z2 (depths H - z2..H - z1) and its
    centre of pressure height; zero above the free surface."""
    z2w = min(z2, H)
    if z2w <= z1:
        return 0.0, 0.5 * (z1 + z2)
    d1, d2 = H - z2w, H - z1
    F = RHO * G * W * (d2**2 - d1**2) / 2
    # moment about z = 0 of p(z) = rho g (H - z) over z1..z2w, per unit width
    m = RHO * G * W * ((H * z2w**2 / 2 - z2w**3 / 3) - (H * z1**2 / 2 - z1**3 / 3))
    return F, m / F


def write_run(path: Path, cols=1, rows=4, W=1.0, tile_h=0.5, scale=(0.0, 0.5, 1.0, 1.0, 1.0),
              bodies=True, status=None, with_frames=True, temperature=True, fmt="lavastruct-run",
              wet_height=H_FLUID, optional=True):
    """A run file of a wall of cols x rows box tiles (width W/cols each, height tile_h) at x = X_FACE,
    loaded hydrostatically by a column of wetted height wet_height, times scale[k] at output k."""
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.0, 0.1 * (len(scale) - 1), len(scale))
    s = np.asarray(scale, dtype=np.float64)
    K = len(t)
    dp = 0.05
    with h5py.File(path, "w") as f:
        f.attrs["format"] = fmt
        f.attrs["format_version"] = 1
        f.attrs["scene"] = json.dumps({"name": "synthetic_wall"})
        f.attrs.update(dp=dp, h=1.3 * dp, rho0=RHO)
        # fluid: a block in front of the wall, at rest, hotter at depth
        xs = np.arange(0.0, X_FACE - THICK / 2, dp) + dp / 2
        zs = np.arange(0.0, wet_height, dp) + dp / 2
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        x = np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], axis=1)
        f.attrs["n_fluid"] = len(x)
        names, specs = [], []
        wt = W / cols
        for r in range(rows):
            for c in range(cols):
                z1, z2 = r * tile_h, (r + 1) * tile_h
                y0 = -W / 2 + c * wt
                F, zcp = tile_load(wt, z1, z2, wet_height)
                names.append(f"tile_r{r}c{c}")
                specs.append(dict(z1=z1, z2=z2, yc=y0 + wt / 2, wt=wt, F=F, zcp=zcp))
        # body particles: each tile's upstream face (pressure rho g (H - z), normal -x) and its
        # downstream face (dry, normal +x), one layer at depth dp/2
        body_x, body_p0, body_n = [], [], []
        for sp in specs:
            yy = np.arange(sp["yc"] - sp["wt"] / 2, sp["yc"] + sp["wt"] / 2 - 1e-9, dp) + dp / 2
            zz = np.arange(sp["z1"], sp["z2"] - 1e-9, dp) + dp / 2
            Y, Zb = np.meshgrid(yy, zz, indexing="ij")
            zc = (sp["z1"] + sp["z2"]) / 2
            up = np.stack([np.full(Y.size, -THICK / 2), Y.ravel() - sp["yc"], Zb.ravel() - zc], 1)
            down = up * np.array([-1.0, 1.0, 1.0])
            body_x.append(np.concatenate([up, down]))
            body_n.append(np.concatenate([np.tile([-1.0, 0, 0], (len(up), 1)), np.tile([1.0, 0, 0], (len(up), 1))]))
            body_p0.append(np.concatenate([RHO * G * np.clip(wet_height - Zb.ravel(), 0, None), np.zeros(len(up))]))
        p_all = np.concatenate(body_p0)
        f_all = np.zeros((len(p_all), 3))
        f_all[:, 0] = p_all * dp * dp          # midpoint rule: exact for the linear pressure
        if with_frames:
            fr = f.create_group("frames")
            for k in range(K):
                g = fr.create_group(f"{k:06d}")
                g.attrs.update(t=t[k], step=10 * k, dt=1e-3)
                g["x"] = x.astype(np.float32)
                g["v"] = np.zeros_like(x, dtype=np.float32)
                g["rho"] = np.full(len(x), RHO, np.float32)
                g["p"] = (RHO * G * (wet_height - x[:, 2])).astype(np.float32)
                g["active"] = np.ones(len(x), np.int8)
                if temperature:
                    g["T"] = (1100.0 + 100.0 * (wet_height - x[:, 2]) + 50.0 * k).astype(np.float32)
                if optional:
                    g["body_p"] = (p_all * s[k]).astype(np.float32)
                    g["body_force"] = (f_all * s[k]).astype(np.float32)
        if not bodies:
            return t, specs
        bg = f.create_group("bodies")
        bg.attrs["names"] = json.dumps(names)
        offset = 0
        for i, (nm, sp) in enumerate(zip(names, specs)):
            g = bg.create_group(nm)
            zc = (sp["z1"] + sp["z2"]) / 2
            com0 = np.array([X_FACE, sp["yc"], zc])
            g.attrs.update(kind="tile", mode="fixed", mass=2400.0 * THICK * sp["wt"] * tile_h)
            g.attrs["com0"] = com0
            g.attrs["half_extents"] = np.array([THICK / 2, sp["wt"] / 2, tile_h / 2])
            g.attrs["base_point"] = np.array([X_FACE + THICK / 2, sp["yc"], sp["z1"]])
            g.attrs["base_axis"] = np.array([0.0, 1.0, 0.0])
            force = np.zeros((K, 3))
            force[:, 0] = sp["F"] * s
            g["t"] = t
            g["force"] = force
            g["torque_com"] = np.cross(np.array([-THICK / 2, 0.0, sp["zcp"] - zc]), force)
            if optional:
                g["torque_base"] = np.cross(np.array([-THICK, 0.0, sp["zcp"] - sp["z1"]]), force)
                g["p_max"] = RHO * G * max(wet_height - sp["z1"], 0.0) * s
                J = np.zeros((K, 3))
                J[1:] = np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(t)[:, None], axis=0)
                g["impulse"] = J
                g["status"] = np.zeros(K, np.int32) if status is None or i not in status else status[i]
                g["particle_index"] = np.arange(offset, offset + len(body_x[i]))
                g["x_local"] = body_x[i].astype(np.float32)
                g["normal_local"] = body_n[i].astype(np.float32)
                g["depth"] = np.full(len(body_x[i]), dp / 2, np.float32)
            pose = np.zeros((K, 7))
            pose[:, :3] = com0
            pose[:, 6] = 1.0
            g["pose"] = pose
            offset += len(body_x[i])
    return t, specs


def read_csv(p):
    with open(p, newline="") as fh:
        return list(csv.DictReader(fh))


def cli(*args):
    return subprocess.run([sys.executable, "-m", "lavastruct", "report", *map(str, args), "--no-progress"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


# ---- the hydrostatic wall -----------------------------------------------------------------------

def test_hydrostatic_wall_totals_exact(tmp_path):
    """Total normal force rho g W H^2/2 and height of application H/3, per-tile forces
    rho g W (d2^2 - d1^2)/2 and base overturning moment rho g W H^3/6: rel. tol 1e-9 (exact input)."""
    run = tmp_path / "run"
    write_run(run / "result.h5", cols=2, rows=5, W=1.0, tile_h=0.5)   # wall 2.5 m tall, top tiles dry
    rep = make_report(run, figures=False, progress=False)
    s = json.loads((run / "summary.json").read_text())
    assert s == rep.summary
    W, H = 1.0, H_FLUID
    F_ref = RHO * G * W * H**2 / 2            # 52.97 kN (references.md example)
    M_ref = RHO * G * W * H**3 / 6            # 35.32 kN m
    assert F_ref == pytest.approx(52974.0, rel=1e-4) and M_ref == pytest.approx(35316.0, rel=1e-4)
    pk = s["wall"]["peak_resultant"]
    assert pk["normal"] == pytest.approx(F_ref, rel=1e-9)
    assert pk["magnitude"] == pytest.approx(F_ref, rel=1e-9)
    assert pk["t"] == pytest.approx(0.2)      # first frame at full load (ties: the first)
    assert pk["height_of_application"] == pytest.approx(H / 3, rel=1e-9)
    assert pk["moment_base"] == pytest.approx(M_ref, rel=1e-9)
    assert s["wall"]["max_overturning_moment"]["value"] == pytest.approx(M_ref, rel=1e-9)
    assert s["wall_normal"] == pytest.approx([1.0, 0.0, 0.0])
    assert s["wall_normal_source"] == "mean force direction"
    assert s["times"] == 5 and s["frames"] == 5 and s["t_end"] == pytest.approx(0.4)
    assert s["wall"]["base_z"] == pytest.approx(0.0, abs=1e-12)
    for r in range(5):
        for c in range(2):
            b = s["bodies"][f"tile_r{r}c{c}"]
            z1, z2 = 0.5 * r, 0.5 * (r + 1)
            d1, d2 = max(H - z2, 0.0), max(H - z1, 0.0)
            assert b["peak_normal_force"]["value"] == pytest.approx(RHO * G * (W / 2) * (d2**2 - d1**2) / 2,
                                                                    rel=1e-9, abs=1e-9)
            assert b["p_max"]["value"] == pytest.approx(RHO * G * d2, rel=1e-9, abs=1e-9)
            assert b["moved"] == [] and b["status"] == "in_place"
    # impulse of the wall over the ramp 0, 0.5, 1, 1, 1 (dt = 0.1 s, trapezoid): F_ref * 0.3 s
    assert s["wall"]["impulse"]["normal"] == pytest.approx(F_ref * 0.3, rel=1e-9)
    assert s["wall"]["moved"] == {"slid": [], "toppled": [], "released": []}
    # the unloaded first frame has no height of application, and says so with null (not NaN)
    assert s["wall"]["peak_normal"]["t"] == pytest.approx(0.2)


def test_tile_forces_sum_to_wall_total(tmp_path):
    """loads.csv rows of one time add up to the wall resultant of that time (rel. 1e-9)."""
    run = tmp_path / "run"
    write_run(run / "result.h5", cols=3, rows=4, W=1.5, tile_h=0.6, scale=(0.0, 0.3, 1.2, 0.8))
    make_report(run, figures=False, progress=False)
    rows = read_csv(run / "loads.csv")
    assert list(rows[0].keys()) == list(L.CSV_COLUMNS)
    assert len(rows) == 12 * 4
    r = L.read_run(run)
    n, _ = L.wall_normal(r)
    ws = L.wall_series(r, n)
    for k, t in enumerate(ws.t):
        sel = [x for x in rows if abs(float(x["t"]) - t) < 1e-12]
        assert len(sel) == 12
        tot = np.array([[float(x[c]) for c in ("Fx", "Fy", "Fz")] for x in sel]).sum(axis=0)
        assert tot == pytest.approx(ws.force[k], rel=1e-9, abs=1e-6)
    # the per-particle forces of every frame (float32) add up to the body forces: rel. 1e-6
    chk = json.loads((run / "summary.json").read_text())["checks"]["particle_force_sum"]
    assert chk["compared"] == 12 * 4 and chk["max_rel_diff"] < 1e-6
    pf = L.frame_particle_forces(run / "result.h5", r)
    for (t, sums), k in zip(pf, range(len(ws.t))):
        assert t == pytest.approx(ws.t[k])
        assert sum(sums.values()) == pytest.approx(ws.force[k], rel=1e-6, abs=1e-3)
    # and to rho g W H^2 / 2 times the frame's scale
    assert ws.normal == pytest.approx(RHO * G * 1.5 * H_FLUID**2 / 2 * np.array([0.0, 0.3, 1.2, 0.8]), rel=1e-9)
    assert ws.height[1:] == pytest.approx(H_FLUID / 3, rel=1e-9)
    assert np.isnan(ws.height[0])
    # csv moments are torque about each tile's base point: My = F (z_cp - z1)
    F, zcp = tile_load(0.5, 0.0, 0.6)
    row = next(x for x in rows if x["tile"] == "tile_r0c1" and abs(float(x["t"]) - 0.2) < 1e-12)
    assert float(row["My"]) == pytest.approx(1.2 * F * zcp, rel=1e-9)


def test_missing_optional_datasets_fall_back(tmp_path):
    """Without torque_base, p_max, impulse, status, body_p: moments from torque_com about the
    downstream bottom edge, impulse by the trapezoid rule, notes say so; totals unchanged (1e-9)."""
    run = tmp_path / "run"
    write_run(run / "result.h5", optional=False)
    rep = make_report(run, progress=False)
    s = rep.summary
    F_ref = RHO * G * 1.0 * H_FLUID**2 / 2
    assert s["wall"]["peak_resultant"]["normal"] == pytest.approx(F_ref, rel=1e-9)
    assert s["wall"]["peak_resultant"]["height_of_application"] == pytest.approx(H_FLUID / 3, rel=1e-9)
    assert s["wall"]["impulse"]["normal"] == pytest.approx(F_ref * 0.3, rel=1e-9)
    F, zcp = tile_load(1.0, 0.5, 1.0)
    assert s["bodies"]["tile_r1c0"]["max_overturning_moment"]["value"] == pytest.approx(F * (zcp - 0.5), rel=1e-9)
    assert s["bodies"]["tile_r1c0"]["p_max"] is None
    assert any("impulse integrated" in x for x in s["notes"])
    assert (run / "wall_front.png").stat().st_size > 5000


def test_moved_tiles_are_listed(tmp_path):
    run = tmp_path / "run"
    st = {3: np.array([0, 0, 1, 1, 2]), 1: np.array([0, 0, 0, 3, 3])}
    write_run(run / "result.h5", status=st)
    s = make_report(run, figures=False, progress=False).summary
    assert s["wall"]["moved"] == {"slid": ["tile_r3c0"], "toppled": ["tile_r3c0"], "released": ["tile_r1c0"]}
    assert s["bodies"]["tile_r3c0"]["status"] == "toppled"
    assert s["bodies"]["tile_r3c0"]["moved_at"] == pytest.approx(0.2)
    assert s["bodies"]["tile_r1c0"]["moved_at"] == pytest.approx(0.3)


# ---- reproducibility, no contact, errors -----------------------------------------------------

def test_report_twice_is_byte_identical(tmp_path):
    run = tmp_path / "run"
    write_run(run / "result.h5", cols=2, rows=3)
    make_report(run, progress=False)
    first = {n: (run / n).read_bytes() for n in ("loads.csv", "summary.json")}
    r = cli(run)
    assert r.returncode == 0, r.stderr
    for n, b in first.items():
        assert (run / n).read_bytes() == b, n


def test_no_contact_gives_zeros(tmp_path):
    """A dry wall: every force, moment, impulse is 0 and the height of application null."""
    run = tmp_path / "run"
    write_run(run / "result.h5", wet_height=0.0, temperature=False)
    rep = make_report(run, progress=False)
    s = rep.summary
    rows = read_csv(run / "loads.csv")
    assert len(rows) == 4 * 5
    for x in rows:
        for c in ("Fx", "Fy", "Fz", "Mx", "My", "Mz", "impulse", "p_max"):
            assert float(x[c]) == 0.0, (c, x)
    w = s["wall"]
    assert w["peak_resultant"]["magnitude"] == 0.0 and w["peak_resultant"]["height_of_application"] is None
    assert w["max_overturning_moment"]["value"] == 0.0
    assert s["wall_normal"] == pytest.approx([1.0, 0.0, 0.0])      # the thinnest tile axis
    for b in s["bodies"].values():
        assert b["peak_force"]["magnitude"] == 0.0 and b["impulse"]["magnitude"] == 0.0
    assert {p.name for p in rep.files} >= {"forces.png", "wall_front.png", "flow.png"}


@pytest.mark.parametrize("case,message", [
    ("no bodies", "has no wall or bodies"),
    ("not lavastruct", "not a lavastruct run (root attribute 'format'"),
    ("not hdf5", "not an HDF5 file"),
    ("empty dir", "no result.h5 in this directory"),
    ("no force", "/bodies/tile_r0c0 has no 'force' dataset"),
])
def test_clear_errors(tmp_path, case, message):
    run = tmp_path / "run"
    f = run / "result.h5"
    if case == "no bodies":
        write_run(f, bodies=False)
    elif case == "not lavastruct":
        write_run(f, fmt="something-else")
    elif case == "not hdf5":
        run.mkdir()
        f.write_text("not an hdf5 file\n")
    elif case == "empty dir":
        run.mkdir()
    elif case == "no force":
        write_run(f)
        with h5py.File(f, "a") as h:
            del h["bodies/tile_r0c0/force"]
    with pytest.raises(ReportError, match="no wall|not a|no result|has no"):
        make_report(run, progress=False)
    r = cli(run)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert str(f if case != "empty dir" else run) in r.stderr
    assert not (run / "loads.csv").exists()


# ---- figures --------------------------------------------------------------------------------------

def test_figures_are_png_and_non_empty(tmp_path):
    run = tmp_path / "run"
    write_run(run / "result.h5", cols=3, rows=5, W=1.5, tile_h=0.5, status={14: np.array([0, 0, 1, 1, 1])})
    rep = make_report(run, progress=False, times=[0.0, 0.4])
    names = {p.name for p in rep.files}
    assert names == {"loads.csv", "summary.json", "forces.png", "wall_front.png", "flow.png"}
    for nm in ("forces.png", "wall_front.png", "flow.png"):
        b = (run / nm).read_bytes()
        assert b[:8] == b"\x89PNG\r\n\x1a\n" and len(b) > 10_000, nm
    assert rep.figures_skipped is None
    # the pressure map keeps the wetted face (normal against n) of each tile: 10 x 10 particles of 0.05 m
    r = L.read_run(run)
    pm = L.body_pressure_peaks(r.path, r, np.array([1.0, 0.0, 0.0]))
    x, pk = pm["tile_r0c0"]
    assert len(x) == 100 and np.allclose(x[:, 0], X_FACE - THICK / 2)
    assert pk.max() == pytest.approx(RHO * G * (H_FLUID - 0.025), rel=1e-6)


def test_figures_skipped_without_matplotlib(tmp_path, monkeypatch):
    import lavastruct.report as R

    monkeypatch.delattr(R, "figures", raising=False)
    monkeypatch.setitem(sys.modules, "lavastruct.report.figures", None)
    run = tmp_path / "run"
    write_run(run / "result.h5")
    rep = make_report(run, progress=False)
    assert "matplotlib" in rep.figures_skipped
    assert {p.name for p in rep.files} == {"loads.csv", "summary.json"}


# ---- a real coupled run (issue 5's coupling): a hydrostatic column against a wall of fixed tiles ----

def _real_wall_scene(dp=0.0125, H=0.2, n_tiles=4, tile_h=0.0625, thick=0.05, width=0.1):
    from conftest import column_in_tank

    wy = 6 * dp
    sc = column_in_tank(dp, width + thick, H, n_tiles * tile_h, nu=0.05, fluid_width=width,
                        solver={"t_end": 0.15}, output={"interval": 0.025},
                        coupling={"substeps": 1, "iterations": 1})   # fixed tiles: Newton has nothing to solve
    sc["name"] = "hydrostatic_wall"
    sc["body"] = [{"name": f"tile{i}", "type": "box", "size": [thick, wy, tile_h],
                   "position": [width + thick / 2, wy / 2, (i + 0.5) * tile_h], "mode": "fixed",
                   "density": 2400.0} for i in range(n_tiles)]
    return sc, wy


@pytest.mark.slow
def test_real_hydrostatic_wall_run(tmp_path):
    """A settled column of depth H = 0.2 m against 4 fixed tiles (quasi-2D, width W = 6 dp):
    wall normal force rho g W H^2 / 2 within 3%, height of application H/3 within 5%,
    per-tile force rho g W (d2^2 - d1^2) / 2 within 3% of the wall total; tile forces add
    up to the per-particle forces of the same frame."""
    pytest.importorskip("lavastruct.coupling")
    from conftest import DEVICE
    from lavastruct.scene import scene_from_dict
    from lavastruct.simulation import Simulation

    RHO_W, H = 1000.0, 0.2
    d, W = _real_wall_scene(H=H)
    sim = Simulation(scene_from_dict(d), DEVICE)
    out = tmp_path / "run"
    sim.run(out, progress=False)
    rep = make_report(out, progress=False, figures=True)
    r = L.read_run(out)
    n, src = L.wall_normal(r)
    assert n == pytest.approx([1.0, 0.0, 0.0], abs=1e-3), src
    ws = L.wall_series(r, n)
    late = ws.t >= ws.t[-1] - 0.03                # the last 0.03 s (settled by 0.12 s, ripple < 0.2%)
    F_ref = RHO_W * G * W * H**2 / 2
    Fn = ws.normal[late].mean()
    h_app = ws.moment_base[late].mean() / Fn
    print(f"real wall: F_n = {Fn:.4f} N (ref {F_ref:.4f}), height {h_app:.4f} m (ref {H / 3:.4f})")
    assert Fn == pytest.approx(F_ref, rel=0.03)
    assert h_app == pytest.approx(H / 3, rel=0.05)
    for i, b in enumerate(b for b in r.bodies if b.is_tile):
        z1, z2 = i * 0.0625, (i + 1) * 0.0625
        d1, d2 = max(H - z2, 0.0), max(H - z1, 0.0)
        ref = RHO_W * G * W * (d2**2 - d1**2) / 2
        got = (b.force[np.isin(np.round(b.t, 12), ws.t[late])] @ n).mean()
        print(f"  {b.name}: {got:.4f} N (ref {ref:.4f})")
        assert got == pytest.approx(ref, abs=0.03 * F_ref)
    chk = rep.summary["checks"]["particle_force_sum"]
    if chk is not None:
        assert chk["max_rel_diff"] < 1e-4, chk
    assert all(b["moved"] == [] for b in rep.summary["bodies"].values())


def test_floating_bodies_only_and_cli_options(tmp_path):
    """Bodies but no tiles: per-body rows and summary, wall null; bad --normal / --times: exit 2."""
    run = tmp_path / "run"
    write_run(run / "result.h5", rows=2)
    with h5py.File(run / "result.h5", "a") as f:
        for nm in json.loads(f["bodies"].attrs["names"]):
            f["bodies"][nm].attrs["kind"] = "floating"
            f["bodies"][nm].attrs["mode"] = "free"
    r = cli(run, "--normal", "0,1,0", "--color-by", "pressure")
    assert r.returncode == 0, r.stderr
    s = json.loads((run / "summary.json").read_text())
    assert s["wall"] is None and s["wall_normal"] == [0.0, 1.0, 0.0] and s["wall_normal_source"] == "option"
    F, _ = tile_load(1.0, 0.0, 0.5)
    assert s["bodies"]["tile_r0c0"]["peak_force"]["magnitude"] == pytest.approx(F, rel=1e-9)
    assert (run / "wall_front.png").stat().st_size > 5000
    for opt, val, msg in (("--normal", "1,0", "--normal: expected three numbers"),
                          ("--times", "a,b", "--times: expected numbers"),
                          ("--normal", "0,0,1", "has no horizontal part")):
        r = cli(run, opt, val)
        assert r.returncode == 2 and msg in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_status_derived_from_poses_when_not_stored(tmp_path):
    """No status dataset: slid once the COM moved dp/2 = 0.025 m horizontally, toppled once
    tilted more than 10 degrees (the coupling's defaults), sticky."""
    run = tmp_path / "run"
    write_run(run / "result.h5")
    with h5py.File(run / "result.h5", "a") as f:
        for nm in json.loads(f["bodies"].attrs["names"]):
            del f["bodies"][nm]["status"]
        pose = f["bodies/tile_r1c0/pose"][()]
        pose[:, 0] += [0.0, 0.01, 0.03, 0.03, 0.03]
        f["bodies/tile_r1c0/pose"][...] = pose
        pose = f["bodies/tile_r3c0/pose"][()]
        a = np.radians(20.0)                      # about y at the last output
        pose[4, 3:7] = [0.0, np.sin(a / 2), 0.0, np.cos(a / 2)]
        f["bodies/tile_r3c0/pose"][...] = pose
    s = make_report(run, figures=False, progress=False).summary
    assert s["wall"]["moved"] == {"slid": ["tile_r1c0"], "toppled": ["tile_r3c0"], "released": []}
    assert s["bodies"]["tile_r1c0"]["moved_at"] == pytest.approx(0.2)
    assert s["bodies"]["tile_r3c0"]["moved_at"] == pytest.approx(0.4)
    assert s["bodies"]["tile_r0c0"]["status_source"] == "derived from poses"
