"""Tables (CSV, markdown, JSON, Parquet) and figures (Pareto front, exceedance curves) of a study / sweep."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path


def pareto_flags(points: list[tuple[float, float]]) -> list[bool]:
    """Point i = (error, wall) is on the front iff no other point has both a smaller error and a smaller
    wall time (strictly)."""
    return [not any(e2 < e and w2 < w for k, (e2, w2) in enumerate(points) if k != i)
            for i, (e, w) in enumerate(points)]


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def write_csv(rows: list[dict], columns: list[str], path: Path):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in columns])


def write_md(rows: list[dict], columns: list[str], path: Path, title: str = "", notes: list[str] = ()):
    lines = [f"## {title}", ""] if title else []
    lines += ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c)).replace("|", "\\|").replace("\n", " ")[:200]
                                      for c in columns) + " |")
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    path.write_text("\n".join(lines) + "\n")


def write_json(obj: dict, path: Path):
    path.write_text(json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n")


def write_parquet(rows: list[dict], columns: list[str], path: Path) -> str | None:
    """Parquet through pyarrow; returns a note instead when pyarrow is not importable."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return ("pyarrow is not installed: no sweep.parquet (pip install pyarrow, or pip install -e '.[study]'); "
                "the CSV holds the same rows")
    cols = {}
    for c in columns:
        vals = [_fmt(r.get(c)) if isinstance(r.get(c), (list, dict)) else r.get(c) for r in rows]
        try:
            cols[c] = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types (e.g. numbers and words): as text
            cols[c] = pa.array([None if v is None else _fmt(v) for v in vals], pa.string())
    pq.write_table(pa.table(cols), path)
    return None


def pareto_png(rows: list[dict], path: Path, metric: str) -> str | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        return f"matplotlib is not installed ({e}): no pareto.png"
    pts = [r for r in rows if r.get("pareto") is not None]
    if not pts:
        return "no member with a positive finite error and wall time: no pareto.png"
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    off = [r for r in pts if not r["pareto"]]
    on = sorted((r for r in pts if r["pareto"]), key=lambda r: r["wall_s"])
    ax.scatter([r["wall_s"] for r in off], [r["error"] for r in off], c="0.6", label="dominated")
    ax.plot([r["wall_s"] for r in on], [r["error"] for r in on], "o-", c="C3", label="Pareto front")
    for r in pts:  # each point names its member and its values: readable whatever ticks the range gets
        ax.annotate(f"{r['label']} ({r['wall_s']:.3g} s, {r['error']:.2g})", (r["wall_s"], r["error"]),
                    textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    def _minor_for(values):
        """Minor tick labels: every minor tick when the data span less than a decade (no major tick may
        fall inside), else the 2 and 5 of each decade only (all minor labels of a wide range overlap)."""
        v = [x for x in values if x > 0]
        narrow = bool(v) and max(v) / min(v) < 10.0

        def fmt(x, _pos):
            m = x / 10 ** math.floor(math.log10(x)) if x > 0 else 0
            return f"{x:g}" if narrow or abs(m - 2) < 1e-6 or abs(m - 5) < 1e-6 else ""
        return FuncFormatter(fmt)

    ax.xaxis.set_minor_formatter(_minor_for([r["wall_s"] for r in pts]))
    ax.yaxis.set_minor_formatter(_minor_for([r["error"] for r in pts]))
    ax.set_xlabel("wall time of the run loop [s]")
    ax.set_ylabel(f"error ({metric})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return None


def exceedance_png(rows: list[dict], path: Path) -> str | None:
    """Empirical P(load > x) of the peak tile load over the ok members: each tile's filtered peak normal
    force and the largest of them (step function, P = (n - k) / n above the k-th smallest of n values)."""
    series: dict[str, list[float]] = {}
    for r in rows:
        if r.get("status") == "ok" and r.get("tile_peaks"):
            for k, v in r["tile_peaks"].items():
                series.setdefault(k, []).append(v)
            series.setdefault("max over tiles", []).append(max(r["tile_peaks"].values()))
    if not series:
        return "no ok member with tile loads: no exceedance.png"
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        return f"matplotlib is not installed ({e}): no exceedance.png"
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for name, vals in series.items():
        x = np.sort(np.asarray(vals))
        n = len(x)
        p = (n - np.arange(1, n + 1)) / n
        ax.step(np.r_[x[0], x], np.r_[1.0, p], where="post", lw=2.5 if name == "max over tiles" else 1,
                c="k" if name == "max over tiles" else None, label=name)
    ax.set_xlabel("filtered peak normal force of a tile [N]")
    ax.set_ylabel("P(load > x)")
    ax.set_ylim(0, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return None
