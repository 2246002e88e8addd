"""Metrics of a finished member run, read from its directory (result.h5, summary.json of the load report).

Each metric returns a number (its value); the study turns values into errors against an analytic
reference (``poiseuille_l2`` is itself the error) or against the finest / tightest member.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..io.layout import Diagnostics, Frames, Probes

#: name -> (kind, what). kind "analytic": the value is the error itself; "value": compared with a reference run
METRICS = {
    "poiseuille_l2": ("analytic", "relative L2 error of the velocity profile against the start-up Poiseuille series "
                                  "(Morris et al. 1997) at the run's end time, / v_max = F L^2 / (8 nu)"),
    "front": ("value", "flow front: largest x [m] of active fluid particles in the last frame"),
    "front:AXIS": ("value", "flow front along AXIS (x, y, z, -x, -y or -z; e.g. front:y down the crucible's incline): "
                            "largest coordinate [m] along it of active fluid particles in the last frame (-x: "
                            "largest -x)"),
    "wall_peak": ("value", "wall's filtered peak normal force [N] (summary.json wall.filtered_peak.normal)"),
    "tile_impulse": ("value", "largest normal impulse [N s] of a wall tile over the run (summary.json)"),
    "tile_peak": ("value", "largest filtered peak normal force [N] of a single wall tile (summary.json)"),
    "hydrostatic_wall": ("analytic", "relative error of the wall's mean normal force over the last 20% of the run "
                                     "(interval means of every tile) against rho0 g W H^2 / 2 (references.md, "
                                     "'Hydrostatics on a wall'; H the top of the fluid boxes, W the tiles' width "
                                     "across the wall normal)"),
    "huppert_front": ("analytic", "|x_f / x_N - 1| of the flow front x_f (leading active fluid particle + dp/2, "
                                  "from the wall x = domain.lo) at the run's end time t against Huppert's (1982, "
                                  "eq. 2.17) similarity front x_N = 1.411 (g A^3 (t0 + t) / (3 nu))^(1/5): the "
                                  "fluid at t = 0 is the similarity profile at t0 = (x0 / 1.411)^5 3 nu / (g A^3) "
                                  "(x0 its front, A its area per unit width, read from the scene's fluid region; "
                                  "the end front uses the area the particles carry, N_f dp^3 / W_y; "
                                  "validation/huppert.py, huppert.write_scene writes such a scene)"),
    "probe:NAME": ("series", "RMS difference of probe NAME's series (/probes/NAME/value, interpolated on the "
                             "reference member's times) from the reference member's, over their common time span, "
                             "divided by the reference series' range (max - min)"),
}
NEEDS_REPORT = {"wall_peak", "tile_impulse", "tile_peak", "hydrostatic_wall"}


AXES = {"x": (0, 1.0), "y": (1, 1.0), "z": (2, 1.0), "-x": (0, -1.0), "-y": (1, -1.0), "-z": (2, -1.0)}


def metric_entry(name: str) -> str:
    """The METRICS key of a metric name (probe:mid -> probe:NAME, front:y -> front:AXIS)."""
    if name.startswith("probe:"):
        return "probe:NAME"
    return "front:AXIS" if name.startswith("front:") else name


def metric_kind(name: str) -> str:
    return METRICS[metric_entry(name)][0]


def check_metric(name: str, where: str = "--metric") -> str:
    if name.startswith("probe:") and len(name) > len("probe:"):
        return name
    if name.startswith("front:") and name[len("front:"):] in AXES:
        return name
    if name not in METRICS or name in ("probe:NAME", "front:AXIS"):
        raise SceneError(f"{where}: unknown metric {name!r}; expected one of "
                         f"{', '.join(k for k in METRICS if k not in ('probe:NAME', 'front:AXIS'))}, "
                         f"front:<{'|'.join(AXES)}> or probe:<probe name>")
    return name


def probe_series(run_dir: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (K,) [s], value (K,) or (K,3)) of /probes/<name> of a member run (SceneError if absent)."""
    from ..report.probes import read_probe
    from ..report.read import resolve_run_file

    pr = read_probe(resolve_run_file(run_dir), name)
    if pr is None:
        raise SceneError(f"--metric probe:{name}: the run has no probe {name!r} (/{Probes.GROUP}/{name})")
    return pr["t"], pr["value"]


def series_error(t, v, t_ref, v_ref) -> float:
    """RMS of v(t_ref) - v_ref over the common span (v linear between its samples; a vector series by
    its magnitude), / (max v_ref - min v_ref). NaN if the spans do not overlap or the range is 0."""
    mag = (lambda a: np.linalg.norm(a, axis=1)) if np.ndim(v) == 2 else (lambda a: a)
    v, v_ref = mag(np.asarray(v)), mag(np.asarray(v_ref))
    keep = (t_ref >= t[0]) & (t_ref <= t[-1]) if len(t) else np.zeros(len(t_ref), bool)
    rng = float(v_ref.max() - v_ref.min()) if len(v_ref) else 0.0
    if not keep.any() or rng <= 0:
        return math.nan
    d = np.interp(t_ref[keep], t, v) - v_ref[keep]
    return float(np.sqrt(np.mean(d * d)) / rng)


def hydrostatic_reference(scene) -> float:
    """rho0 g W H^2 / 2 [N] of a still fluid against the scene's wall: H the highest top of its fluid
    boxes above the lowest tile bottom, W the union of the tiles' horizontal extent across the wall
    normal (the thinner horizontal axis of the tiles' union bounding box is the normal)."""
    from ..build.bodies import make_bodies

    tiles = [b for b in make_bodies(scene) if b.mode != "free"]
    boxes = [r for r in scene.fluid if r.type == "box" and len(r.hi) == 3]
    if not tiles or not boxes:
        raise SceneError("--metric hydrostatic_wall: the scene needs wall tiles and box fluid regions")
    lo = np.min([b.bounds[0] for b in tiles], axis=0)
    hi = np.max([b.bounds[1] for b in tiles], axis=0)
    ext = hi - lo
    W = float(max(ext[0], ext[1]))              # along the wall (the normal is the thinner horizontal axis)
    H = float(max(r.hi[2] for r in boxes) - lo[2])
    g = float(np.linalg.norm(scene.gravity))
    return scene.material.density * g * W * H * H / 2


def has_tiles(scene) -> bool:
    return any(b.mode != "free" for b in getattr(scene, "body", None) or [])  # fixed / resting / jointed: tiles


def default_metric(scene) -> str:
    if is_poiseuille(scene):
        return "poiseuille_l2"
    if has_tiles(scene):
        return "wall_peak"
    return "front"


def is_poiseuille(scene) -> bool:
    """A channel between two parallel planes z = const, periodic in x (and y), driven by gravity along x."""
    try:
        planes = [b for b in scene.boundary if b.type == "plane"]
        g = scene.gravity
        law = scene.material.viscosity.law
    except AttributeError:
        return False
    return (len(planes) == 2 and "x" in scene.domain.periodic and law == "constant"
            and all(abs(abs(p.normal[2]) - 1) < 1e-12 for p in planes) and g[0] != 0 and g[1] == 0 and g[2] == 0)


def poiseuille_setup(scene) -> tuple[float, float, float, float]:
    """(z0, L, nu, F) of a Poiseuille channel scene: plates at z0 and z0 + L, kinematic viscosity, body force."""
    if not is_poiseuille(scene):
        raise SceneError("--metric poiseuille_l2: the scene is not a Poiseuille channel (two planes z = const, "
                         "periodic in x, gravity along x, constant viscosity)")
    zs = sorted(p.point[2] for p in scene.boundary if p.type == "plane")
    m = scene.material
    nu = m.viscosity.nu if getattr(m.viscosity, "nu", None) else m.viscosity.mu / m.density
    return zs[0], zs[1] - zs[0], float(nu), float(scene.gravity[0])


def huppert_setup(scene) -> dict:
    """validation.huppert.scene_reference of the scene; SceneError naming the metric if it is not a
    Huppert current."""
    from ..validation.huppert import scene_reference

    try:
        return scene_reference(scene)
    except ValueError as e:
        raise SceneError(f"--metric huppert_front: {e}") from None


def check_scene(name: str, scene):
    """Raise SceneError (its text starts with --metric NAME) if an analytic metric's reference cannot be
    computed for the scene."""
    if name == "poiseuille_l2":
        poiseuille_setup(scene)
    elif name == "hydrostatic_wall":
        hydrostatic_reference(scene)
    elif name == "huppert_front":
        huppert_setup(scene)


def last_frame(run_dir: Path, names=(Frames.X, Frames.V, Frames.ACTIVE)) -> dict:
    """The last frame of a member run: report.read.read_frame (the datasets ``names`` it has, and t [s])."""
    from ..report.read import read_frame, resolve_run_file

    return read_frame(resolve_run_file(run_dir), None, names)


def linear_iterations(run_dir: Path) -> int | None:
    """Linear-solver iterations of the run (sum of /diagnostics/solve_iterations, else the last row of the
    running count cg_iterations), None without solves."""
    from ..report.read import read_diagnostics, resolve_run_file

    D = Diagnostics
    d = read_diagnostics(resolve_run_file(run_dir), (D.SOLVE_ITERATIONS, D.CG_ITERATIONS))
    if d is None:
        return None
    if len(d.get(D.SOLVE_ITERATIONS, ())):
        return int(np.nansum(d[D.SOLVE_ITERATIONS]))
    if len(d.get(D.CG_ITERATIONS, ())):
        return int(d[D.CG_ITERATIONS][-1])
    return None


def compute(name: str, scene, run_dir: Path, summary: dict | None = None) -> float:
    run_dir = Path(run_dir)
    if name == "poiseuille_l2":
        from ..validation.analytic import poiseuille_l2

        z0, L, nu, F = poiseuille_setup(scene)
        fr = last_frame(run_dir)
        return poiseuille_l2(fr[Frames.X][:, 2] - z0, fr[Frames.V][:, 0], fr[Frames.T], L, nu, F)
    if name == "huppert_front":
        from ..validation.huppert import front_errors

        fr = last_frame(run_dir)
        return abs(front_errors(fr[Frames.X], fr.get(Frames.ACTIVE), fr[Frames.T], scene.solver.dp,
                                huppert_setup(scene))[0])
    if name.startswith("probe:"):
        t, v = probe_series(run_dir, name[len("probe:"):])
        return float(np.sqrt(np.mean(np.square(v)))) if len(t) else math.nan  # the series' RMS (error: vs reference)
    if name == "front" or name.startswith("front:"):
        k, sign = AXES[name[len("front:"):] if ":" in name else "x"]
        fr = last_frame(run_dir)
        x = sign * fr[Frames.X][:, k]
        if Frames.ACTIVE in fr:
            x = x[fr[Frames.ACTIVE].astype(bool)]
        return float(x.max()) if len(x) else math.nan
    if summary is None:
        return math.nan
    wall = summary.get("wall") or {}
    tiles = {k: b for k, b in (summary.get("bodies") or {}).items() if k in (wall.get("tiles") or [])}
    if name == "wall_peak":
        fp = wall.get("filtered_peak")
        return float(fp["normal"]) if fp else math.nan
    if name == "tile_impulse":
        vals = [abs(float(b["impulse"]["normal"])) for b in tiles.values()]
        return max(vals) if vals else math.nan
    if name == "hydrostatic_wall":
        from ..report import read_run, wall_normal

        run = read_run(run_dir)
        n, _ = wall_normal(run)
        tiles = [b for b in run.bodies if b.is_tile]
        if not tiles or len(tiles[0].t) < 2 or any(len(b.t) != len(tiles[0].t) for b in tiles):
            return math.nan
        t = tiles[0].t
        F = sum(b.load() for b in tiles)
        late = t >= 0.8 * t[-1]
        return float(abs(np.mean(F[late] @ n) / hydrostatic_reference(scene) - 1))
    if name == "tile_peak":
        vals = [abs(float(b["filtered_peak"]["normal"])) for b in tiles.values() if b.get("filtered_peak")]
        return max(vals) if vals else math.nan
    raise SceneError(f"--metric: unknown metric {name!r}")


def tile_peaks(summary: dict | None) -> dict[str, float]:
    """Each wall tile's filtered peak normal force [N] (for the exceedance curves)."""
    if not summary:
        return {}
    wall = summary.get("wall") or {}
    out = {}
    for k in wall.get("tiles") or []:
        b = (summary.get("bodies") or {}).get(k) or {}
        if b.get("filtered_peak"):
            out[k] = abs(float(b["filtered_peak"]["normal"]))
    return out
