"""``lavastruct report RUN``: structural loads from a stored run (never re-simulates).

Writes beside the run (or into ``out``): ``loads.csv``, ``summary.json`` and, if matplotlib is
installed, ``forces.png``, ``wall_front.png`` and ``flow.png``; ``probes.csv`` when the run has /probes
(``report/probes.py``; a run with probes but no bodies gets only that).

The package: ``read.py`` reads the run (names from ``io/layout.py``, shared with the writer),
``loads.py`` derives the loads (pure functions), ``tables.py`` writes loads.csv and summary.json,
``figures.py`` the PNGs, ``probes.py`` probes.csv; this module runs them in order. The names below
(``__all__``) are the package's public API.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..io.layout import Root
from . import loads as L
from . import probes as P
from . import read as R
from . import tables as T
from .loads import DEFAULT_FILTER_MS, wall_normal, wall_series
from .read import Body, Run, ReportError, frame_particle_forces, read_run, run_status
from .tables import CSV_COLUMNS, CSV_UNITS

__all__ = ["make_report", "ReportError", "Report", "Run", "Body", "read_run", "run_status", "wall_normal",
           "wall_series", "frame_particle_forces", "body_pressure_peaks", "CSV_COLUMNS", "CSV_UNITS",
           "DEFAULT_FILTER_MS"]


@dataclass
class Report:
    run_file: Path
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    figures_skipped: str | None = None
    summary: dict | None = None
    rows: int = 0
    probe_rows: int = 0
    run_status: dict | None = None


def _progress(enabled):
    if enabled is False:
        return None
    from tqdm.auto import tqdm

    def bar(it, **kw):
        return tqdm(it, disable=None if enabled is None else not enabled, leave=False, **kw)
    return bar


class _Stages:
    """A top-level bar over the report's stages (reading, tables, figures)."""

    def __init__(self, bar, total):
        self.b = bar(range(total), desc="report", unit="stage") if bar else None
        self.started = False

    def next(self, what):
        if self.b is None:
            return
        if self.started:
            self.b.update(1)
        self.started = True
        self.b.set_postfix_str(what)

    def close(self):
        if self.b is not None:
            self.b.update(1)
            self.b.close()


def make_report(run, out=None, times=None, normal=None, figures: bool = True, color_by: str = "force",
                progress=None, filter_ms: float = DEFAULT_FILTER_MS) -> Report:
    """Read ``run`` (a run directory or its result.h5) and write the report.

    times: output times for the flow view (default: first frame, the wall's peak, last frame).
    normal: the wall normal (3 numbers) instead of the scene's / the mean force direction.
    progress: None = a bar on a terminal only, True/False to force it.
    filter_ms: width W [ms] of the centred moving average of the loads (filtered peak, impact).
    """
    run_file = R.resolve_run_file(run)
    L.check_filter_ms(filter_ms)            # before anything is written
    out_dir = Path(out) if out else run_file.parent
    bar = _progress(progress)
    rep = Report(run_file=run_file, out_dir=out_dir)
    # probes (report/probes.py): probes.csv whenever the run has /probes; a run with probes but no
    # bodies gets only that (the load report below needs /bodies and refuses a run with neither)
    probes = P.read_probes(run_file)
    if probes is not None and not P.has_bodies(run_file):
        rep.run_status = run_status(run_file)
        out_dir.mkdir(parents=True, exist_ok=True)
        rep.probe_rows = P.write_csv(probes, out_dir / "probes.csv")
        rep.files.append(out_dir / "probes.csv")
        return rep
    stages = _Stages(bar, 3 if figures else 2)
    stages.next("reading")
    r = read_run(run_file, bar)
    n, n_src = wall_normal(r, normal)
    out_dir.mkdir(parents=True, exist_ok=True)
    stages.next("tables")
    rep.rows = T.write_csv(r, n, out_dir / "loads.csv")
    summary = T.summarize(r, n, n_src, r.particle_forces, filter_ms=filter_ms)
    rep.run_status = run_status(run_file)
    if rep.run_status["status"] != Root.STATUS_OK:  # issue 14: an unfinished run's loads stop early, say so
        summary["run_incomplete"] = dict(rep.run_status, note="the run did not finish: every series, peak and "
                                         "impulse covers only the time up to t")
    T.write_summary(summary, out_dir / "summary.json")
    rep.files += [out_dir / "loads.csv", out_dir / "summary.json"]
    rep.summary = summary
    if probes is not None:
        rep.probe_rows = P.write_csv(probes, out_dir / "probes.csv")
        rep.files.append(out_dir / "probes.csv")
    if figures:
        stages.next("figures")
        try:
            from . import figures as F
        except ImportError as e:
            rep.figures_skipped = (f"matplotlib is not installed ({e}); install the extra: "
                                   "pip install 'lavastruct[plots]'")
        else:
            rep.files += _figures(F, r, n, summary, out_dir, times, color_by, bar)
    stages.close()
    return rep


def body_pressure_peaks(path, run: Run, n, progress=None) -> dict | None:
    """Per body: (x (M,3) [m], peak pressure (M,) [Pa]) of its particles facing the flow
    (loads.body_pressure_map of read.read_body_pressure_peaks); None if the run stores no body_p or
    some body has no x_local. ``path``: the run file (``run.path``)."""
    if any(b.x_local is None for b in run.bodies):
        return None
    peaks = R.read_body_pressure_peaks(path, run, progress)
    return None if peaks is None else L.body_pressure_map(run, peaks, n)


def _figures(F, r: Run, n, summary, out_dir: Path, times, color_by, bar) -> list[Path]:
    files = []
    ws = wall_series(r, n)
    p = out_dir / "forces.png"
    F.forces_figure(r, n, ws, p, W=(summary.get("filter") or {}).get("width_s"))
    files.append(p)
    pmap = body_pressure_peaks(r.path, r, n, bar)
    p = out_dir / "wall_front.png"
    F.wall_front_figure(r, n, summary, p, color_by=color_by, pressure_map=pmap)
    files.append(p)
    frames = R.frame_times(r.path)
    if frames:
        if not times:
            wall = summary.get("wall") or {}
            peak = (wall.get("peak_resultant") or {}).get("t")
            times = [frames[0][1]] + ([peak] if peak is not None else []) + [frames[-1][1]]
        picked = R.pick_frames(frames, times)
        it = bar(picked, desc="flow frames", unit="frame") if bar else picked
        flow = [R.read_flow_frame(r.path, key) for key, _ in it]
        p = out_dir / "flow.png"
        F.flow_figure(r, n, flow, p)
        files.append(p)
    return files
