"""SPHERIC Benchmark Test 2 (Kleefsman et al. 2005, J. Comput. Phys. 206:363): the measured
series of the MARIN dam break against a box and the metrics that compare a run with them; used by
tests/test_spheric_test2.py (coarse, CPU) and benchmarks/spheric_test2.py (dp ladder, GPU).
Scene: scenarios/spheric_test2.toml. Data, source and what was done to it:
data/spheric_test2/README.md.

Metrics (all take (t, values) arrays, SI units):
- arrival time at a pressure sensor: first time the signal reaches ARRIVAL_FRACTION (10%) of the
  experimental first-impact peak (P1: 1124 Pa), linearly interpolated between samples. 10% because
  it is ~15 x the sensor's pre-arrival noise (P1: -71..+25 Pa, std 14 Pa), while the measured
  signal crosses it within one sample (0.393 -> 0.394 s: 0 to 1.9 kPa in 1 ms), so the time
  hardly depends on the fraction in the experiment; in SPH the front is a smeared particle film
  whose kernel-interpolated pressure rises over ~2h / u, and a low fraction dates the start of
  that rise rather than a point of the ramp that depends on the smearing.
- first-impact peak: the maximum over [t_arrival, t_arrival + PEAK_WINDOW] (50 ms: the measured
  P1 peaks 21 ms after arrival and has fallen to 0.7 x the peak 50 ms after it), raw and after a
  moving mean over SMOOTH_WIDTH (10 ms: over it the measured peak is 9.9 kPa; the SPH probe also
  carries acoustic oscillations of period ~ 4 h / c0, a few ms, which the mean takes out).
- water height: RMS of (run - experiment) over [0, 2 s] at the experiment's sample times, divided
  by the experimental range (max - min) over the same window.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parent / "data" / "spheric_test2"
PRESSURE_SENSORS = tuple(f"P{i}" for i in range(1, 9))
HEIGHT_GAUGES = tuple(f"H{i}" for i in range(1, 5))
ARRIVAL_FRACTION = 0.1
PEAK_WINDOW = 0.05  # s after the arrival
SMOOTH_WIDTH = 0.01  # s, moving mean for the smoothed peak
HEIGHT_T_END = 2.0  # s, window of the gauge RMS


@cache
def _table(kind: str) -> tuple[tuple[str, ...], np.ndarray]:
    path = DATA_DIR / f"{kind}.csv"
    with open(path) as f:
        header = f.readline().strip().split(",")
    return tuple(header), np.loadtxt(path, delimiter=",", skiprows=1)


def reference(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], value [Pa or m]) of the measured sensor P1..P8 or gauge H1..H4 (copies)."""
    kind = "pressure" if name in PRESSURE_SENSORS else "height" if name in HEIGHT_GAUGES else None
    if kind is None:
        raise KeyError(f"unknown SPHERIC Test 2 sensor {name!r} (P1..P8, H1..H4)")
    header, d = _table(kind)
    col = next(i for i, h in enumerate(header) if h.split("_")[0] == name)
    return d[:, 0].copy(), d[:, col].copy()


def probe_series(run_dir, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], value) of probe `name` of a run (its directory or result.h5; report.probes.read_probe);
    KeyError if the run has no such probe."""
    from ..io.layout import Probes
    from ..report.probes import read_probe, read_probes
    from ..report.read import resolve_run_file

    path = resolve_run_file(run_dir)
    pr = read_probe(path, name)
    if pr is None:
        have = sorted(p["name"] for p in read_probes(path) or [])
        raise KeyError(f"{path}: no probe {name!r} under /{Probes.GROUP} (have: {', '.join(have) or 'none'})")
    return pr["t"], pr["value"]


def _clean(t, v):
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    if v.ndim != 1 or t.shape != v.shape:
        raise ValueError(f"expected 1-D arrays of equal length, got t {t.shape}, values {v.shape}")
    return t, np.nan_to_num(v, nan=0.0)  # a probe without fluid around it reads no pressure / no water


def reference_peak(name: str = "P1", t_max: float = 1.0) -> float:
    """Largest measured value of `name` before t_max (P1: the first impact, 11239 Pa at 0.415 s)."""
    t, v = reference(name)
    return float(v[t < t_max].max())


def arrival_time(t, values, threshold: float) -> float:
    """First time `values` reaches `threshold`, linearly interpolated between the two samples
    around the crossing; nan if it never does."""
    t, v = _clean(t, values)
    above = np.nonzero(v >= threshold)[0]
    if above.size == 0:
        return float("nan")
    i = int(above[0])
    if i == 0:
        return float(t[0])
    f = (threshold - v[i - 1]) / (v[i] - v[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def moving_mean(t, values, width: float) -> np.ndarray:
    """Mean of the samples within +-width/2 of each sample time (non-uniform sampling allowed)."""
    t, v = _clean(t, values)
    c = np.concatenate([[0.0], np.cumsum(v)])
    lo = np.searchsorted(t, t - 0.5 * width, side="left")
    hi = np.searchsorted(t, t + 0.5 * width, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def first_peak(t, values, t_arrival: float, window: float = PEAK_WINDOW) -> tuple[float, float]:
    """(peak value, its time): the maximum over [t_arrival, t_arrival + window]; (nan, nan) if the
    signal never arrived or the window holds no sample."""
    t, v = _clean(t, values)
    if not np.isfinite(t_arrival):
        return float("nan"), float("nan")
    m = (t >= t_arrival - 1e-12) & (t <= t_arrival + window)
    if not m.any():
        return float("nan"), float("nan")
    k = int(np.argmax(np.where(m, v, -np.inf)))
    return float(v[k]), float(t[k])


def impact_metrics(t, values, name: str = "P1") -> dict:
    """Arrival time and first-impact peak (raw and 10 ms moving mean) of a pressure series against
    the measured sensor `name`; the threshold is ARRIVAL_FRACTION of the measured peak."""
    ref_peak = reference_peak(name)
    thr = ARRIVAL_FRACTION * ref_peak
    t_ref, v_ref = reference(name)
    out = {"threshold": thr}
    for key, (tt, vv) in {"exp": (t_ref, v_ref), "sph": _clean(t, values)}.items():
        ta = arrival_time(tt, vv, thr)
        pk, tp = first_peak(tt, vv, ta)
        pks, _ = first_peak(tt, moving_mean(tt, vv, SMOOTH_WIDTH), ta)
        out.update({f"arrival_{key}": ta, f"peak_{key}": pk, f"peak_time_{key}": tp, f"peak_smoothed_{key}": pks})
    out["arrival_error"] = out["arrival_sph"] - out["arrival_exp"]
    out["peak_ratio"] = out["peak_sph"] / out["peak_exp"]
    out["peak_smoothed_ratio"] = out["peak_smoothed_sph"] / out["peak_smoothed_exp"]
    return out


def height_rms(t, values, name: str, t_end: float = HEIGHT_T_END) -> dict:
    """RMS of (run - measured) height of gauge `name` over [0, t_end] at the measured sample times
    the run covers (run linearly interpolated), absolute [m] and relative to the measured range."""
    t, v = _clean(t, values)
    t_ref, v_ref = reference(name)
    m = (t_ref <= t_end) & (t_ref >= t[0]) & (t_ref <= t[-1])
    if m.sum() < 2:
        return {"rms": float("nan"), "range_exp": float("nan"), "rms_rel": float("nan"), "t_covered": 0.0}
    err = np.interp(t_ref[m], t, v) - v_ref[m]
    rng = float(v_ref[t_ref <= t_end].max() - v_ref[t_ref <= t_end].min())
    rms = float(np.sqrt(np.mean(err**2)))
    return {"rms": rms, "range_exp": rng, "rms_rel": rms / rng, "t_covered": float(t_ref[m][-1])}


def compare_run(run_dir, pressure: tuple[str, ...] = PRESSURE_SENSORS[:4], gauges=HEIGHT_GAUGES) -> dict:
    """Every metric of a finished run: {P1: impact_metrics, ..., H1: height_rms, ...} (front-face
    sensors P1..P4 by default; the top sensors P5..P8 see no first impact of this kind)."""
    out = {}
    for n in pressure:
        out[n] = impact_metrics(*probe_series(run_dir, n), name=n)
    for n in gauges:
        out[n] = height_rms(*probe_series(run_dir, n), name=n)
    return out
