"""``probes.csv`` of ``lavastruct report``: the /probes time series of a run (README "Probes").

Long format, time-major, probes in scene order (the /probes ``names`` attribute), columns
``t,probe,quantity,value,vx,vy,vz,coverage``:
  t [s] sample time (t^n of the step); probe (name); quantity ("pressure" | "velocity" | "height");
  value: pressure [Pa], height above the gauge foot [m] or speed |v| [m/s]; vx, vy, vz [m/s] for
  velocity probes only (empty otherwise); coverage [-] kernel-weighted fluid fraction.
Numbers are written with ``%.10g`` (and ``+ 0.0``, no "-0"), so the same run always gives the same bytes.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from ..io.layout import FORMAT, Bodies, Probes, Root
from .read import is_hdf5
from .tables import write_text

CSV_COLUMNS = ("t", "probe", "quantity", "value", "vx", "vy", "vz", "coverage")
CSV_UNITS = ("s", "", "", "Pa | m | m/s", "m/s", "m/s", "m/s", "")


def _open(run_file: Path):
    """The run file opened read-only, or None if it is not a readable lavastruct run (the load
    report's reader then says why)."""
    import h5py

    try:
        if not is_hdf5(run_file):
            return None
        f = h5py.File(run_file, "r")
    except OSError:
        return None
    fmt = f.attrs.get(Root.FORMAT)
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != FORMAT:
        f.close()
        return None
    return f


def has_bodies(run_file: Path) -> bool:
    """True if the run stored rigid bodies (a /bodies group listing at least one)."""
    f = _open(run_file)
    if f is None:
        return True  # let the load report's reader report what is wrong with the file
    with f:
        if Bodies.GROUP not in f:
            return False
        names = f[Bodies.GROUP].attrs.get(Bodies.NAMES)
        return bool(json.loads(names)) if isinstance(names, str) else len(f[Bodies.GROUP]) > 0


def _names(g) -> list:
    """The probe names of /probes ``g``: its names attribute (scene order), else its groups, sorted."""
    names = g.attrs.get(Probes.NAMES)
    return json.loads(names) if isinstance(names, str) else sorted(g.keys())


def _probe(g, name) -> dict:
    h = g[name]
    q = h.attrs[Probes.QUANTITY]
    q = q.decode() if isinstance(q, bytes) else str(q)
    return dict(name=str(name), quantity=q, t=h[Probes.T][()].astype(np.float64),
                value=h[Probes.VALUE][()].astype(np.float64), coverage=h[Probes.COVERAGE][()].astype(np.float64))


def read_probes(run_file: Path) -> list[dict] | None:
    """Every probe of the run in scene order: dict(name, quantity, t (K,) [s], value (K,) or (K,3),
    coverage (K,)); None if the run has no /probes group (or is not a readable run)."""
    f = _open(run_file)
    if f is None:
        return None
    with f:
        if Probes.GROUP not in f:
            return None
        g = f[Probes.GROUP]
        return [_probe(g, name) for name in _names(g)]


def read_probe(run_file: Path, name: str) -> dict | None:
    """Probe ``name`` of the run as :func:`read_probes` gives it: dict(name, quantity, t (K,) [s], value
    (K,) [Pa | m] or (K,3) [m/s], coverage (K,) [-]), float64; None if the run has no such probe (or is
    not a readable run)."""
    f = _open(run_file)
    if f is None:
        return None
    with f:
        g = f.get(Probes.GROUP)
        return _probe(g, name) if g is not None and name in g else None


def write_csv(probes: list[dict], path: Path) -> int:
    """Write probes.csv (module docstring); returns the number of data rows."""
    ts, ids, rows = [], [], []
    for i, pr in enumerate(probes):
        t, val, cov = pr["t"], pr["value"], pr["coverage"]
        if pr["quantity"] == Probes.VECTOR_QUANTITY:
            vals = np.column_stack([np.linalg.norm(val, axis=1), val, cov]) if len(t) else np.zeros((0, 5))
        else:
            vals = np.column_stack([val, np.full((len(t), 3), np.nan), cov]) if len(t) else np.zeros((0, 5))
        ts.append(t)
        ids.append(np.full(len(t), i))
        rows.append(vals)
    t = np.concatenate(ts) if ts else np.zeros(0)
    ids = np.concatenate(ids) if ids else np.zeros(0, int)
    vals = np.concatenate(rows) if rows else np.zeros((0, 5))
    order = np.lexsort((ids, np.round(t, 12)))  # time-major, then scene order
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    tt, vv = (t[order] + 0.0).tolist(), (vals[order] + 0.0).tolist()
    for k, i in enumerate(ids[order].tolist()):
        pr = probes[i]
        cells = ["%.10g" % v for v in vv[k]]
        if pr["quantity"] != Probes.VECTOR_QUANTITY:
            cells[1:4] = ["", "", ""]  # vx, vy, vz only for velocity probes
        w.writerow(["%.10g" % tt[k], pr["name"], pr["quantity"], *cells])
    write_text(path, buf.getvalue())
    return len(tt)


__all__ = ["read_probes", "read_probe", "has_bodies", "write_csv", "CSV_COLUMNS"]
