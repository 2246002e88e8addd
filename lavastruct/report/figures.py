"""Figures of the load report (PNG, matplotlib Agg; matplotlib is the optional extra ``plots``).

Import this module only when figures are wanted: it imports matplotlib at the top, and
``lavastruct.report`` turns its absence into a "figures skipped" note.
"""

from __future__ import annotations

import itertools

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
from matplotlib.ticker import MaxNLocator

from ..motion import quat_matrix
from .loads import DEFAULT_FILTER_MS, UP, WallSeries, box_filter
from .read import Body, FlowFrame, Run

DPI = 110
MOVED_MARK = {"slid": "S", "lifted": "L", "toppled": "T", "released": "R"}


def _save(fig: Figure, path):
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI, metadata={"Software": None})


def _hull(p: np.ndarray) -> np.ndarray:
    """Convex hull of 2D points (monotone chain), counter-clockwise."""
    pts = sorted(set(map(tuple, np.round(p, 12))))
    if len(pts) < 3:
        return np.array(pts)

    def turn(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        h = []
        for q in seq:
            while len(h) >= 2 and turn(h[-2], h[-1], q) <= 0:
                h.pop()
            h.append(q)
        return h

    lo, up = half(pts), half(pts[::-1])
    return np.array(lo[:-1] + up[:-1])


def body_outline(b: Body, k: int | None, e1: np.ndarray, e2: np.ndarray) -> np.ndarray | None:
    """The body's box at output index k (None: first pose) projected on the plane (e1, e2)."""
    if b.half_extents is None:
        return None
    if b.pose is not None and len(b.pose):
        kk = 0 if k is None else min(k, len(b.pose) - 1)
        R, c = quat_matrix(b.pose[kk, 3:7]), b.pose[kk, :3]
    else:
        R, c = np.eye(3), b.com0
    corners = np.array(list(itertools.product((-1, 1), repeat=3))) * b.half_extents
    w = corners @ R.T + c
    return _hull(np.stack([w @ e1, w @ e2], axis=1))


def _fmt_force(v: float) -> str:
    a = abs(v)
    if a >= 1e6:
        return f"{v / 1e6:.3g} MN"
    if a >= 1e3:
        return f"{v / 1e3:.3g} kN"
    return f"{v:.3g} N"


def _fmt_pressure(v: float) -> str:
    a = abs(v)
    if a >= 1e6:
        return f"{v / 1e6:.3g} MPa"
    if a >= 1e3:
        return f"{v / 1e3:.3g} kPa"
    return f"{v:.3g} Pa"


def forces_figure(run: Run, n: np.ndarray, ws: WallSeries | None, path, W: float | None = None):
    """Normal force against time for every body (interval means where stored, else the last step of
    each sync), and the wall's resultant with its box-filtered normal force of width W [s]."""
    fig = Figure(figsize=(8, 6.5 if ws is not None else 4), layout="constrained")
    axs = fig.subplots(2 if ws is not None else 1, 1, sharex=True, squeeze=False)[:, 0]
    ax = axs[0]
    tiles = run.bodies
    zs = np.array([b.com0[2] for b in tiles])
    norm = Normalize(zs.min(), zs.max() if zs.max() > zs.min() else zs.min() + 1)
    import matplotlib

    cm = matplotlib.colormaps["viridis"]
    for b in tiles:
        ax.plot(b.t, b.load() @ n, color=cm(norm(b.com0[2])), lw=1.2, label=b.name,
                ls="-" if b.is_tile else "--")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_ylabel("normal force F·n [N]")
    ax.set_title(f"{run.path.parent.name or run.path.name}: force on each body (color: COM height)")
    if len(tiles) <= 12:
        ax.legend(fontsize=7, ncol=2 if len(tiles) > 6 else 1, loc="best")
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cm)
    fig.colorbar(sm, ax=list(axs), label="COM height z [m] (top panel)", shrink=0.9)
    if ws is not None:
        ax2 = axs[1]
        ax2.plot(ws.t, ws.normal, color="C3", lw=1.5, label="wall resultant, normal F·n")
        ax2.plot(ws.t, np.linalg.norm(ws.force, axis=1), color="k", lw=1.0, ls="--", label="|F| resultant")
        W = W if W is not None else DEFAULT_FILTER_MS * 1e-3
        tf, FW = box_filter(ws.t, ws.impulse, W) if ws.impulse is not None else ([], [])
        if len(tf):
            ax2.plot(tf, FW @ n, color="C0", lw=1.5, label=f"filtered normal (box {W * 1e3:.3g} ms)")
        ax2.axhline(0, color="0.6", lw=0.6)
        ax2.set_ylabel("wall force [N]")
        ax2.legend(fontsize=8, loc="best")
    axs[-1].set_xlabel("t [s]")
    _save(fig, path)


def wall_front_figure(run: Run, n: np.ndarray, summary: dict, path, color_by: str = "force",
                      pressure_map: dict | None = None):
    """The wall seen from the fluid side: each tile colored by its peak and its mean normal force
    (or pressure: normal force / frontal area); moved tiles outlined red and marked S/T/R."""
    tiles = [b for b in run.bodies if b.is_tile] or run.bodies
    right = np.cross(n, UP)
    shapes = [(b, body_outline(b, None, right, UP)) for b in tiles]
    shapes = [(b, s) for b, s in shapes if s is not None and len(s) >= 3]
    panels = [("peak", "peak normal force"), ("mean", "mean normal force")]
    use_p = color_by == "pressure"
    ncols = len(panels) + (1 if pressure_map else 0)
    fig = Figure(figsize=(4.6 * ncols, 4.6), layout="constrained")
    axs = fig.subplots(1, ncols, squeeze=False)[0]
    import matplotlib

    cm = matplotlib.colormaps["viridis"]
    for ax, (which, label) in zip(axs, panels):
        vals = []
        for b, _ in shapes:
            s = summary["bodies"][b.name]
            v = s["peak_normal_force"]["value"] if which == "peak" else s["mean_normal_force"]
            if use_p:
                area = s.get("front_area") or 0.0
                v = v / area if area > 0 else 0.0
            vals.append(v)
        vals = np.asarray(vals, dtype=np.float64)
        lo, hi = (min(0.0, vals.min()), max(0.0, vals.max())) if len(vals) else (0.0, 1.0)
        norm = Normalize(lo, hi if hi > lo else lo + 1.0)
        for (b, s), v in zip(shapes, vals):
            moved = summary["bodies"][b.name].get("moved") or []
            ax.add_patch(Polygon(s, closed=True, facecolor=cm(norm(v)), edgecolor="red" if moved else "k",
                                 lw=2.0 if moved else 0.8))
            c = s.mean(axis=0)
            txt = (_fmt_pressure if use_p else _fmt_force)(v)
            if moved:
                txt += " " + "".join(MOVED_MARK.get(m, "?") for m in moved)
            ax.text(c[0], c[1], txt, ha="center", va="center", fontsize=7,
                    color="white" if norm(v) < 0.55 else "black")
        _front_axes(ax, shapes)
        unit = "Pa" if use_p else "N"
        ax.set_title(f"{label}{' / area' if use_p else ''} [{unit}]", fontsize=10)
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cm), ax=ax, shrink=0.85, label=unit)
    if pressure_map:
        ax = axs[-1]
        pts = np.concatenate([x for x, _ in pressure_map.values()])
        pk = np.concatenate([p for _, p in pressure_map.values()])
        o = np.argsort(pk, kind="stable")     # front and back faces overlap: draw the highest last
        plo = min(0.0, float(pk.min())) if len(pk) else 0.0
        phi = float(pk.max()) if len(pk) else 1.0
        pnorm = Normalize(plo, phi if phi > plo else plo + 1.0)
        sc = ax.scatter((pts @ right)[o], pts[o, 2], c=pk[o], s=6, cmap="inferno", norm=pnorm, marker="s",
                        linewidths=0)
        for _, sh in shapes:
            ax.add_patch(Polygon(sh, closed=True, fill=False, edgecolor="0.5", lw=0.6))
        _front_axes(ax, shapes)
        ax.set_title("peak pressure on the body surface\nfacing the flow [Pa]", fontsize=10)
        fig.colorbar(sc, ax=ax, shrink=0.85, label="Pa")
    nn = np.round(n, 2) + 0.0
    fig.suptitle(f"wall seen from the flow (normal n = [{nn[0]:.2f}, {nn[1]:.2f}, {nn[2]:.2f}]); "
                 "red: tile moved (S slid, L lifted, T toppled, R released)", fontsize=9)
    _save(fig, path)


def _front_axes(ax, shapes):
    allp = np.concatenate([s for _, s in shapes]) if shapes else np.zeros((1, 2))
    pad = 0.05 * max(np.ptp(allp[:, 0]), np.ptp(allp[:, 1]), 1e-6)
    ax.set_xlim(allp[:, 0].min() - pad, allp[:, 0].max() + pad)
    ax.set_ylim(allp[:, 1].min() - pad, allp[:, 1].max() + pad)
    ratio = (np.ptp(allp[:, 1]) + 2 * pad) / (np.ptp(allp[:, 0]) + 2 * pad)
    if 0.4 < ratio < 2.5:                    # true proportions unless the wall is a thin strip
        ax.set_aspect("equal")
    ax.xaxis.set_major_locator(MaxNLocator(4))
    ax.set_xlabel("along the wall (n × z) [m]" + ("" if 0.4 < ratio < 2.5 else ", not to scale"))
    ax.set_ylabel("z [m]")


def flow_figure(run: Run, n: np.ndarray, frames: list[FlowFrame], path):
    """Side view (along n against z) of the fluid at the chosen times, bodies drawn at their pose."""
    q = frames[0].quantity
    allv = np.concatenate([fr.value for fr in frames]) if frames else np.zeros(1)
    vlo, vhi = (float(allv.min()), float(allv.max())) if allv.size else (0.0, 1.0)
    norm = Normalize(vlo, vhi if vhi > vlo else vlo + 1.0)
    cmap = "inferno" if q == "temperature" else "viridis"
    allx = np.concatenate([fr.x for fr in frames if len(fr.x)] or [np.zeros((1, 3))])
    outlines = []
    for fr in frames:
        outs = []
        for b in run.bodies:
            kk = int(np.argmin(np.abs(b.t - fr.t))) if len(b.t) else None
            o = body_outline(b, kk, n, UP)
            if o is not None and len(o) >= 3:
                outs.append((b, o))
        outlines.append(outs)
    pts2 = [allx @ n, allx[:, 2]]
    xs = np.concatenate([pts2[0]] + [o[:, 0] for outs in outlines for _, o in outs])
    zs = np.concatenate([pts2[1]] + [o[:, 1] for outs in outlines for _, o in outs])
    pad = 0.03 * max(np.ptp(xs), np.ptp(zs), 1e-6)
    k = len(frames)
    ncols = min(k, 3)
    nrows = -(-k // ncols)
    aspect = (np.ptp(xs) + 2 * pad) / (np.ptp(zs) + 2 * pad)
    pw = 4.2
    ph = float(np.clip(pw / aspect, 1.6, 6.0)) + 0.8
    fig = Figure(figsize=(pw * ncols + 1.2, ph * nrows + 0.4), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False).ravel()
    sc = None
    for ax, fr, outs in zip(axs, frames, outlines):
        s = float(np.clip(3e4 / max(len(fr.x), 1), 0.3, 12.0))
        sc = ax.scatter(fr.x @ n, fr.x[:, 2], c=fr.value, s=s, cmap=cmap, norm=norm, linewidths=0)
        for b, o in outs:
            ax.add_patch(Polygon(o, closed=True, facecolor="0.75", edgecolor="k", lw=0.8, alpha=0.9))
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_ylim(zs.min() - pad, zs.max() + pad)
        ax.set_aspect("equal")
        ax.set_title(f"t = {fr.t:.4g} s", fontsize=10)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.set_xlabel("along the wall normal n [m]")
        ax.set_ylabel("z [m]")
    for ax in axs[k:]:
        ax.set_visible(False)
    label = {"temperature": "temperature [K]", "speed": "speed |v| [m/s]"}.get(q, q)
    if sc is not None:
        fig.colorbar(sc, ax=list(axs[:k]), shrink=0.85, label=label)
    fig.suptitle(f"flow colored by {label}", fontsize=10)
    _save(fig, path)
