"""``lavastruct report RUN``: structural loads from a stored run (never re-simulates).

Writes beside the run (or into ``out``): ``loads.csv``, ``summary.json`` and, if matplotlib is
installed, ``forces.png``, ``wall_front.png`` and ``flow.png``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from . import loads as L
from .loads import ReportError

__all__ = ["make_report", "ReportError", "Report"]


@dataclass
class Report:
    run_file: Path
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    figures_skipped: str | None = None
    summary: dict | None = None
    rows: int = 0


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
                progress=None) -> Report:
    """Read ``run`` (a run directory or its result.h5) and write the report.

    times: output times for the flow view (default: first frame, the wall's peak, last frame).
    normal: the wall normal (3 numbers) instead of the scene's / the mean force direction.
    progress: None = a bar on a terminal only, True/False to force it.
    """
    run_file = L.resolve_run_file(run)
    out_dir = Path(out) if out else run_file.parent
    bar = _progress(progress)
    rep = Report(run_file=run_file, out_dir=out_dir)
    stages = _Stages(bar, 3 if figures else 2)
    stages.next("reading")
    r = L.read_run(run_file)
    n, n_src = L.wall_normal(r, normal)
    out_dir.mkdir(parents=True, exist_ok=True)
    stages.next("tables")
    rep.rows = L.write_csv(r, n, out_dir / "loads.csv")
    summary = L.summarize(r, n, n_src, L.frame_particle_forces(run_file, r, bar))
    L.write_summary(summary, out_dir / "summary.json")
    rep.files += [out_dir / "loads.csv", out_dir / "summary.json"]
    rep.summary = summary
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


def _figures(F, r: L.Run, n, summary, out_dir: Path, times, color_by, bar) -> list[Path]:
    files = []
    ws = L.wall_series(r, n)
    p = out_dir / "forces.png"
    F.forces_figure(r, n, ws, p)
    files.append(p)
    pmap = L.body_pressure_peaks(r.path, r, n, bar)
    p = out_dir / "wall_front.png"
    F.wall_front_figure(r, n, summary, p, color_by=color_by, pressure_map=pmap)
    files.append(p)
    frames = L.frame_times(r.path)
    if frames:
        if not times:
            wall = summary.get("wall") or {}
            peak = (wall.get("peak_resultant") or {}).get("t")
            times = [frames[0][1]] + ([peak] if peak is not None else []) + [frames[-1][1]]
        picked = L.pick_frames(frames, times)
        it = bar(picked, desc="flow frames", unit="frame") if bar else picked
        flow = [L.read_flow_frame(r.path, key) for key, _ in it]
        p = out_dir / "flow.png"
        F.flow_figure(r, n, flow, p)
        files.append(p)
    return files
