"""Derived loads of a read run (``report/read.py``): pure functions on its arrays, no file access.

Wall normal, load series (means), peaks, box-filtered peaks, impulse, moments about the base, motion
status (``lavastruct/motion.py``, also the quaternion maths), and the per-body and wall summaries of
these (plain dicts of numbers; ``report/tables.py`` writes them).

Conventions
- ``n`` is the wall normal (unit, horizontal), in this order: an option; else from the wall's
  geometry, minus the horizontal part of the sum over the wetted first-layer particles of the tiles
  of |f| R0 n_local (the outward normals of the faces that met the flow, weighted by the fluid force
  they received in the stored frames, ``Run.force_weights``); else the thinnest horizontal axis of the
  tiles' union bounding box, pointed away from the centroid of the scene's initial fluid boxes; else the
  direction of the time-summed horizontal force on the tiles; else the thinnest tile axis (+x
  without tiles). The normal force of a tile is ``F . n``.
- Load series (loads.csv, the peak / mean / wall tables): the interval means of format version 2
  (``force_mean``, ``torque_*_mean``: (sum F dt) / (sum dt) over the steps since the previous row),
  else (version 1) the last step of each host sync, which aliases the acoustic noise (notes say so).
- Peaks: ``raw_peak`` from the every-step peaks ``force_peak`` (an upper bound only);
  ``filtered_peak`` of the centred moving average F_W(t) = (J(t + W/2) - J(t - W/2)) / W, J the
  every-step impulse, linear between rows (exact up to the row spacing); ``impact``: the interval
  where F_W . n exceeds IMPACT_FRACTION of its peak (first to last crossing), its impulse and mean.
- Motion: the bit mask of ``lavastruct/motion.py`` (stored; version-1 enum converted by the reader;
  derived from the poses by the same rule and thresholds only when not stored).
- The wall base line runs along ``a = up x n`` through the lowest tile bottom, in the tiles' mean
  mid-plane. A push along ``+n`` at height ``z`` above it gives a positive moment ``F z``; the
  height of application of the resultant is ``M_base / F_n``.
- A tile's moment (csv ``Mx, My, Mz``) is the torque about its ``base_point`` (``torque_base``);
  its overturning moment is the component along its ``base_axis``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..motion import BIT, NAMES as MOTION_NAMES, Thresholds, most_severe, motion_series, names_of, \
    status_from_poses, thresholds_from_scene
from .read import Body, ReportError, Run, vector

MOVED = MOTION_NAMES                       # the one table: lavastruct/motion.py
UP = np.array([0.0, 0.0, 1.0])

#: default width of the centred moving average (box filter) of the loads [ms]; see README "Load report"
DEFAULT_FILTER_MS = 10.0
#: the impact is where the filtered normal force exceeds this fraction of its peak
IMPACT_FRACTION = 0.1
#: a box filter's response |sin(pi f W) / (pi f W)| is 1/sqrt(2) at f W = 0.4429 (half power)
BOX_HALF_POWER_FW = 0.4429


def check_filter_ms(filter_ms) -> float:
    """The filter width [ms] as a float; a ReportError unless it is a finite number > 0."""
    try:
        w = float(filter_ms)
    except (TypeError, ValueError):
        w = float("nan")
    if not (math.isfinite(w) and w > 0):
        raise ReportError(f"--filter-ms: expected a width > 0 in ms, got {filter_ms!r}")
    return w



def _unit_horizontal(v) -> np.ndarray | None:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    v = v - v.dot(UP) * UP
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def wall_normal(run: Run, override=None) -> tuple[np.ndarray, str]:
    """(n, source): the wall normal in the order of the module doc (option, wetted faces, bounding
    box away from the fluid, mean force direction, thinnest tile axis)."""
    tiles = [b for b in run.bodies if b.is_tile] or run.bodies
    if override is not None:                     # the scene has no wall normal: an option or derived
        n = _unit_horizontal(vector(override))
        if n is None:
            raise ReportError(f"--normal {list(vector(override))} has no horizontal part (the wall normal is "
                              "horizontal)")
        return n, "option"
    if not any(b.is_tile for b in run.bodies):
        return np.array([1.0, 0.0, 0.0]), "default +x (no wall tiles)"
    n = wetted_face_normal(run)
    if n is not None:
        return n, "wetted faces"
    n = bounding_box_normal(run)
    if n is not None:
        return n, "bounding box away from the fluid"
    total = sum(b.load().sum(axis=0) for b in tiles)
    n = _unit_horizontal(total)
    if n is not None and np.linalg.norm(total) > 0:
        n = _snap(n)
        return n, "mean force direction"
    b = next((b for b in tiles if b.half_extents is not None), None)
    if b is not None:
        R = b.rotation0()
        axes = [(b.half_extents[i], _unit_horizontal(R[:, i])) for i in range(3)]
        axes = [(h, a) for h, a in axes if a is not None]
        if axes:
            return min(axes, key=lambda p: p[0])[1], "thinnest tile axis (no load recorded)"
    return np.array([1.0, 0.0, 0.0]), "default +x (no load recorded, no tile geometry)"


def _snap(n: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """No rounding noise on an axis-aligned wall (components below tol set to 0, renormalised)."""
    n = np.where(np.abs(n) < tol, 0.0, n)
    return n / np.linalg.norm(n)


def wetted_face_normal(run: Run) -> np.ndarray | None:
    """The wall normal from the tiles' geometry: n = -normalise(horizontal part of sum_i |f_i| R0 n_i)
    over the first-layer particles i of every tile (depth within 1% of the body's smallest), n_i
    the outward normal in the body frame (normal_local), R0 the initial rotation, |f_i| [N] the
    fluid force on i summed over the stored frames (``Run.force_weights``): the faces that met the
    flow. None without normals, depths or per-particle forces, or if no first-layer particle
    received force."""
    tiles = [b for b in run.bodies if b.is_tile]
    if any(b.normal_local is None or b.depth is None for b in tiles):
        return None
    w = run.force_weights
    if w is None:
        return None
    total = np.zeros(3)
    for b in tiles:
        dep, nrm = np.asarray(b.depth, np.float64), np.asarray(b.normal_local, np.float64)
        if not len(dep) or len(dep) != len(nrm) or len(dep) != len(w[b.name]):
            continue
        first = dep <= dep.min() * 1.01 + 1e-9
        total += (w[b.name][first][:, None] * (nrm[first] @ b.rotation0().T)).sum(axis=0)
    n = _unit_horizontal(-total)
    # the force weights of a symmetric wall cancel only to the load's noise (3e-5 on wall_impact.toml):
    # components below 1e-3 (0.06 deg) are taken as zero
    return None if n is None else _snap(n, 1e-3)


def _fluid_centroid(scene: dict) -> np.ndarray | None:
    """Volume-weighted centroid [m] of the scene's initial fluid boxes (None without any box)."""
    boxes = [r for r in (scene.get("fluid") or []) if isinstance(r, dict) and r.get("type") == "box"
             and len(r.get("lo") or []) == 3 and len(r.get("hi") or []) == 3]
    if not boxes:
        return None
    lo = np.array([b["lo"] for b in boxes], np.float64)
    hi = np.array([b["hi"] for b in boxes], np.float64)
    vol = np.prod(np.abs(hi - lo), axis=1)
    if vol.sum() <= 0:
        return None
    return (0.5 * (lo + hi) * vol[:, None]).sum(axis=0) / vol.sum()


def tile_bounds(b: Body) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) [m] world AABB of a tile at t = 0: the stored bounds, else com0 +- |R0| half_extents."""
    if b.bounds is not None and b.bounds.size == 6:
        return b.bounds[:3], b.bounds[3:]
    if b.half_extents is None:
        return None
    e = np.abs(b.rotation0()) @ b.half_extents
    return b.com0 - e, b.com0 + e


def bounding_box_normal(run: Run) -> np.ndarray | None:
    """The thinner horizontal axis (x or y) of the union bounding box of the tiles, signed to point
    from the centroid of the scene's initial fluid boxes towards the wall; None without bounds, without
    fluid boxes, or for a square footprint / a fluid centroid level with the wall."""
    boxes = [tile_bounds(b) for b in run.bodies if b.is_tile]
    if not boxes or any(x is None for x in boxes):
        return None
    c = _fluid_centroid(run.scene)
    if c is None:
        return None
    lo = np.min([x[0] for x in boxes], axis=0)
    hi = np.max([x[1] for x in boxes], axis=0)
    ext = hi - lo
    if abs(ext[0] - ext[1]) <= 1e-9 * max(ext[0], ext[1], 1e-30):
        return None
    k = 0 if ext[0] < ext[1] else 1
    side = (0.5 * (lo[k] + hi[k])) - c[k]
    if side == 0.0:
        return None
    n = np.zeros(3)
    n[k] = 1.0 if side > 0 else -1.0
    return n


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
    """(K,3) torque about the body's base point (interval means where stored, else last step):
    stored torque_base, else from torque_com and force."""
    tb = b.torque_base_series()
    if tb is not None:
        return tb
    bp, _, _ = body_base(b, n)
    F = b.load()
    tc = b.torque_com_series()
    tc = tc if tc is not None else np.zeros_like(F)
    return tc + np.cross(b.com() - bp, F)


def body_moment_about(b: Body, point: np.ndarray) -> np.ndarray:
    """(K,3) torque of the load series about a fixed point: torque_base + (base_point - point) x F
    (exact, also for interval means) where stored, else torque_com + (c - point) x F (c the COM of
    the row: for a moving body and interval means, approximate to the motion within an interval)."""
    F = b.load()
    tb = b.torque_base_series()
    if tb is not None and b.base_point is not None:
        return tb + np.cross(b.base_point - point, F)
    tc = b.torque_com_series()
    tc = tc if tc is not None else np.zeros_like(F)
    return tc + np.cross(b.com() - point, F)


def body_impulse(b: Body) -> tuple[np.ndarray, bool]:
    """(K,3) accumulated impulse [N s]: stored (every step), else the integral of the interval means
    (exact), else the trapezoid rule over the last-step rows."""
    if b.impulse is not None:
        return b.impulse, True
    if b.has_means and b.interval is not None:
        return np.cumsum(b.force_mean * b.interval[:, None], axis=0), True
    J = np.zeros_like(b.force)
    if len(b.t) > 1:
        dt = np.diff(b.t)[:, None]
        J[1:] = np.cumsum(0.5 * (b.force[1:] + b.force[:-1]) * dt, axis=0)
    return J, False


def body_moment_impulse(b: Body, n: np.ndarray) -> np.ndarray:
    """(K,3) [N m s] time integral of the torque about the body's base point since t = 0: exact from
    the interval means (sum of T dt per interval), else the trapezoid rule over the rows."""
    M = body_moment_base(b, n)
    if b.has_means and b.interval is not None:
        return np.cumsum(M * b.interval[:, None], axis=0)
    return _trapezoid_cumulative(b.t, M)


def _trapezoid_cumulative(t, y) -> np.ndarray:
    out = np.zeros_like(y)
    if len(t) > 1:
        out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t).reshape((-1,) + (1,) * (y.ndim - 1)), axis=0)
    return out


def run_thresholds(run: Run) -> Thresholds:
    """The motion thresholds of the run's scene (lavastruct/motion.py; dp/2, dp/2, 10 deg defaults)."""
    return thresholds_from_scene(run.scene, run.attrs.get("dp"))


def body_status(b: Body, th: Thresholds | None = None) -> tuple[np.ndarray | None, str]:
    """(status (K,) int64 bit mask, source): stored (version 1: its enum converted), else derived from
    the poses by the rule of lavastruct/motion.py with the run's thresholds, else None."""
    if b.status is not None:
        return b.status, "run"
    if b.pose is None or not len(b.pose) or th is None or not np.isfinite(th.slide_distance):
        return None, "not recorded"
    return status_from_poses(b.pose, th, com0=b.com0), "derived from poses"


def body_motion(b: Body) -> dict:
    """Per row: dx_h (K,) [m] horizontal COM displacement from com0, lift (K,) [m] COM rise, tilt (K,)
    [deg] (lavastruct/motion.py motion_series); NaN rows without poses."""
    if b.pose is None or not len(b.pose):
        nan = np.full(len(b.t), np.nan)
        return dict(dx_h=nan, lift=nan, tilt=nan)
    return motion_series(b.pose, com0=b.com0)


def box_filter(t, J, W: float):
    """Centred moving average of width W [s] from the cumulative impulse J (K,...) [N s] at the rows
    t (K,) [s]: F_W(t_k) = (J(t_k + W/2) - J(t_k - W/2)) / W, J linear between rows (exact where the
    load is constant within the rows at the window ends). Only rows whose window lies inside
    [t_0, t_end] (no extrapolation). Returns (t_f (M,), F_W (M,...))."""
    t = np.asarray(t, np.float64)
    J = np.asarray(J, np.float64)
    if len(t) < 2 or W <= 0:
        return t[:0], J[:0]
    tol = 1e-9 * max(W, 1e-30)
    ok = (t - W / 2 >= t[0] - tol) & (t + W / 2 <= t[-1] + tol)
    tf = t[ok]
    lo, hi = np.clip(tf - W / 2, t[0], t[-1]), np.clip(tf + W / 2, t[0], t[-1])
    flat = J.reshape(len(t), -1)
    out = np.stack([(np.interp(hi, t, flat[:, c]) - np.interp(lo, t, flat[:, c])) / W
                    for c in range(flat.shape[1])], axis=1)
    return tf, out.reshape((len(tf),) + J.shape[1:])


def _interp_rows(t, y, tq):
    """y (K,...) linear in t at the time tq."""
    flat = np.asarray(y, np.float64).reshape(len(t), -1)
    return np.array([np.interp(tq, t, flat[:, c]) for c in range(flat.shape[1])]).reshape(np.shape(y)[1:])


def impact_window(tf, fn) -> dict | None:
    """The impact of a filtered normal force fn (M,) [N] at tf (M,) [s]: from the first to the last
    crossing of IMPACT_FRACTION x its peak (linear between samples; a series above the threshold at
    its first / last sample starts / ends there, flagged). None if the peak is not positive."""
    if not len(fn):
        return None
    k = int(np.argmax(fn))
    peak = float(fn[k])
    if not peak > 0.0:
        return None
    thr = IMPACT_FRACTION * peak
    above = np.nonzero(fn > thr)[0]
    i, j = int(above[0]), int(above[-1])

    def cross(a, b):                       # fn[a] <= thr < fn[b] or the reverse: linear crossing
        return float(tf[a] + (thr - fn[a]) * (tf[b] - tf[a]) / (fn[b] - fn[a]))

    t0 = cross(i - 1, i) if i > 0 else float(tf[0])
    t1 = cross(j, j + 1) if j + 1 < len(fn) else float(tf[-1])
    return dict(t_start=t0, t_end=t1, duration=t1 - t0, threshold=thr, fraction=IMPACT_FRACTION,
                starts_at_first_sample=i == 0, ends_at_last_sample=j + 1 == len(fn))


def peak_records(t, J, n, W: float, M=None) -> dict:
    """Filtered peak and impact of a load with cumulative impulse J (K,3) [N s] at rows t (K,) [s],
    along n; M (K,) [N m s] an optional cumulative moment impulse, filtered alike."""
    tf, FW = box_filter(t, J, W)
    out = dict(filtered_peak=None, impact=None)
    if not len(tf):
        return out
    fn = FW @ n
    k = int(np.argmax(fn))
    mags = np.linalg.norm(FW, axis=1)
    km = int(np.argmax(mags))
    fp = dict(t=float(tf[k]), normal=float(fn[k]), vector=FW[k], magnitude=float(mags[k]),
              max_magnitude=dict(t=float(tf[km]), value=float(mags[km]), vector=FW[km]), samples=len(tf))
    if M is not None:
        _, MW = box_filter(t, M, W)
        fp["moment_base"] = float(MW[k])
        fp["height_of_application"] = float(MW[k] / fn[k]) if fn[k] != 0 else None
        kmo = int(np.argmax(np.abs(MW)))
        fp["max_moment_base"] = dict(t=float(tf[kmo]), value=float(MW[kmo]))
    out["filtered_peak"] = fp
    win = impact_window(tf, fn)
    if win is not None:
        Jn = np.asarray(J, np.float64) @ n
        imp = float(np.interp(win["t_end"], t, Jn) - np.interp(win["t_start"], t, Jn))
        vec = _interp_rows(t, J, win["t_end"]) - _interp_rows(t, J, win["t_start"])
        win.update(impulse_normal=imp, impulse=vec,
                   mean_normal_force=imp / win["duration"] if win["duration"] > 0 else None)
    out["impact"] = win
    return out


def raw_peak(t_peak, force_peak, n, source: str) -> dict:
    """Largest single-step load: the row of largest |F| (vector, magnitude, its normal part) and the
    row of largest F . n, from the every-step peaks (or, version 1, from the last-step rows)."""
    if not len(force_peak):
        return dict(t=None, magnitude=0.0, vector=[0.0, 0.0, 0.0], normal=0.0, max_normal=None, source=source)
    mag = np.linalg.norm(force_peak, axis=1)
    k = int(np.argmax(mag))
    fn = force_peak @ n
    kn = int(np.argmax(fn))
    return dict(t=float(t_peak[k]), magnitude=float(mag[k]), vector=force_peak[k], normal=float(fn[k]),
                max_normal=dict(t=float(t_peak[kn]), value=float(fn[kn])), source=source)


def body_raw_peak(b: Body, n) -> dict:
    if b.force_peak is not None and b.t_peak is not None:
        return raw_peak(b.t_peak, b.force_peak, n, "force_peak: the step of largest |F| in each interval")
    return raw_peak(b.t, b.force, n, "last step of each host sync (format version 1: aliased, not a peak)")


@dataclass
class WallSeries:
    t: np.ndarray            # (K,) [s]
    force: np.ndarray        # (K,3) [N] sum over tiles (interval means, else last step)
    normal: np.ndarray       # (K,) [N] F . n
    moment_base: np.ndarray  # (K,) [N m] about the wall base line (a = up x n)
    height: np.ndarray       # (K,) [m] M_base / F_n above the base (nan where F_n = 0)
    base_z: float
    base_point: np.ndarray
    axis: np.ndarray
    tiles: list[str]
    impulse: np.ndarray | None = None          # (K,3) [N s] sum of the tiles' cumulative impulse
    moment_impulse: np.ndarray | None = None   # (K,) [N m s] cumulative integral of moment_base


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
    J = np.zeros((len(t), 3))
    MJ = np.zeros(len(t))
    for b in tiles:
        idx = np.nonzero(np.isin(np.round(b.t, 12), t))[0]
        Mb = body_moment_about(b, b0) @ a
        F += b.load()[idx]
        M += Mb[idx]
        J += body_impulse(b)[0][idx]
        if b.has_means and b.interval is not None:
            MJ += np.cumsum(Mb * b.interval)[idx]
        else:
            MJ += _trapezoid_cumulative(b.t, Mb)[idx]
    Fn = F @ n
    scale = max(float(np.max(np.abs(Fn))) if len(Fn) else 0.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where(np.abs(Fn) > 1e-9 * scale, M / np.where(Fn == 0, 1.0, Fn), np.nan) if scale > 0 \
            else np.full(len(t), np.nan)
    return WallSeries(t=t, force=F, normal=Fn, moment_base=M, height=H, base_z=base_z, base_point=b0, axis=a,
                      tiles=[b.name for b in tiles], impulse=J, moment_impulse=MJ)




def _peak(t, values):
    """(t, value) at the largest |value| (first one on ties); (None, 0) for an empty series."""
    if len(values) == 0:
        return None, 0.0
    k = int(np.argmax(np.abs(values)))
    return float(t[k]), float(values[k])


def _series_extremes(t, x) -> dict:
    """final and largest |x| (with its time) of a series; None for NaN / empty."""
    x = np.asarray(x, np.float64)
    if not len(x) or not np.isfinite(x).any():
        return dict(final=None, max=None, t_max=None)
    k = int(np.nanargmax(np.abs(x)))
    return dict(final=float(x[-1]), max=float(x[k]), t_max=float(t[k]))


def motion_summary(b: Body, th: Thresholds) -> dict:
    """Status (bit mask, most severe name), every motion reached with its first time, and the final
    / largest dx_h [m], lift [m], tilt [deg] from the poses."""
    st, src = body_status(b, th)
    mo = body_motion(b)
    out = dict(status_source=src)
    if st is not None and len(st):
        final = int(st[-1])
        reached = int(np.bitwise_or.reduce(st))
        first = {}
        for name in names_of(reached):
            k = np.nonzero(st & BIT[name])[0]
            first[name] = float(b.t[k[0]])
        moved_k = np.nonzero(st != 0)[0]
        out.update(status=most_severe(final), status_bits=final, moved=names_of(reached), motions=first,
                   moved_at=float(b.t[moved_k[0]]) if len(moved_k) else None)
    else:
        out.update(status=None, status_bits=None, moved=[], motions={}, moved_at=None)
    out["motion"] = {key: _series_extremes(b.t, mo[key]) for key in ("dx_h", "lift", "tilt")}
    return out


def body_summary(b: Body, n: np.ndarray, th: Thresholds | None = None, W: float | None = None) -> dict:
    F = b.load()
    mag = np.linalg.norm(F, axis=1)
    Fn = F @ n
    tk, _ = _peak(b.t, mag)
    k = int(np.argmax(mag)) if len(mag) else None
    tn, fn = _peak(b.t, Fn)
    bp, axis, base_src = body_base(b, n)
    Mo = body_moment_base(b, n) @ axis
    tm, mo = _peak(b.t, Mo)
    J, stored = body_impulse(b)
    Jl = J[-1] if len(J) else np.zeros(3)
    out = dict(kind=b.kind, mode=b.mode,
               load_series="interval mean" if b.has_means else "last step of each host sync",
               peak_force=dict(t=tk, magnitude=float(mag[k]) if k is not None else 0.0,
                               vector=F[k] if k is not None else [0.0, 0.0, 0.0]),
               peak_normal_force=dict(t=tn, value=fn),
               mean_normal_force=float(Fn.mean()) if len(Fn) else 0.0,
               impulse=dict(vector=Jl, magnitude=float(np.linalg.norm(Jl)), normal=float(Jl @ n),
                            source="run (every step)" if stored else "integrated over output times"),
               max_overturning_moment=dict(t=tm, value=mo, base_point=bp, base_axis=axis, base_source=base_src))
    out["raw_peak"] = body_raw_peak(b, n)
    if W is not None:
        MJ = body_moment_impulse(b, n) @ axis
        pk = peak_records(b.t, J, n, W, MJ)
        if pk["filtered_peak"] is not None:
            fp = pk["filtered_peak"]
            fp["overturning_moment"] = fp.pop("moment_base")
            fp["max_overturning_moment"] = fp.pop("max_moment_base")
            fp.pop("height_of_application", None)
        out.update(pk)
    if b.p_max is not None:
        tp, pv = _peak(b.t, b.p_max)
        out["p_max"] = dict(t=tp, value=pv)
    else:
        out["p_max"] = None
    out.update(motion_summary(b, th) if th is not None else
               dict(status_source="not recorded", status=None, status_bits=None, moved=[], motions={},
                    moved_at=None))
    if b.half_extents is not None:
        out["front_area"] = 4.0 * half_along(b, np.cross(n, UP)) * vertical_half(b)
    return out


def _wall_at(ws: WallSeries, k: int) -> dict:
    h = ws.height[k]
    return dict(t=float(ws.t[k]), force=ws.force[k], magnitude=float(np.linalg.norm(ws.force[k])),
                normal=float(ws.normal[k]), moment_base=float(ws.moment_base[k]),
                height_of_application=h, height_of_application_z=h + ws.base_z if math.isfinite(h) else None)


def wall_raw_peak(run: Run, ws: WallSeries, n) -> dict:
    """The wall's every-step peak (/bodies_wall), else the largest row of the wall series."""
    if run.wall_peak is not None and len(run.wall_peak["t"]):
        return raw_peak(run.wall_peak["t_peak"], run.wall_peak["force_peak"], n,
                        "/bodies_wall/force_peak: the step of largest |sum of the tiles' forces| in each interval")
    src = ("largest interval mean (no /bodies_wall)" if run.version >= 2 else
           "last step of each host sync (format version 1: aliased, not a peak)")
    return raw_peak(ws.t, ws.force, n, src)


def particle_force_check(run: Run, frames) -> dict | None:
    """Compare each body's force row (the last step of the sync, what the frames store) with the sum
    of its particles' forces in the frame of the same time (``frame_particle_forces``): the largest
    difference relative to the largest |force|."""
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


def interval_mean_check(run: Run) -> dict | None:
    """force_mean x interval against the difference of the stored every-step impulse over each
    interval (both float32 sums of the same F dt on the device: equal to float32 rounding, which
    grows with the number of steps and |J|): largest difference [N s] and relative to max |J|."""
    worst, scale, used = 0.0, 0.0, 0
    for b in run.bodies:
        if not b.has_means or b.interval is None or b.impulse is None or len(b.t) < 2:
            continue
        d = np.abs(b.force_mean[1:] * b.interval[1:, None] - np.diff(b.impulse, axis=0))
        worst = max(worst, float(d.max()))
        scale = max(scale, float(np.abs(b.impulse).max()))
        used += 1
    if not used:
        return None
    return dict(bodies=used, max_abs_diff=worst, max_rel_diff_to_impulse=worst / scale if scale > 0 else 0.0,
                expected="float32 rounding of the device sums (about n_steps x 1.2e-7 x |J|)")



def wall_summary(run: Run, ws: WallSeries | None, n: np.ndarray, bodies: dict, W: float) -> dict | None:
    """The wall's totals from its series ``ws`` and the tiles' summaries ``bodies`` (body_summary):
    tiles moved per motion, peak resultant / normal, final row, largest overturning moment, impulse,
    raw and filtered peaks and the impact. None without wall tiles."""
    if ws is None:
        return None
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
    wall["raw_peak"] = wall_raw_peak(run, ws, n)
    pk = peak_records(ws.t, ws.impulse, n, W, ws.moment_impulse)
    if pk["filtered_peak"] is not None:
        h = pk["filtered_peak"]["height_of_application"]
        pk["filtered_peak"]["height_of_application_z"] = h + ws.base_z if h is not None else None
    wall.update(pk)
    return wall


def body_pressure_map(run: Run, peaks: dict[str, np.ndarray], n: np.ndarray) -> dict:
    """Per body: (x (M,3) world positions at the first pose, peak pressure (M,) [Pa]) of its surface
    particles facing the flow (outermost layer, outward normal . n < -0.5, where the run stores depth
    and normal_local; else every particle), from the per-particle peaks over the frames ``peaks``
    (read.read_body_pressure_peaks; -inf, never loaded, shown as 0). Needs every body's x_local."""
    out = {}
    for b in run.bodies:
        R = b.rotation0()
        pos = b.pose[0, :3] if b.pose is not None and len(b.pose) else b.com0
        keep = np.ones(len(b.particle_index), bool)
        if b.depth is not None and len(b.depth) == len(keep) and len(keep):
            keep &= b.depth <= b.depth.min() * 1.01 + 1e-9
        if b.normal_local is not None and len(b.normal_local) == len(keep):
            facing = (b.normal_local @ R.T) @ n < -0.5
            if np.any(keep & facing):
                keep &= facing
        pk = np.where(np.isfinite(peaks[b.name]), peaks[b.name], 0.0)
        out[b.name] = ((b.x_local @ R.T + pos)[keep], pk[keep])
    return out
