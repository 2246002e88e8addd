"""Structural loads from a stored run: read ``result.h5``, build the per-tile table and the summary.

Reads only what the run stored (README "Output layout"); never re-simulates. Every name this
module reads from the file is in the constants below, so a renamed field is a one-line change.
Optional datasets may be absent: the reader falls back (documented per field) and says so in
``Loads.notes``.

Conventions
- ``n`` is the wall normal (unit, horizontal): an option, else the direction of the time-summed
  horizontal force on the tiles, else the thinnest horizontal axis of the tiles (+x without tiles).
  The normal force of a tile is ``F . n``.
- The wall base line runs along ``a = up x n`` through the lowest tile bottom, in the tiles' mean
  mid-plane. A push along ``+n`` at height ``z`` above it gives a positive moment ``F z``; the
  height of application of the resultant is ``M_base / F_n``.
- A tile's moment (csv ``Mx, My, Mz``) is the torque about its ``base_point`` (``torque_base``);
  its overturning moment is the component along its ``base_axis``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LavastructError

# ---- names in result.h5 (one place to adapt) --------------------------------------------------
RESULT_FILE = "result.h5"
FORMAT = "lavastruct-run"
ROOT_SCENE = "scene"                       # root attr, JSON of the resolved scene
BODIES = "bodies"                          # group; attr NAMES lists the bodies in order
NAMES = "names"
A_KIND, A_MODE, A_MASS, A_COM0 = "kind", "mode", "mass", "com0"
A_HALF, A_BOUNDS = "half_extents", "bounds"
A_BASE_POINT, A_BASE_AXIS = "base_point", "base_axis"
D_T, D_FORCE = "t", "force"                # required per body
D_TORQUE_COM, D_TORQUE_BASE = "torque_com", "torque_base"
D_P_MAX, D_IMPULSE, D_POSE, D_STATUS = "p_max", "impulse", "pose", "status"
D_PARTICLE_INDEX, D_X_LOCAL = "particle_index", "x_local"
D_NORMAL_LOCAL, D_DEPTH = "normal_local", "depth"
A_FIRST_PARTICLE, A_N_PARTICLES = "first_particle", "n_particles"
FRAMES = "frames"
F_X, F_V, F_ACTIVE, F_BODY_P, F_BODY_FORCE = "x", "v", "active", "body_p", "body_force"
F_TEMPERATURE = ("T", "temperature")       # first present wins
TILE_KIND = "tile"
STATUS_NAMES = {0: "in_place", 1: "slid", 2: "toppled", 3: "released"}
MOVED = ("slid", "toppled", "released")

CSV_COLUMNS = ("t", "tile", "Fx", "Fy", "Fz", "Mx", "My", "Mz", "p_max", "impulse")
CSV_UNITS = ("s", "", "N", "N", "N", "N m", "N m", "N m", "Pa", "N s")
UP = np.array([0.0, 0.0, 1.0])


class ReportError(LavastructError):
    """The run cannot be reported on (missing file, not a lavastruct run, no bodies)."""


@dataclass
class Body:
    name: str
    kind: str
    mode: str
    mass: float | None
    com0: np.ndarray                       # (3,) [m]
    half_extents: np.ndarray | None        # (3,) [m], body frame
    base_point: np.ndarray | None          # (3,) [m]
    base_axis: np.ndarray | None           # (3,) unit
    t: np.ndarray                          # (K,) [s]
    force: np.ndarray                      # (K,3) [N]
    torque_com: np.ndarray | None          # (K,3) [N m]
    torque_base: np.ndarray | None         # (K,3) [N m]
    p_max: np.ndarray | None               # (K,) [Pa]
    impulse: np.ndarray | None             # (K,3) [N s]
    pose: np.ndarray | None                # (K,7) pos + quat xyzw
    status: np.ndarray | None              # (K,) int

    @property
    def is_tile(self) -> bool:
        return self.kind == TILE_KIND

    def com(self) -> np.ndarray:
        """(K,3) COM position over time (pose, else com0)."""
        if self.pose is not None:
            return self.pose[:, :3]
        return np.broadcast_to(self.com0, (len(self.t), 3))

    def rotation0(self) -> np.ndarray:
        return quat_to_matrix(self.pose[0, 3:7]) if self.pose is not None and len(self.pose) else np.eye(3)


@dataclass
class Run:
    path: Path
    attrs: dict
    scene: dict
    bodies: list[Body]
    n_frames: int
    notes: list[str] = field(default_factory=list)


def quat_to_matrix(q) -> np.ndarray:
    x, y, z, w = (float(c) for c in q)
    s = x * x + y * y + z * z + w * w
    if s == 0.0:
        return np.eye(3)
    x, y, z, w = (c / math.sqrt(s) for c in (x, y, z, w))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _attr(g, key, default=None):
    if key not in g.attrs:
        return default
    v = g.attrs[key]
    if isinstance(v, bytes):
        v = v.decode()
    return v


def _vec(v) -> np.ndarray | None:
    if v is None:
        return None
    if isinstance(v, str):
        v = json.loads(v)
    return np.asarray(v, dtype=np.float64).reshape(-1)


def resolve_run_file(run) -> Path:
    p = Path(run)
    if p.is_dir():
        f = p / RESULT_FILE
        if not f.exists():
            raise ReportError(f"{p}: no {RESULT_FILE} in this directory; not a lavastruct run")
        return f
    if not p.exists():
        raise ReportError(f"{p}: no such run directory or file")
    return p


def read_run(run) -> Run:
    """Open a run (directory or result.h5) and read every body's time series."""
    import h5py

    path = resolve_run_file(run)
    with open(path, "rb") as fh:
        is_hdf5 = fh.read(8) == b"\x89HDF\r\n\x1a\n"
    if not is_hdf5:
        raise ReportError(f"{path}: not an HDF5 file; not a lavastruct run")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ReportError(f"{path}: cannot be opened ({e}); is the run still writing it?") from None
    with f:
        fmt = _attr(f, "format")
        if fmt != FORMAT:
            raise ReportError(f"{path}: not a lavastruct run (root attribute 'format' is {fmt!r}, "
                              f"expected {FORMAT!r})")
        attrs = {k: _attr(f, k) for k in f.attrs}
        try:
            scene = json.loads(attrs.get(ROOT_SCENE) or "{}")
        except (TypeError, ValueError):
            scene = {}
        n_frames = len(f[FRAMES]) if FRAMES in f else 0
        if BODIES not in f:
            raise ReportError(f"{path}: the run has no wall or bodies (no /{BODIES} group): nothing to report "
                              f"(a scene needs bodies or wall tiles for a load report)")
        grp = f[BODIES]
        names_attr = _attr(grp, NAMES)
        names = json.loads(names_attr) if isinstance(names_attr, str) else (
            [str(n) for n in names_attr] if names_attr is not None else sorted(grp.keys()))
        if not names:
            raise ReportError(f"{path}: the run has no wall or bodies (/{BODIES} lists none): nothing to report")
        notes: list[str] = []
        bodies = [_read_body(path, grp, str(n), notes) for n in names]
    return Run(path=path, attrs=attrs, scene=scene, bodies=bodies, n_frames=n_frames, notes=notes)


def _read_body(path, grp, name: str, notes: list[str]) -> Body:
    if name not in grp:
        raise ReportError(f"{path}: /{BODIES} lists body {name!r} but has no group /{BODIES}/{name}")
    g = grp[name]
    for req in (D_T, D_FORCE):
        if req not in g:
            raise ReportError(f"{path}: /{BODIES}/{name} has no '{req}' dataset (needed for the load report)")

    def ds(key, shape_tail=()):
        if key not in g:
            return None
        a = np.asarray(g[key][()], dtype=np.float64)
        return a.reshape((-1,) + shape_tail) if a.size else np.zeros((0,) + shape_tail)

    t = ds(D_T)
    K = len(t)
    force = ds(D_FORCE, (3,))
    if len(force) != K:
        raise ReportError(f"{path}: /{BODIES}/{name}/{D_FORCE} has {len(force)} rows, '{D_T}' has {K}")

    def rows(a, key):
        if a is not None and len(a) != K:
            notes.append(f"{name}: '{key}' has {len(a)} rows, not {K}; ignored")
            return None
        return a

    com0 = _vec(_attr(g, A_COM0))
    half = _vec(_attr(g, A_HALF))
    bounds = _vec(_attr(g, A_BOUNDS))
    if half is None and bounds is not None and bounds.size == 6:
        lo, hi = bounds[:3], bounds[3:]
        half = 0.5 * np.abs(hi - lo)
        if com0 is None:
            com0 = 0.5 * (lo + hi)
    pose = rows(ds(D_POSE, (7,)), D_POSE)
    if com0 is None:
        com0 = pose[0, :3].copy() if pose is not None and K else np.zeros(3)
        notes.append(f"{name}: no '{A_COM0}' attribute; using the first pose")
    axis = _vec(_attr(g, A_BASE_AXIS))
    if axis is not None and np.linalg.norm(axis) > 0:
        axis = axis / np.linalg.norm(axis)
    status = None
    if D_STATUS in g:
        status = np.asarray(g[D_STATUS][()]).astype(np.int64).reshape(-1)
        status = rows(status, D_STATUS)
    mass = _attr(g, A_MASS)
    return Body(name=name, kind=str(_attr(g, A_KIND, TILE_KIND)), mode=str(_attr(g, A_MODE, "")),
                mass=None if mass is None else float(mass), com0=com0, half_extents=half,
                base_point=_vec(_attr(g, A_BASE_POINT)), base_axis=axis, t=t, force=force,
                torque_com=rows(ds(D_TORQUE_COM, (3,)), D_TORQUE_COM),
                torque_base=rows(ds(D_TORQUE_BASE, (3,)), D_TORQUE_BASE),
                p_max=rows(ds(D_P_MAX), D_P_MAX), impulse=rows(ds(D_IMPULSE, (3,)), D_IMPULSE),
                pose=pose, status=status)


# ---- derived quantities -------------------------------------------------------------------------

def _unit_horizontal(v) -> np.ndarray | None:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    v = v - v.dot(UP) * UP
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def wall_normal(run: Run, override=None) -> tuple[np.ndarray, str]:
    tiles = [b for b in run.bodies if b.is_tile] or run.bodies
    if override is not None:                     # the scene has no wall normal: an option or derived
        n = _unit_horizontal(_vec(override))
        if n is None:
            raise ReportError(f"--normal {list(_vec(override))} has no horizontal part (the wall normal is "
                              "horizontal)")
        return n, "option"
    if not any(b.is_tile for b in run.bodies):
        return np.array([1.0, 0.0, 0.0]), "default +x (no wall tiles)"
    total = sum(b.force.sum(axis=0) for b in tiles)
    n = _unit_horizontal(total)
    if n is not None and np.linalg.norm(total) > 0:
        n = np.where(np.abs(n) < 1e-6, 0.0, n)       # no rounding noise on an axis-aligned wall
        return n / np.linalg.norm(n), "mean force direction"
    b = next((b for b in tiles if b.half_extents is not None), None)
    if b is not None:
        R = b.rotation0()
        axes = [(b.half_extents[i], _unit_horizontal(R[:, i])) for i in range(3)]
        axes = [(h, a) for h, a in axes if a is not None]
        if axes:
            return min(axes, key=lambda p: p[0])[1], "thinnest tile axis (no load recorded)"
    return np.array([1.0, 0.0, 0.0]), "default +x (no load recorded, no tile geometry)"


def vertical_half(b: Body) -> float:
    """Half height of a body's box at its first pose (0 if unknown)."""
    if b.half_extents is None:
        return 0.0
    R = b.rotation0()
    return float(np.abs(R.T @ UP) @ b.half_extents)


def half_along(b: Body, d) -> float:
    if b.half_extents is None:
        return 0.0
    return float(np.abs(b.rotation0().T @ np.asarray(d)) @ b.half_extents)


def body_base(b: Body, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """(base_point, base_axis, source): the stored line, else the tile's downstream bottom edge."""
    a_default = np.cross(UP, n)
    if b.base_point is not None and b.base_axis is not None:
        return b.base_point, b.base_axis, "run file"
    bp = b.com0 - vertical_half(b) * UP + half_along(b, n) * n
    return (b.base_point if b.base_point is not None else bp,
            b.base_axis if b.base_axis is not None else a_default, "downstream bottom edge")


def body_moment_base(b: Body, n: np.ndarray) -> np.ndarray:
    """(K,3) torque about the body's base point: stored, else from torque_com and force."""
    if b.torque_base is not None:
        return b.torque_base
    bp, _, _ = body_base(b, n)
    tc = b.torque_com if b.torque_com is not None else np.zeros_like(b.force)
    return tc + np.cross(b.com() - bp, b.force)


def body_impulse(b: Body) -> tuple[np.ndarray, bool]:
    """(K,3) accumulated impulse: stored (every step), else trapezoid over output times."""
    if b.impulse is not None:
        return b.impulse, True
    J = np.zeros_like(b.force)
    if len(b.t) > 1:
        dt = np.diff(b.t)[:, None]
        J[1:] = np.cumsum(0.5 * (b.force[1:] + b.force[:-1]) * dt, axis=0)
    return J, False


def body_status(b: Body, slide: float | None = None, topple_deg: float = 10.0) -> tuple[np.ndarray | None, str]:
    """(status (K,), source): stored, else from the poses like the coupling does (sticky: slid once
    the COM moved `slide` horizontally, toppled once tilted by topple_deg), else None."""
    if b.status is not None:
        return b.status, "run"
    if b.pose is None or not len(b.pose) or not slide:
        return None, "not recorded"
    d = b.pose[:, :3] - b.pose[0, :3]
    slid = np.hypot(d[:, 0], d[:, 1]) > slide
    up0 = _up_axis(b.pose[0])
    tilt = np.array([np.degrees(np.arccos(np.clip(_up_axis(q) @ up0, -1.0, 1.0))) for q in b.pose])
    st = np.where(tilt > topple_deg, 2, np.where(slid, 1, 0))
    return np.maximum.accumulate(st), "derived from poses"


def _up_axis(pose) -> np.ndarray:
    """The body's initial vertical axis carried by the pose's rotation."""
    return quat_to_matrix(pose[3:7]) @ UP


@dataclass
class WallSeries:
    t: np.ndarray            # (K,)
    force: np.ndarray        # (K,3) sum over tiles
    normal: np.ndarray       # (K,) F . n
    moment_base: np.ndarray  # (K,) about the wall base line (a = up x n)
    height: np.ndarray       # (K,) M_base / F_n above the base (nan where F_n = 0)
    base_z: float
    base_point: np.ndarray
    axis: np.ndarray
    tiles: list[str]


def common_times(bodies: list[Body]) -> np.ndarray:
    t = np.round(bodies[0].t, 12)
    for b in bodies[1:]:
        t = np.intersect1d(t, np.round(b.t, 12))
    return t


def wall_series(run: Run, n: np.ndarray) -> WallSeries | None:
    tiles = [b for b in run.bodies if b.is_tile]
    if not tiles:
        return None
    t = common_times(tiles)
    a = np.cross(UP, n)
    base_z = min(float(b.com0[2]) - vertical_half(b) for b in tiles)
    mid = np.mean([b.com0 for b in tiles], axis=0)
    b0 = np.array([mid[0], mid[1], base_z])
    F = np.zeros((len(t), 3))
    M = np.zeros(len(t))
    for b in tiles:
        idx = np.nonzero(np.isin(np.round(b.t, 12), t))[0]
        f = b.force[idx]
        tc = b.torque_com[idx] if b.torque_com is not None else np.zeros_like(f)
        F += f
        M += (np.cross(b.com()[idx] - b0, f) + tc) @ a
    Fn = F @ n
    scale = max(float(np.max(np.abs(Fn))) if len(Fn) else 0.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where(np.abs(Fn) > 1e-9 * scale, M / np.where(Fn == 0, 1.0, Fn), np.nan) if scale > 0 \
            else np.full(len(t), np.nan)
    return WallSeries(t=t, force=F, normal=Fn, moment_base=M, height=H, base_z=base_z, base_point=b0, axis=a,
                      tiles=[b.name for b in tiles])


# ---- outputs ------------------------------------------------------------------------------------

def load_table(run: Run, n: np.ndarray):
    """loads.csv as arrays: t (R,), body index (R,) into run.bodies, values (R,8) = Fx, Fy, Fz,
    Mx, My, Mz, p_max, |impulse|; time-major, then in the run's body order."""
    ts, ids, vals = [], [], []
    for i, b in enumerate(run.bodies):
        M = body_moment_base(b, n)
        J, _ = body_impulse(b)
        pm = b.p_max if b.p_max is not None else np.full(len(b.t), np.nan)
        ts.append(b.t)
        ids.append(np.full(len(b.t), i))
        vals.append(np.column_stack([b.force, M, pm, np.linalg.norm(J, axis=1)]))
    t, ids, vals = np.concatenate(ts), np.concatenate(ids), np.concatenate(vals)
    order = np.lexsort((ids, np.round(t, 12)))
    return t[order], ids[order], vals[order]


def write_csv(run: Run, n: np.ndarray, path: Path) -> int:
    import csv
    import io

    t, ids, vals = load_table(run, n)
    names = [b.name for b in run.bodies]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    fmt = ",".join(["%.10g"] * 8)
    tt = (t + 0.0).tolist()                   # + 0.0: no "-0"
    vv = (vals + 0.0).tolist()
    for k in range(len(tt)):
        w.writerow(["%.10g" % tt[k], names[ids[k]], *(fmt % tuple(vv[k])).split(",")])
    _write_text(path, buf.getvalue())
    return len(tt)


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return float(format(v, ".10g")) if math.isfinite(v) else None
    return o


def _peak(t, values):
    """(t, value) at the largest |value| (first one on ties); (None, 0) for an empty series."""
    if len(values) == 0:
        return None, 0.0
    k = int(np.argmax(np.abs(values)))
    return float(t[k]), float(values[k])


def _status_thresholds(run: Run) -> tuple[float | None, float]:
    """(slide distance [m], topple angle [deg]) for statuses derived from poses: the scene's
    coupling.slide_distance (0 = dp/2) and coupling.topple_angle, else dp/2 and 10 degrees."""
    c = run.scene.get("coupling") if isinstance(run.scene.get("coupling"), dict) else {}
    dp = run.attrs.get("dp")
    slide = float(c.get("slide_distance") or 0.0) or (0.5 * float(dp) if dp is not None else None)
    return slide, float(c.get("topple_angle") or 10.0)


def body_summary(b: Body, n: np.ndarray, slide: float | None = None, topple_deg: float = 10.0) -> dict:
    mag = np.linalg.norm(b.force, axis=1)
    Fn = b.force @ n
    tk, _ = _peak(b.t, mag)
    k = int(np.argmax(mag)) if len(mag) else None
    tn, fn = _peak(b.t, Fn)
    bp, axis, base_src = body_base(b, n)
    Mo = body_moment_base(b, n) @ axis
    tm, mo = _peak(b.t, Mo)
    J, stored = body_impulse(b)
    Jl = J[-1] if len(J) else np.zeros(3)
    out = dict(kind=b.kind, mode=b.mode,
               peak_force=dict(t=tk, magnitude=float(mag[k]) if k is not None else 0.0,
                               vector=b.force[k] if k is not None else [0.0, 0.0, 0.0]),
               peak_normal_force=dict(t=tn, value=fn),
               mean_normal_force=float(Fn.mean()) if len(Fn) else 0.0,
               impulse=dict(vector=Jl, magnitude=float(np.linalg.norm(Jl)), normal=float(Jl @ n),
                            source="run (every step)" if stored else "integrated over output times"),
               max_overturning_moment=dict(t=tm, value=mo, base_point=bp, base_axis=axis, base_source=base_src))
    if b.p_max is not None:
        tp, pv = _peak(b.t, b.p_max)
        out["p_max"] = dict(t=tp, value=pv)
    else:
        out["p_max"] = None
    st, st_src = body_status(b, slide, topple_deg)
    out["status_source"] = st_src
    if st is not None and len(st):
        reached = sorted({int(s) for s in st if int(s) != 0})
        moved_k = np.nonzero(st != 0)[0]
        out["status"] = STATUS_NAMES.get(int(st[-1]), str(int(st[-1])))
        out["moved"] = [STATUS_NAMES.get(s, str(s)) for s in reached]
        out["moved_at"] = float(b.t[moved_k[0]]) if len(moved_k) else None
    else:
        out["status"], out["moved"], out["moved_at"] = None, [], None
    if b.half_extents is not None:
        out["front_area"] = 4.0 * half_along(b, np.cross(n, UP)) * vertical_half(b)
    return out


def _wall_at(ws: WallSeries, k: int) -> dict:
    h = ws.height[k]
    return dict(t=float(ws.t[k]), force=ws.force[k], magnitude=float(np.linalg.norm(ws.force[k])),
                normal=float(ws.normal[k]), moment_base=float(ws.moment_base[k]),
                height_of_application=h, height_of_application_z=h + ws.base_z if math.isfinite(h) else None)


def particle_force_check(run: Run, frames) -> dict | None:
    """Compare each body's force row with the sum of its particles' forces in the frame of the same
    time (``frame_particle_forces``): the largest difference relative to the largest |force|."""
    if not frames:
        return None
    by = {b.name: b for b in run.bodies}
    scale = max([float(np.max(np.linalg.norm(b.force, axis=1))) for b in run.bodies if len(b.t)] + [0.0])
    worst, used = 0.0, 0
    for t, sums in frames:
        for nm, fs in sums.items():
            b = by[nm]
            if not len(b.t):
                continue
            k = int(np.argmin(np.abs(b.t - t)))
            if abs(b.t[k] - t) > 1e-9 * max(1.0, abs(t)):
                continue
            worst = max(worst, float(np.linalg.norm(fs - b.force[k])))
            used += 1
    if not used:
        return None
    return dict(frames=len(frames), compared=used, max_abs_diff=worst,
                max_rel_diff=worst / scale if scale > 0 else (0.0 if worst == 0 else None))


def summarize(run: Run, n: np.ndarray, n_source: str, particle_frames=None) -> dict:
    ws = wall_series(run, n)
    bodies = {b.name: body_summary(b, n, *_status_thresholds(run)) for b in run.bodies}
    notes = list(run.notes)
    for b in run.bodies:
        if b.impulse is None:
            notes.append(f"{b.name}: no '{D_IMPULSE}' dataset; impulse integrated over output times only")
        if b.p_max is None:
            notes.append(f"{b.name}: no '{D_P_MAX}' dataset; p_max not available")
        if b.torque_base is None:
            notes.append(f"{b.name}: no '{D_TORQUE_BASE}' dataset; moments computed from torque_com and force")
    if run.attrs.get("status") not in (None, "ok"):
        notes.append(f"the run ended with status {run.attrs.get('status')!r}: loads up to its last stored row")
    wall = None
    if ws is not None:
        moved = {m: [nm for nm in ws.tiles if m in bodies[nm]["moved"]] for m in MOVED}
        wall = dict(tiles=ws.tiles, base_z=ws.base_z, base_point=ws.base_point, base_axis=ws.axis, moved=moved)
        if len(ws.t):
            mag = np.linalg.norm(ws.force, axis=1)
            wall["peak_resultant"] = _wall_at(ws, int(np.argmax(mag)))
            wall["peak_normal"] = _wall_at(ws, int(np.argmax(np.abs(ws.normal))))
            wall["final"] = _wall_at(ws, len(ws.t) - 1)
            tm, mo = _peak(ws.t, ws.moment_base)
            wall["max_overturning_moment"] = dict(t=tm, value=mo)
        else:
            wall["peak_resultant"] = wall["peak_normal"] = wall["final"] = None
            wall["max_overturning_moment"] = dict(t=None, value=0.0)
        J = sum(np.asarray(bodies[nm]["impulse"]["vector"], dtype=np.float64) for nm in ws.tiles)
        wall["impulse"] = dict(vector=J, normal=float(J @ n))
    else:
        notes.append("no wall tiles (kind 'tile') in the run; wall totals skipped")
    times = sorted({float(x) for b in run.bodies for x in b.t})
    out = dict(run=run.path.name, format_version=run.attrs.get("format_version"),
               units=dict(t="s", force="N", moment="N m", pressure="Pa", impulse="N s", length="m"),
               run_status=run.attrs.get("status"), times=len(times), frames=run.n_frames, t_start=times[0] if times else None, t_end=times[-1] if times else None,
               wall_normal=n, wall_normal_source=n_source, wall=wall, bodies=bodies,
               checks=dict(particle_force_sum=particle_force_check(run, particle_frames)), notes=notes)
    return _clean(out)


def write_summary(summary: dict, path: Path):
    _write_text(path, json.dumps(summary, indent=2) + "\n")


def _write_text(path: Path, text: str):
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


# ---- frames (flow view, body pressure map) ------------------------------------------------------

def frame_times(path: Path) -> list[tuple[str, float]]:
    import h5py

    with h5py.File(path, "r") as f:
        if FRAMES not in f:
            return []
        return [(k, float(f[FRAMES][k].attrs.get("t", np.nan))) for k in sorted(f[FRAMES].keys())]


def pick_frames(frames: list[tuple[str, float]], times) -> list[tuple[str, float]]:
    """The frame nearest each requested time (deduplicated, in time order)."""
    if not frames:
        return []
    ts = np.array([t for _, t in frames])
    picked = sorted({int(np.argmin(np.abs(ts - float(t)))) for t in times})
    return [frames[k] for k in picked]


@dataclass
class FlowFrame:
    t: float
    x: np.ndarray            # (N,3) active fluid particles
    value: np.ndarray        # (N,) temperature [K] or speed [m/s]
    quantity: str            # "temperature" or "speed"


def read_flow_frame(path: Path, key: str, max_points: int = 200_000) -> FlowFrame:
    import h5py

    with h5py.File(path, "r") as f:
        g = f[FRAMES][key]
        if F_X not in g:
            raise ReportError(f"{path}: /{FRAMES}/{key} has no '{F_X}' dataset")
        x = g[F_X][()]
        keep = g[F_ACTIVE][()] != 0 if F_ACTIVE in g else np.ones(len(x), bool)
        temp = next((nm for nm in F_TEMPERATURE if nm in g), None)
        if temp is not None:
            val, q = g[temp][()].reshape(-1), "temperature"
        elif F_V in g:
            val, q = np.linalg.norm(g[F_V][()], axis=1), "speed"
        else:
            val, q = np.zeros(len(x)), "none"
        t = float(g.attrs.get("t", np.nan))
    x, val = x[keep], val[keep]
    if len(x) > max_points:                     # deterministic thinning for very large runs
        s = -(-len(x) // max_points)
        x, val = x[::s], val[::s]
    return FlowFrame(t=t, x=np.asarray(x, np.float64), value=np.asarray(val, np.float64), quantity=q)


def _body_particles(f, run: Run):
    """Per body: rows in the per-frame body arrays, and the body-frame positions, normals, depths
    (None where not stored)."""
    grp = f[BODIES]
    out, offset = {}, 0
    for b in run.bodies:
        g = grp[b.name]
        xl = g[D_X_LOCAL][()].reshape(-1, 3) if D_X_LOCAL in g else None
        m = len(xl) if xl is not None else int(_attr(g, A_N_PARTICLES, 0) or 0)
        if D_PARTICLE_INDEX in g:
            ix = g[D_PARTICLE_INDEX][()].reshape(-1).astype(np.int64)
        else:
            first = _attr(g, A_FIRST_PARTICLE)
            ix = np.arange(int(first), int(first) + m) if first is not None else np.arange(offset, offset + m)
        offset += len(ix)
        out[b.name] = dict(index=ix, x_local=xl,
                           normal=g[D_NORMAL_LOCAL][()].reshape(-1, 3) if D_NORMAL_LOCAL in g else None,
                           depth=g[D_DEPTH][()].reshape(-1) if D_DEPTH in g else None)
    return out


def body_pressure_peaks(path: Path, run: Run, n: np.ndarray, progress=None):
    """Per body: (x (M,3) world positions at the first pose, peak pressure (M,) over all frames) of
    its surface particles facing the flow (outermost layer, outward normal . n < -0.5, where the run
    stores depth and normal_local; else every particle). None if the run stores no body_p."""
    import h5py

    with h5py.File(path, "r") as f:
        if BODIES not in f:
            return None
        parts = _body_particles(f, run)
        if any(p["x_local"] is None for p in parts.values()):
            return None
        keys = sorted(f[FRAMES].keys()) if FRAMES in f else []
        keys = [k for k in keys if F_BODY_P in f[FRAMES][k]]
        if not keys:
            return None
        peak = {nm: np.full(len(p["index"]), -np.inf) for nm, p in parts.items()}
        it = progress(keys, desc="body pressure", unit="frame") if progress else keys
        for k in it:
            pr = f[FRAMES][k][F_BODY_P][()].reshape(-1)
            for nm, p in parts.items():
                ix = p["index"]
                if len(ix) and ix.max() < len(pr):
                    peak[nm] = np.maximum(peak[nm], pr[ix])
    out = {}
    for b in run.bodies:
        p = parts[b.name]
        R = b.rotation0()
        pos = b.pose[0, :3] if b.pose is not None and len(b.pose) else b.com0
        keep = np.ones(len(p["index"]), bool)
        if p["depth"] is not None and len(p["depth"]) == len(keep) and len(keep):
            keep &= p["depth"] <= p["depth"].min() * 1.01 + 1e-9
        if p["normal"] is not None and len(p["normal"]) == len(keep):
            facing = (p["normal"] @ R.T) @ n < -0.5
            if np.any(keep & facing):
                keep &= facing
        pk = np.where(np.isfinite(peak[b.name]), peak[b.name], 0.0)
        out[b.name] = ((p["x_local"] @ R.T + pos)[keep], pk[keep])
    return out


def frame_particle_forces(path: Path, run: Run, progress=None) -> list[tuple[float, dict[str, np.ndarray]]]:
    """Per frame that stores body_force: (t, {body: sum of its particles' fluid force (3,) [N]})."""
    import h5py

    out = []
    with h5py.File(path, "r") as f:
        if BODIES not in f or FRAMES not in f:
            return out
        parts = _body_particles(f, run)
        keys = [k for k in sorted(f[FRAMES].keys()) if F_BODY_FORCE in f[FRAMES][k]]
        it = progress(keys, desc="particle forces", unit="frame") if progress else keys
        for k in it:
            g = f[FRAMES][k]
            fp = np.asarray(g[F_BODY_FORCE][()], dtype=np.float64).reshape(-1, 3)
            out.append((float(g.attrs.get("t", np.nan)),
                        {nm: fp[p["index"]].sum(axis=0) for nm, p in parts.items()}))
    return out
