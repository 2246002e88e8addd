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

import lavastruct.report as L
from lavastruct.report import ReportError, make_report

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
    assert s["wall_normal_source"] == "wetted faces"        # the frames store per-particle forces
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
    assert s["wall"]["moved"] == {"slid": [], "lifted": [], "toppled": [], "released": []}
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
    assert s["wall"]["moved"] == {"slid": ["tile_r3c0"], "lifted": [], "toppled": ["tile_r3c0"],
                                  "released": ["tile_r1c0"]}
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
    assert chk is not None and chk["compared"] > 0  # the run stores body_force in its frames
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
                          ("--normal", "0,0,1", "has no horizontal part"),
                          ("--filter-ms", "0", "--filter-ms: expected a width > 0")):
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
    assert s["wall"]["moved"] == {"slid": ["tile_r1c0"], "lifted": [], "toppled": ["tile_r3c0"], "released": []}
    assert s["bodies"]["tile_r1c0"]["moved_at"] == pytest.approx(0.2)
    assert s["bodies"]["tile_r3c0"]["moved_at"] == pytest.approx(0.4)
    assert s["bodies"]["tile_r0c0"]["status_source"] == "derived from poses"


# ---- format 2: interval records, filtered peaks, motion, geometric normal (issue "Wall loads a structural
# ---- engineer can trust") ---------------------------------------------------------------------------

def _set(g, name, data):
    if name in g:
        del g[name]
    g[name] = data


def write_pulse_run(path: Path, A=1000.0, t1=0.040, D=0.004, B=300.0, dt_row=1e-3, t_end=0.1):
    """A version-2 run file of one tile (tile_r0c0, normal +x) loaded by a rectangular pulse A [N] on
    [t1, t1 + D) plus noise B sin(2 pi 5 t / dt_row) (5 periods per row: it integrates to 0 over
    every row interval, so J at the rows is the pulse's alone, J(t) = A |[0, t] & [t1, t1 + D]|).
    Rows every dt_row: impulse J, force_mean = dJ / dt_row, interval = dt_row, force_peak = the
    largest |f| in the interval (A + B inside the pulse, B outside), the last-step rows `force`
    aliased by +-B; /bodies_wall the same (one tile)."""
    write_run(path, cols=1, rows=1, with_frames=False)
    K = int(round(t_end / dt_row)) + 1
    t = np.arange(K) * dt_row
    t2 = t1 + D
    Jx = A * np.clip(np.minimum(t, t2) - t1, 0.0, None)
    J = np.zeros((K, 3))
    J[:, 0] = Jx
    Fm = np.zeros((K, 3))
    Fm[1:, 0] = np.diff(Jx) / dt_row
    T = np.concatenate([[0.0], np.full(K - 1, dt_row)])
    inside = (t - dt_row < t2) & (t > t1)               # the interval (t_k-1, t_k] meets the pulse
    Fp = np.zeros((K, 3))
    Fp[1:, 0] = np.where(inside[1:], A + B, B)
    tp = np.concatenate([[0.0], t[1:] - dt_row + dt_row / 20])   # first crest of the noise in the interval
    last = np.zeros((K, 3))
    last[:, 0] = A * ((t >= t1) & (t < t2)) + B * (-1.0) ** np.arange(K)
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 2
        g = f["bodies/tile_r0c0"]
        pose = np.zeros((K, 7))
        pose[:, :3] = g.attrs["com0"]
        pose[:, 6] = 1.0
        for name, data in (("t", t), ("force", last), ("torque_com", np.zeros((K, 3))),
                           ("torque_base", np.zeros((K, 3))), ("p_max", np.zeros(K)), ("impulse", J),
                           ("pose", pose), ("status", np.zeros(K, np.int32)), ("force_mean", Fm),
                           ("torque_com_mean", np.zeros((K, 3))), ("torque_base_mean", np.zeros((K, 3))),
                           ("interval", T), ("force_peak", Fp), ("t_peak", tp)):
            _set(g, name, data)
        w = f.create_group("bodies_wall")
        w.attrs["tiles"] = json.dumps(["tile_r0c0"])
        w["t"], w["force_peak"], w["t_peak"] = t, Fp, tp
    return t


@pytest.mark.parametrize("D", [0.004, 0.020], ids=["short_pulse", "long_pulse"])
def test_filtered_peak_of_a_rectangular_pulse_is_exact(tmp_path, D):
    """Box filter of width W = 10 ms of a pulse A on [t1, t1 + D) under noise of amplitude B = 300 N:
    the filtered series is the trapezoid A |[t - W/2, t + W/2] & [t1, t1 + D]| / W, peak A min(D, W) / W
    (400 N for D = 4 ms, A for D = 20 ms); impact (10% of that peak) from t1 - W/2 + 0.1 r to
    t1 + D + W/2 - 0.1 r (r = min(D, W): the trapezoid's ramp), its impulse A D; the raw peak is the
    every-step peak A + B. The rows resolve the trapezoid's corners (on rows, 1 ms apart), so every
    number is exact to float64 rounding (rel. 1e-9)."""
    A, B, t1, W = 1000.0, 300.0, 0.040, 0.010
    run = tmp_path / "run"
    write_pulse_run(run / "result.h5", A=A, t1=t1, D=D, B=B)
    rep = make_report(run, figures=False, progress=False, filter_ms=10.0)
    s = rep.summary
    r = min(D, W)
    peak = A * r / W
    t_start, t_end = t1 - W / 2 + 0.1 * r, t1 + D + W / 2 - 0.1 * r
    for where in (s["bodies"]["tile_r0c0"], s["wall"]):
        fp, imp, raw = where["filtered_peak"], where["impact"], where["raw_peak"]
        print(f"D = {D * 1e3:.0f} ms: filtered peak {fp['normal']:.6g} N (analytic {peak:.6g}), impact "
              f"{imp['t_start']:.6g}..{imp['t_end']:.6g} s (analytic {t_start:.6g}..{t_end:.6g}), impulse "
              f"{imp['impulse_normal']:.6g} N s (A D = {A * D:.6g}), raw peak {raw['normal']:.6g} N")
        assert fp["normal"] == pytest.approx(peak, rel=1e-9)
        assert t1 + D - W / 2 - 1e-9 <= fp["t"] <= t1 + W / 2 + 1e-9 if D < W else \
            t1 + W / 2 - 1e-9 <= fp["t"] <= t1 + D - W / 2 + 1e-9
        assert imp["t_start"] == pytest.approx(t_start, rel=1e-9)
        assert imp["t_end"] == pytest.approx(t_end, rel=1e-9)
        assert imp["duration"] == pytest.approx(D + W - 0.2 * r, rel=1e-9)
        assert imp["impulse_normal"] == pytest.approx(A * D, rel=1e-9)
        assert imp["mean_normal_force"] == pytest.approx(A * D / (D + W - 0.2 * r), rel=1e-9)
        assert raw["normal"] == pytest.approx(A + B, rel=1e-12) and raw["magnitude"] == pytest.approx(A + B)
    # the last-step rows alias the noise; the interval means do not: loads.csv carries the means
    rows = [x for x in read_csv(run / "loads.csv")]
    Fx = np.array([float(x["Fx"]) for x in rows])
    assert np.abs(Fx).max() == pytest.approx(A, rel=1e-9)          # the pulse's 1 ms means, no noise
    assert s["load_series"].startswith("interval means")
    f = s["filter"]
    assert f["width_s"] == pytest.approx(W) and f["first_zero_hz"] == pytest.approx(100.0)
    assert f["half_power_hz"] == pytest.approx(44.29) and "PROVERBS" in f["practice"]
    assert set(s["design_use"]) == {"quasi_static_design_load", "dynamic_check", "upper_bound_only"}


def test_interval_mean_equals_impulse_difference(tmp_path):
    """(sum F dt) / (sum dt) x (sum dt) against the impulse difference over the interval, with the
    device's arithmetic emulated: float32 running sums of F dt (one per step, 10 steps per row, the
    impulse never reset, the interval sum reset at each row). They agree to float32 rounding: each
    addition rounds by <= eps32/2 of the running sum, so |diff| <= n eps32 (|J_k| + |J_k-1|) with n = 10
    steps per row; the report's check finds the same, and loads.csv carries the means."""
    run = tmp_path / "run"
    write_pulse_run(run / "result.h5")
    rng = np.random.default_rng(7)
    K, n, dt = 40, 10, np.float32(1e-4)
    J = np.zeros(3, np.float32)
    rows_J, rows_S = [np.zeros(3)], [np.zeros(3)]
    for _ in range(K - 1):
        S = np.zeros(3, np.float32)
        for _ in range(n):
            f = (rng.normal(size=3) * 500.0 + [2000.0, 10.0, -50.0]).astype(np.float32)
            J = (J + f * dt).astype(np.float32)
            S = (S + f * dt).astype(np.float32)
        rows_J.append(J.astype(np.float64))
        rows_S.append(S.astype(np.float64))
    rows_J, rows_S = np.array(rows_J), np.array(rows_S)
    T = np.concatenate([[0.0], np.full(K - 1, n * float(dt))])
    Fm = np.divide(rows_S, T[:, None], out=np.zeros_like(rows_S), where=T[:, None] > 0)
    t = np.cumsum(T)
    with h5py.File(run / "result.h5", "a") as f:
        g = f["bodies/tile_r0c0"]
        for name, data in (("t", t), ("impulse", rows_J), ("force_mean", Fm), ("interval", T),
                           ("force", Fm), ("force_peak", Fm), ("t_peak", t), ("torque_com", np.zeros((K, 3))),
                           ("torque_base", np.zeros((K, 3))), ("torque_com_mean", np.zeros((K, 3))),
                           ("torque_base_mean", np.zeros((K, 3))), ("p_max", np.zeros(K)),
                           ("status", np.zeros(K, np.int32)), ("pose", np.tile([1.0, 0.0, 0.25, 0, 0, 0, 1], (K, 1)))):
            _set(g, name, data)
        del f["bodies_wall"]
    eps = float(np.finfo(np.float32).eps)
    diff = np.abs(Fm[1:] * T[1:, None] - np.diff(rows_J, axis=0))
    bound = n * eps * (np.abs(rows_J[1:]) + np.abs(rows_J[:-1]))
    print(f"max |mean x interval - dJ| = {diff.max():.3e} N s, largest diff / bound = {(diff / bound).max():.3f}")
    assert np.all(diff <= bound)
    s = make_report(run, figures=False, progress=False).summary
    chk = s["checks"]["interval_mean_vs_impulse"]
    assert chk["bodies"] == 1 and chk["max_abs_diff"] == pytest.approx(diff.max(), rel=1e-6)
    assert chk["max_rel_diff_to_impulse"] <= 2 * n * eps
    rows = read_csv(run / "loads.csv")
    assert [float(x["Fx"]) for x in rows] == pytest.approx(Fm[:, 0].tolist(), rel=1e-9)


def test_lift_status_with_scene_thresholds(tmp_path):
    """Synthetic poses, no stored status: the rule of lavastruct/motion.py with the scene's
    thresholds (slide 0.02 m, lift 0.01 m, 10 deg; dp/2 = 0.025 m would miss both). A tile raised by
    0.015 m is 'lifted' (not one raised 0.005 m), a tile moved 0.022 m sideways 'slid'; loads.csv
    carries dx_h, lift, tilt, summary.json the final / max values and first times."""
    run = tmp_path / "run"
    write_run(run / "result.h5")
    with h5py.File(run / "result.h5", "a") as f:
        f.attrs["scene"] = json.dumps({"name": "synthetic_wall", "coupling": {"slide_distance": 0.02,
                                                                              "lift_distance": 0.01}})
        for nm in json.loads(f["bodies"].attrs["names"]):
            del f["bodies"][nm]["status"]
        for nm, col, steps in (("tile_r3c0", 2, [0.0, 0.0, 0.005, 0.015, 0.012]),
                               ("tile_r2c0", 2, [0.0, 0.0, 0.002, 0.005, 0.005]),
                               ("tile_r1c0", 1, [0.0, 0.01, 0.022, 0.022, 0.022])):
            pose = f[f"bodies/{nm}/pose"][()]
            pose[:, col] += steps
            f[f"bodies/{nm}/pose"][...] = pose
        pose = f["bodies/tile_r0c0/pose"][()]
        a = np.radians(4.6)                                # the top course: tilted, in place
        pose[3:, 3:7] = [np.sin(a / 2), 0.0, 0.0, np.cos(a / 2)]
        f["bodies/tile_r0c0/pose"][...] = pose
    s = make_report(run, figures=False, progress=False).summary
    th = s["motion_thresholds"]
    assert (th["slide_distance"], th["lift_distance"], th["topple_angle"]) == (0.02, 0.01, 10.0)
    assert s["wall"]["moved"] == {"slid": ["tile_r1c0"], "lifted": ["tile_r3c0"], "toppled": [], "released": []}
    b = s["bodies"]["tile_r3c0"]
    assert b["status"] == "lifted" and b["status_bits"] == 2 and b["motions"] == {"lifted": pytest.approx(0.3)}
    assert b["status_source"] == "derived from poses"
    assert b["motion"]["lift"] == {"final": pytest.approx(0.012), "max": pytest.approx(0.015),
                                   "t_max": pytest.approx(0.3)}
    assert s["bodies"]["tile_r2c0"]["moved"] == [] and s["bodies"]["tile_r1c0"]["motions"] == {
        "slid": pytest.approx(0.2)}
    assert s["bodies"]["tile_r1c0"]["motion"]["dx_h"]["max"] == pytest.approx(0.022)
    assert s["bodies"]["tile_r0c0"]["motion"]["tilt"]["final"] == pytest.approx(4.6, rel=1e-9)
    rows = read_csv(run / "loads.csv")
    assert list(rows[0])[-3:] == ["dx_h", "lift", "tilt"]
    last = {x["tile"]: x for x in rows if abs(float(x["t"]) - 0.4) < 1e-12}
    assert float(last["tile_r3c0"]["lift"]) == pytest.approx(0.012) and float(last["tile_r3c0"]["dx_h"]) == 0.0
    assert float(last["tile_r0c0"]["tilt"]) == pytest.approx(4.6, rel=1e-9)
    # a version-2 file's stored mask is used as is (bit 2 = lifted), no re-derivation
    with h5py.File(run / "result.h5", "a") as f:
        f.attrs["format_version"] = 2
        f["bodies/tile_r2c0"]["status"] = np.array([0, 0, 0, 2, 3], np.int32)
    s = make_report(run, figures=False, progress=False).summary
    b = s["bodies"]["tile_r2c0"]
    assert b["status_source"] == "run" and b["moved"] == ["slid", "lifted"] and b["status"] == "lifted"
    assert b["motions"] == {"lifted": pytest.approx(0.3), "slid": pytest.approx(0.4)}


def test_status_kernel_matches_the_report_rule():
    """The body_status kernel (run) and motion.status_from_poses (report, version-1 fallback) apply
    the same rule with the same thresholds and bits: on 200 random poses (COM moves up to 4 cm, tilts
    up to 25 deg) every bit agrees, except within 1e-5 of a threshold (float32 on the device)."""
    wp = pytest.importorskip("warp")
    from lavastruct.coupling import kernels as CK
    from lavastruct.motion import BIT, motion_series, status_from_poses, thresholds

    rng = np.random.default_rng(3)
    N = 200
    th = thresholds(0.0, 0.01, 10.0, dp=0.04)                 # slide dp/2 = 0.02 m, lift 0.01 m
    c0 = np.array([1.0, 0.5, 0.25])
    axis0 = rng.normal(size=3)
    axis0 /= np.linalg.norm(axis0)
    q0 = np.concatenate([axis0 * np.sin(0.3), [np.cos(0.3)]])    # a rotated initial orientation
    ax = rng.normal(size=(N, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    ang = np.radians(rng.uniform(0.0, 25.0, N))
    dq = np.concatenate([ax * np.sin(ang / 2)[:, None], np.cos(ang / 2)[:, None]], axis=1)

    def qmul(a, b):
        (x1, y1, z1, w1), (x2, y2, z2, w2) = a, b
        return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])

    q = np.array([qmul(d, q0) for d in dq])
    c = c0 + rng.uniform(-0.04, 0.04, (N, 3))
    pose = np.concatenate([c, q], axis=1)
    dev = "cpu"
    body_q = wp.array([wp.transform(wp.vec3(*p[:3]), wp.quat(*p[3:])) for p in pose], dtype=wp.transform, device=dev)
    status = wp.zeros(N, dtype=wp.int32, device=dev)
    wp.launch(CK.body_status, dim=N, device=dev,
              inputs=[body_q, wp.zeros(N, dtype=wp.vec3, device=dev),
                      wp.array(np.tile(c0, (N, 1)).astype(np.float32), dtype=wp.vec3, device=dev),
                      wp.array(np.tile(q0, (N, 1)).astype(np.float32), dtype=wp.quat, device=dev),
                      wp.vec3(0.0, 0.0, 1.0), th.slide_distance, th.lift_distance,
                      float(np.cos(np.radians(th.topple_angle))), wp.zeros(N, dtype=wp.int32, device=dev)],
              outputs=[status])
    got = status.numpy()
    want = np.array([status_from_poses(p[None], th, com0=c0, quat0=q0)[0] for p in pose])
    m = motion_series(pose, com0=c0, quat0=q0)
    near = {BIT["slid"]: np.abs(m["dx_h"] - th.slide_distance) < 1e-5,
            BIT["lifted"]: np.abs(m["lift"] - th.lift_distance) < 1e-5,
            BIT["toppled"]: np.abs(m["tilt"] - th.topple_angle) < 1e-3}
    for bit, skip in near.items():
        assert np.array_equal((got & bit)[~skip] != 0, (want & bit)[~skip] != 0), bit
    print("bits set (kernel):", {name: int(((got & b) != 0).sum()) for name, b in BIT.items()})
    assert all(((got & b) != 0).sum() > 10 for b in (BIT["slid"], BIT["lifted"], BIT["toppled"]))


def _rotate_wall(path: Path, theta: float):
    """Turn every tile of a write_run file about z by theta (its orientation at every row; the COMs
    stay: only the orientation enters the normal), and add a sideways spike to the forces."""
    with h5py.File(path, "a") as f:
        for nm in json.loads(f["bodies"].attrs["names"]):
            g = f["bodies"][nm]
            pose = g["pose"][()]
            pose[:, 3:7] = [0.0, 0.0, np.sin(theta / 2), np.cos(theta / 2)]
            g["pose"][...] = pose
            F = g["force"][()]
            F[2, 1] += 5.0 * np.abs(F[:, 0]).max()          # a sideways spike at one row
            g["force"][...] = F
        for k in f["frames"]:
            bf = f["frames"][k]["body_force"][()]
            bf[:, 1] += 0.3 * np.abs(bf[:, 0]).max()          # and in the particle forces (direction only)
            f["frames"][k]["body_force"][...] = bf


def test_geometric_wall_normal_is_exact(tmp_path):
    """A wall of 3 x 4 tiles turned 30 deg about z: the wetted faces give n = (cos 30, sin 30, 0)
    to 1e-12 whatever the direction of the forces (a sideways spike turns the mean-force guess
    away); without per-particle forces, the thinnest axis of the bounding box, pointed away from the
    scene's fluid box (either side); with neither, the mean force direction."""
    theta = np.radians(30.0)
    run = tmp_path / "run"
    write_run(run / "result.h5", cols=3, rows=4, W=1.5, tile_h=0.5)
    _rotate_wall(run / "result.h5", theta)
    r = L.read_run(run)
    n, src = L.wall_normal(r)
    print(f"geometric normal {n}, source {src}")
    assert src == "wetted faces"
    assert n == pytest.approx([np.cos(theta), np.sin(theta), 0.0], abs=1e-12)
    total = sum(b.load().sum(axis=0) for b in r.bodies)
    guess = total[:2] / np.linalg.norm(total[:2])
    assert abs(guess[1]) > 0.1                                   # the force guess would be off by degrees
    s = make_report(run, figures=False, progress=False).summary
    assert s["wall_normal_source"] == "wetted faces" and s["wall_normal"] == pytest.approx(n.tolist(), abs=1e-9)
    # no per-particle forces: the bounding box (x-extent 0.1 m vs y 1.5 m) away from the fluid
    run2 = tmp_path / "run2"
    write_run(run2 / "result.h5", cols=3, rows=4, W=1.5, tile_h=0.5)
    with h5py.File(run2 / "result.h5", "a") as f:
        for k in f["frames"]:
            del f["frames"][k]["body_force"]
        for side, want in (([-1.0, -0.75, 0.0], [0.0, 0.75, 2.0]), ([1.5, -0.75, 0.0], [3.0, 0.75, 2.0])):
            f.attrs["scene"] = json.dumps({"name": "w", "fluid": [{"type": "box", "lo": side, "hi": want}]})
            f.flush()
            n2, src2 = L.wall_normal(L.read_run(run2))
            assert src2 == "bounding box away from the fluid"
            assert n2 == pytest.approx([1.0 if side[0] < 0 else -1.0, 0.0, 0.0], abs=1e-15)
        f.attrs["scene"] = json.dumps({"name": "w"})
    n3, src3 = L.wall_normal(L.read_run(run2))
    assert src3 == "mean force direction" and n3 == pytest.approx([1.0, 0.0, 0.0])
