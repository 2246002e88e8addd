"""The tables of ``lavastruct report``: ``loads.csv`` (per body and row) and ``summary.json``.

Numbers come from ``report/loads.py``; this module lays them out and writes them. The CSV has the
columns :data:`CSV_COLUMNS` (units :data:`CSV_UNITS`), time-major then in the run's body order,
numbers written with ``%.10g`` (and ``+ 0.0``, no "-0"); the JSON rounds every float to 10
significant digits (NaN / inf as null). Files are written to a temporary name and renamed, so the
same run always gives the same bytes and a reader never sees a partial file.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from ..io.layout import Bodies, Root
from .loads import BOX_HALF_POWER_FW, DEFAULT_FILTER_MS, IMPACT_FRACTION, body_impulse, body_moment_base, \
    body_motion, body_summary, check_filter_ms, interval_mean_check, particle_force_check, run_thresholds, \
    wall_series, wall_summary
from .read import Run

CSV_COLUMNS = ("t", "tile", "Fx", "Fy", "Fz", "Mx", "My", "Mz", "p_max", "impulse", "dx_h", "lift", "tilt")
CSV_UNITS = ("s", "", "N", "N", "N", "N m", "N m", "N m", "Pa", "N s", "m", "m", "deg")

FILTER_PRACTICE = (
    "centred moving average (box filter) of width W of the fluid load, computed exactly from the every-step "
    "impulse J: F_W(t) = (J(t + W/2) - J(t - W/2)) / W, J linear between the stored rows (exact up to the row "
    "spacing at each end of the window). Low-pass filtering removes the SPH acoustic noise above the "
    "structure's response frequencies, as is done for SPH pressure signals; impulsive loads are then "
    "characterised by their rise time, duration and impulse against the structure's natural period, as in the "
    "PROVERBS guidance for wave-impact loads on vertical structures (Oumeraci et al. 2001, Probabilistic Design "
    "Tools for Vertical Breakwaters). A box filter of width W has its first zero at 1/W Hz and its half-power "
    "(-3 dB) point at 0.443/W Hz.")
FILTER_DEFAULT_REASON = (
    "10 ms: long against the noise it removes (on a coarse dam-break impact the last-step rows swung by 64 N "
    "row to row while 5 ms means stayed within 5 N of the 50 ms average), at least two host-sync intervals of "
    "a default run (20 steps, about 5 ms there) so the interpolation of J at the window ends stays small, and "
    "short against the rise times of a surge impact (tens of ms and more); it keeps load content below about "
    "44 Hz. A structure with a natural period T_n shorter than about 4 W needs a smaller --filter-ms, or the "
    "dynamic check with the impulse.")
DESIGN_USE = dict(
    quasi_static_design_load="filtered_peak (normal component, with its moment and height of application)",
    dynamic_check="impact: impulse, duration and mean force (against the structure's natural period)",
    upper_bound_only="raw_peak (the largest single-step force: contains the SPH acoustic noise)")


def load_table(run: Run, n: np.ndarray):
    """loads.csv as arrays: t (R,), body index (R,) into run.bodies, values (R,11) = Fx, Fy, Fz [N],
    Mx, My, Mz [N m] (interval means where stored, else the last step), p_max [Pa], |impulse| [N s],
    dx_h [m], lift [m], tilt [deg]; time-major, then in the run's body order."""
    ts, ids, vals = [], [], []
    for i, b in enumerate(run.bodies):
        M = body_moment_base(b, n)
        J, _ = body_impulse(b)
        pm = b.p_max if b.p_max is not None else np.full(len(b.t), np.nan)
        mo = body_motion(b)
        ts.append(b.t)
        ids.append(np.full(len(b.t), i))
        vals.append(np.column_stack([b.load(), M, pm, np.linalg.norm(J, axis=1), mo["dx_h"], mo["lift"],
                                     mo["tilt"]]))
    t, ids, vals = np.concatenate(ts), np.concatenate(ids), np.concatenate(vals)
    order = np.lexsort((ids, np.round(t, 12)))
    return t[order], ids[order], vals[order]


def write_csv(run: Run, n: np.ndarray, path: Path) -> int:
    t, ids, vals = load_table(run, n)
    names = [b.name for b in run.bodies]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    fmt = ",".join(["%.10g"] * (len(CSV_COLUMNS) - 2))
    tt = (t + 0.0).tolist()                   # + 0.0: no "-0"
    vv = (vals + 0.0).tolist()
    for k in range(len(tt)):
        w.writerow(["%.10g" % tt[k], names[ids[k]], *(fmt % tuple(vv[k])).split(",")])
    write_text(path, buf.getvalue())
    return len(tt)


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return float(format(v, ".10g")) if math.isfinite(v) else None
    return o


def filter_info(W: float, t_rows) -> dict:
    dt_rows = np.diff(np.asarray(t_rows, np.float64))
    spacing = float(np.median(dt_rows)) if len(dt_rows) else None
    return dict(method="centred moving average (box filter) from the every-step impulse", width_s=W,
                width_ms=W * 1e3, first_zero_hz=1.0 / W, half_power_hz=BOX_HALF_POWER_FW / W,
                formula="F_W(t) = (J(t + W/2) - J(t - W/2)) / W, J linear between rows; only rows whose window "
                        "lies inside the record", row_spacing_s=spacing, practice=FILTER_PRACTICE,
                default_ms=DEFAULT_FILTER_MS, default_reason=FILTER_DEFAULT_REASON,
                impact_definition=f"t_start..t_end: first to last crossing of {IMPACT_FRACTION:g} x the peak "
                                  "filtered normal force; impulse = (J(t_end) - J(t_start)) . n, mean = impulse / "
                                  "duration")


def summarize(run: Run, n: np.ndarray, n_source: str, particle_frames=None,
              filter_ms: float = DEFAULT_FILTER_MS) -> dict:
    W = check_filter_ms(filter_ms) * 1e-3
    th = run_thresholds(run)
    ws = wall_series(run, n)
    bodies = {b.name: body_summary(b, n, th, W) for b in run.bodies}
    notes = list(run.notes)
    for b in run.bodies:
        if b.impulse is None:
            notes.append(f"{b.name}: no '{Bodies.IMPULSE}' dataset; impulse integrated over output times only")
        if b.p_max is None:
            notes.append(f"{b.name}: no '{Bodies.P_MAX}' dataset; p_max not available")
        if b.torque_base is None:
            notes.append(f"{b.name}: no '{Bodies.TORQUE_BASE}' dataset; moments computed from torque_com and force")
        if bodies[b.name].get("filtered_peak") is None:
            notes.append(f"{b.name}: the record is shorter than the filter width {W:g} s; no filtered peak")
    if run.attrs.get(Root.STATUS) not in (None, Root.STATUS_OK):
        notes.append(f"the run ended with status {run.attrs.get(Root.STATUS)!r}: loads up to its last stored row")
    times = sorted({float(x) for b in run.bodies for x in b.t})
    finfo = filter_info(W, times)
    if finfo["row_spacing_s"] and W < 2 * finfo["row_spacing_s"]:
        notes.append(f"filter width {W:g} s is less than two row spacings ({finfo['row_spacing_s']:g} s): the "
                     "filtered load is close to the interval means and its window ends are interpolated")
    wall = wall_summary(run, ws, n, bodies, W)
    if wall is None:
        notes.append("no wall tiles (kind 'tile') in the run; wall totals skipped")
    out = dict(run=run.path.name, format_version=run.attrs.get(Root.FORMAT_VERSION),
               units=dict(t="s", force="N", moment="N m", pressure="Pa", impulse="N s", length="m",
                          angle="deg", frequency="Hz"),
               run_status=run.attrs.get(Root.STATUS), times=len(times), frames=run.n_frames,
               t_start=times[0] if times else None, t_end=times[-1] if times else None,
               wall_normal=n, wall_normal_source=n_source,
               load_series=("interval means (force_mean, torque_*_mean): loads.csv Fx..Mz and the peak / mean "
                            "tables" if all(b.has_means for b in run.bodies) else
                            "last step of each host sync (no interval means in this file): loads.csv Fx..Mz and "
                            "the peak / mean tables; they alias the acoustic noise"),
               filter=finfo, design_use=DESIGN_USE, motion_thresholds=th.as_dict(),
               wall=wall, bodies=bodies,
               checks=dict(particle_force_sum=particle_force_check(run, particle_frames),
                           interval_mean_vs_impulse=interval_mean_check(run)), notes=notes)
    return _clean(out)


def write_summary(summary: dict, path: Path):
    write_text(path, json.dumps(summary, indent=2) + "\n")


def write_text(path: Path, text: str):
    """Write ``text`` to a temporary file beside ``path`` and rename it over ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
