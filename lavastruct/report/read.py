"""Reading a stored run (``result.h5``) into plain numpy structures: :class:`Run`, :class:`Body`,
:class:`FlowFrame`; never re-simulates.

Every name read from the file comes from ``io/layout.py`` (shared with the writer). Format versions
1 and 2 of /bodies are read: version 1 has no interval records (the loads are then the last-step
rows) and stores the motion status as an enum, converted here to the bit mask of
``lavastruct/motion.py``. Optional datasets may be absent: the reader falls back (documented per
field) and says so in ``Run.notes``.

Besides the per-row series, :func:`read_run` makes one pass over the frames that store the body
particles' forces: the sum of |f| of every body particle over the frames (the weights of the wetted
face normal, ``loads.wall_normal``) and the summed force of every body per frame (the check of the
force rows against the particle forces).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LavastructError
from ..io.layout import FORMAT, HDF5_SIGNATURE, RESULT_FILE, Bodies, BodiesWall, Diagnostics, Frames, Root
from ..motion import from_v1, quat_matrix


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
    status: np.ndarray | None              # (K,) int64 bit mask (lavastruct/motion.py; v1 enum converted)
    force_mean: np.ndarray | None = None        # (K,3) [N] interval means (format 2); row 0 zeros
    torque_com_mean: np.ndarray | None = None   # (K,3) [N m]
    torque_base_mean: np.ndarray | None = None  # (K,3) [N m]
    interval: np.ndarray | None = None          # (K,) [s] sum of dt of the interval ending at the row
    force_peak: np.ndarray | None = None        # (K,3) [N] the step of largest |F| in the interval
    t_peak: np.ndarray | None = None            # (K,) [s] its time (t^n + dt/2)
    bounds: np.ndarray | None = None            # (6,) [m] world AABB at t = 0 (lo, hi)
    # the body's particles (static): rows in the frames' body arrays, body-frame geometry (None if not stored)
    particle_index: np.ndarray | None = None    # (n,) int64 rows in /frames/*/body_p and body_force
    x_local: np.ndarray | None = None           # (n,3) float32 [m] positions in the body frame
    normal_local: np.ndarray | None = None      # (n,3) float32 outward unit normals in the body frame
    depth: np.ndarray | None = None             # (n,) float32 [m] depth below the body surface

    @property
    def is_tile(self) -> bool:
        return self.kind == Bodies.KIND_TILE

    @property
    def has_means(self) -> bool:
        return self.force_mean is not None

    def load(self) -> np.ndarray:
        """(K,3) [N] the force series of the tables: interval means, else the last-step rows."""
        return self.force_mean if self.force_mean is not None else self.force

    def torque_com_series(self) -> np.ndarray | None:
        return self.torque_com_mean if self.has_means and self.torque_com_mean is not None else self.torque_com

    def torque_base_series(self) -> np.ndarray | None:
        return self.torque_base_mean if self.has_means and self.torque_base_mean is not None else self.torque_base

    def com(self) -> np.ndarray:
        """(K,3) COM position over time (pose, else com0)."""
        if self.pose is not None:
            return self.pose[:, :3]
        return np.broadcast_to(self.com0, (len(self.t), 3))

    def rotation0(self) -> np.ndarray:
        """(3,3) rotation of the first pose (identity without poses)."""
        return quat_matrix(self.pose[0, 3:7]) if self.pose is not None and len(self.pose) else np.eye(3)


@dataclass
class Run:
    path: Path
    attrs: dict
    scene: dict
    bodies: list[Body]
    n_frames: int
    notes: list[str] = field(default_factory=list)
    version: int = 1                       # root attr format_version (1 if absent)
    wall_peak: dict | None = None          # /bodies_wall: t (K,), force_peak (K,3) [N], t_peak (K,) [s]
    #: per body: (n,) [N] sum over the frames of |f| of each of its particles (frames with body_force);
    #: None if no frame stores body_force or the frames could not be read
    force_weights: dict[str, np.ndarray] | None = None
    #: per frame with body_force: (t [s], {body: (3,) [N] sum of its particles' fluid force})
    particle_forces: list[tuple[float, dict[str, np.ndarray]]] | None = None


@dataclass
class FlowFrame:
    t: float
    x: np.ndarray            # (N,3) active fluid particles
    value: np.ndarray        # (N,) temperature [K] or speed [m/s]
    quantity: str            # "temperature" or "speed"


def _attr(g, key, default=None):
    if key not in g.attrs:
        return default
    v = g.attrs[key]
    if isinstance(v, bytes):
        v = v.decode()
    return v


def vector(v) -> np.ndarray | None:
    """A flat float64 array from numbers, an array or JSON text (None stays None)."""
    if v is None:
        return None
    if isinstance(v, str):
        v = json.loads(v)
    return np.asarray(v, dtype=np.float64).reshape(-1)


def resolve_run_file(run) -> Path:
    """The result.h5 of a run directory (or the file itself); a ReportError if there is none."""
    p = Path(run)
    if p.is_dir():
        f = p / RESULT_FILE
        if not f.exists():
            raise ReportError(f"{p}: no {RESULT_FILE} in this directory; not a lavastruct run")
        return f
    if not p.exists():
        raise ReportError(f"{p}: no such run directory or file")
    return p


def is_hdf5(path: Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(len(HDF5_SIGNATURE)) == HDF5_SIGNATURE


def read_run(run, progress=None) -> Run:
    """Open a run (directory or result.h5) and read every body's time series and static particle
    arrays, and the frames' body forces (module doc). ``progress``: a tqdm-like wrapper or None."""
    import h5py

    path = resolve_run_file(run)
    if not is_hdf5(path):
        raise ReportError(f"{path}: not an HDF5 file; not a lavastruct run")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ReportError(f"{path}: cannot be opened ({e}); is the run still writing it?") from None
    with f:
        fmt = _attr(f, Root.FORMAT)
        if fmt != FORMAT:
            raise ReportError(f"{path}: not a lavastruct run (root attribute '{Root.FORMAT}' is {fmt!r}, "
                              f"expected {FORMAT!r})")
        attrs = {k: _attr(f, k) for k in f.attrs}
        try:
            scene = json.loads(attrs.get(Root.SCENE) or "{}")
        except (TypeError, ValueError):
            scene = {}
        n_frames = len(f[Frames.GROUP]) if Frames.GROUP in f else 0
        if Bodies.GROUP not in f:
            raise ReportError(f"{path}: the run has no wall or bodies (no /{Bodies.GROUP} group): nothing to report "
                              f"(a scene needs bodies or wall tiles for a load report)")
        grp = f[Bodies.GROUP]
        names_attr = _attr(grp, Bodies.NAMES)
        names = json.loads(names_attr) if isinstance(names_attr, str) else (
            [str(n) for n in names_attr] if names_attr is not None else sorted(grp.keys()))
        if not names:
            raise ReportError(f"{path}: the run has no wall or bodies (/{Bodies.GROUP} lists none): nothing to "
                              "report")
        notes: list[str] = []
        try:
            version = int(attrs.get(Root.FORMAT_VERSION) or 1)
        except (TypeError, ValueError):
            version = 1
        bodies = [_read_body(path, grp, str(n), notes, version) for n in names]
        _read_particles(grp, bodies)
        wall_peak = None
        W = BodiesWall
        if W.GROUP in f and all(k in f[W.GROUP] for k in W.SERIES):
            w = f[W.GROUP]
            wall_peak = dict(t=np.asarray(w[W.T][()], np.float64).reshape(-1),
                             force_peak=np.asarray(w[W.FORCE_PEAK][()], np.float64).reshape(-1, 3),
                             t_peak=np.asarray(w[W.T_PEAK][()], np.float64).reshape(-1))
        if version < 2:
            notes.append(f"format version {version}: no interval records; loads from the last step of each host "
                         "sync (aliases the acoustic noise), raw peaks from those rows, status enum converted")
        r = Run(path=path, attrs=attrs, scene=scene, bodies=bodies, n_frames=n_frames, notes=notes,
                version=version, wall_peak=wall_peak)
        try:
            r.force_weights, r.particle_forces = _scan_body_forces(f, r, progress)
        except OSError:
            r.force_weights, r.particle_forces = None, None
    return r


def _read_body(path, grp, name: str, notes: list[str], version: int = 1) -> Body:
    B = Bodies
    if name not in grp:
        raise ReportError(f"{path}: /{B.GROUP} lists body {name!r} but has no group /{B.GROUP}/{name}")
    g = grp[name]
    for req in (B.T, B.FORCE):
        if req not in g:
            raise ReportError(f"{path}: /{B.GROUP}/{name} has no '{req}' dataset (needed for the load report)")

    def ds(key, shape_tail=()):
        if key not in g:
            return None
        a = np.asarray(g[key][()], dtype=np.float64)
        return a.reshape((-1,) + shape_tail) if a.size else np.zeros((0,) + shape_tail)

    t = ds(B.T)
    K = len(t)
    force = ds(B.FORCE, B.FORCE.tail)
    if len(force) != K:
        raise ReportError(f"{path}: /{B.GROUP}/{name}/{B.FORCE} has {len(force)} rows, '{B.T}' has {K}")

    def rows(a, key):
        if a is not None and len(a) != K:
            notes.append(f"{name}: '{key}' has {len(a)} rows, not {K}; ignored")
            return None
        return a

    def series(s):
        return rows(ds(s, s.tail), s)

    com0 = vector(_attr(g, B.COM0))
    half = vector(_attr(g, B.HALF_EXTENTS))
    bounds = vector(_attr(g, B.BOUNDS))
    if half is None and bounds is not None and bounds.size == 6:
        lo, hi = bounds[:3], bounds[3:]
        half = 0.5 * np.abs(hi - lo)
        if com0 is None:
            com0 = 0.5 * (lo + hi)
    pose = series(B.POSE)
    if com0 is None:
        com0 = pose[0, :3].copy() if pose is not None and K else np.zeros(3)
        notes.append(f"{name}: no '{B.COM0}' attribute; using the first pose")
    axis = vector(_attr(g, B.BASE_AXIS))
    if axis is not None and np.linalg.norm(axis) > 0:
        axis = axis / np.linalg.norm(axis)
    status = None
    if B.STATUS in g:
        status = np.asarray(g[B.STATUS][()]).astype(np.int64).reshape(-1)
        status = rows(status, B.STATUS)
        if status is not None and version < 2:          # version 1: enum 0..3 (sticky maximum)
            status = from_v1(status)
    mass = _attr(g, B.MASS)
    means = {}
    if version >= 2:
        for s in B.INTERVAL_RECORDS:
            means[s] = series(s)
        missing = [k for k, v in means.items() if v is None]
        if missing:
            notes.append(f"{name}: format version {version} without {', '.join(missing)}; last-step rows used")
            if means[B.FORCE_MEAN] is None:
                means = {}
    return Body(name=name, kind=str(_attr(g, B.KIND, B.KIND_TILE)), mode=str(_attr(g, B.MODE, "")),
                mass=None if mass is None else float(mass), com0=com0, half_extents=half,
                base_point=vector(_attr(g, B.BASE_POINT)), base_axis=axis, t=t, force=force,
                torque_com=series(B.TORQUE_COM), torque_base=series(B.TORQUE_BASE), p_max=series(B.P_MAX),
                impulse=series(B.IMPULSE), pose=pose, status=status, force_mean=means.get(B.FORCE_MEAN),
                torque_com_mean=means.get(B.TORQUE_COM_MEAN), torque_base_mean=means.get(B.TORQUE_BASE_MEAN),
                interval=means.get(B.INTERVAL), force_peak=means.get(B.FORCE_PEAK), t_peak=means.get(B.T_PEAK),
                bounds=bounds if bounds is not None and bounds.size == 6 else None)


def _read_particles(grp, bodies: list[Body]):
    """Each body's particle rows in the frames' body arrays (particle_index, else first_particle +
    range(n), else packed in body order) and body-frame positions, normals and depths."""
    B = Bodies
    offset = 0
    for b in bodies:
        g = grp[b.name]
        xl = g[B.X_LOCAL][()].reshape(-1, 3) if B.X_LOCAL in g else None
        m = len(xl) if xl is not None else int(_attr(g, B.N_PARTICLES, 0) or 0)
        if B.PARTICLE_INDEX in g:
            ix = g[B.PARTICLE_INDEX][()].reshape(-1).astype(np.int64)
        else:
            first = _attr(g, B.FIRST_PARTICLE)
            ix = np.arange(int(first), int(first) + m) if first is not None else np.arange(offset, offset + m)
        offset += len(ix)
        b.particle_index, b.x_local = ix, xl
        b.normal_local = g[B.NORMAL_LOCAL][()].reshape(-1, 3) if B.NORMAL_LOCAL in g else None
        b.depth = g[B.DEPTH][()].reshape(-1) if B.DEPTH in g else None


def _frame_keys(f, dataset: str) -> list[str]:
    """The frames (in time order) that store ``dataset``."""
    if Frames.GROUP not in f:
        return []
    return [k for k in sorted(f[Frames.GROUP].keys()) if dataset in f[Frames.GROUP][k]]


def _scan_body_forces(f, run: Run, progress=None):
    """(force_weights, particle_forces) of :class:`Run` from the frames' body_force (one pass)."""
    if Bodies.GROUP not in f or Frames.GROUP not in f:
        return None, []
    keys = _frame_keys(f, Frames.BODY_FORCE)
    weights = {b.name: np.zeros(len(b.particle_index)) for b in run.bodies}
    sums = []
    it = progress(keys, desc="particle forces", unit="frame") if progress else keys
    for k in it:
        g = f[Frames.GROUP][k]
        fp = np.asarray(g[Frames.BODY_FORCE][()], dtype=np.float64).reshape(-1, 3)
        mag = np.linalg.norm(fp, axis=1)
        for b in run.bodies:
            ix = b.particle_index
            if len(ix) and ix.max() < len(mag):
                weights[b.name] += mag[ix]
        sums.append((float(g.attrs.get(Frames.T, np.nan)), {b.name: fp[b.particle_index].sum(axis=0)
                                                             for b in run.bodies}))
    return (weights if keys else None), sums


def frame_particle_forces(path: Path, run: Run, progress=None) -> list[tuple[float, dict[str, np.ndarray]]]:
    """Per frame that stores body_force: (t, {body: sum of its particles' fluid force (3,) [N]}),
    read again from ``path`` (``run.particle_forces`` holds what read_run found)."""
    import h5py

    with h5py.File(path, "r") as f:
        return _scan_body_forces(f, run, progress)[1]


def read_body_pressure_peaks(path: Path, run: Run, progress=None) -> dict[str, np.ndarray] | None:
    """Per body: (n,) [Pa] the largest pressure of each of its particles over the frames of ``path``
    (the run file) that store body_p (-inf where none was readable); None if no frame stores body_p."""
    import h5py

    with h5py.File(path, "r") as f:
        if Bodies.GROUP not in f:
            return None
        keys = _frame_keys(f, Frames.BODY_P)
        if not keys:
            return None
        peak = {b.name: np.full(len(b.particle_index), -np.inf) for b in run.bodies}
        it = progress(keys, desc="body pressure", unit="frame") if progress else keys
        for k in it:
            pr = f[Frames.GROUP][k][Frames.BODY_P][()].reshape(-1)
            for b in run.bodies:
                ix = b.particle_index
                if len(ix) and ix.max() < len(pr):
                    peak[b.name] = np.maximum(peak[b.name], pr[ix])
    return peak


# ---- frames (flow view) -------------------------------------------------------------------------------------

def frame_times(path: Path) -> list[tuple[str, float]]:
    """(group name, t [s]) of every frame, in time order."""
    import h5py

    with h5py.File(path, "r") as f:
        if Frames.GROUP not in f:
            return []
        g = f[Frames.GROUP]
        return [(k, float(g[k].attrs.get(Frames.T, np.nan))) for k in sorted(g.keys())]


def pick_frames(frames: list[tuple[str, float]], times) -> list[tuple[str, float]]:
    """The frame nearest each requested time (deduplicated, in time order)."""
    if not frames:
        return []
    ts = np.array([t for _, t in frames])
    picked = sorted({int(np.argmin(np.abs(ts - float(t)))) for t in times})
    return [frames[k] for k in picked]


def read_frame(path: Path, key: str | None = None, names=(Frames.X, Frames.V, Frames.ACTIVE)) -> dict:
    """The datasets ``names`` of frame ``key`` (default: the last) as stored, those the frame has (e.g.
    x (N,3) f4 [m], v (N,3) f4 [m/s], active (N,) i1: every fluid particle, lost ones included), and
    ``t`` [s] its time (float); a ReportError if the file has no frames."""
    import h5py

    F = Frames
    with h5py.File(path, "r", locking=False) as f:
        if F.GROUP not in f or not len(f[F.GROUP]):
            raise ReportError(f"{path}: no frames (/{F.GROUP} is absent or empty)")
        frames = f[F.GROUP]
        g = frames[sorted(frames.keys())[-1] if key is None else key]
        out = {str(k): g[k][()] for k in names if k in g}
        out[str(F.T)] = float(g.attrs[F.T])
    return out


def read_flow_frame(path: Path, key: str, max_points: int = 200_000) -> FlowFrame:
    """The active fluid particles of frame ``key``, coloured by temperature (if stored) else speed;
    thinned deterministically to at most max_points."""
    import h5py

    F = Frames
    with h5py.File(path, "r") as f:
        g = f[F.GROUP][key]
        if F.X not in g:
            raise ReportError(f"{path}: /{F.GROUP}/{key} has no '{F.X}' dataset")
        x = g[F.X][()]
        keep = g[F.ACTIVE][()] != 0 if F.ACTIVE in g else np.ones(len(x), bool)
        temp = next((nm for nm in F.TEMPERATURE if nm in g), None)
        if temp is not None:
            val, q = g[temp][()].reshape(-1), "temperature"
        elif F.V in g:
            val, q = np.linalg.norm(g[F.V][()], axis=1), "speed"
        else:
            val, q = np.zeros(len(x)), "none"
        t = float(g.attrs.get(F.T, np.nan))
    x, val = x[keep], val[keep]
    if len(x) > max_points:                     # deterministic thinning for very large runs
        s = -(-len(x) // max_points)
        x, val = x[::s], val[::s]
    return FlowFrame(t=t, x=np.asarray(x, np.float64), value=np.asarray(val, np.float64), quantity=q)


# ---- diagnostics -------------------------------------------------------------------------------------------

def read_diagnostics(path: Path, names=None) -> dict[str, np.ndarray] | None:
    """The /diagnostics series of ``names`` (all if None) that the file has, as float64: (K,) one row per
    host sync, (S,) one row per linear solve for Diagnostics.SOLVE_ITERATIONS / SOLVE_RESIDUAL; units
    of Diagnostics' items (io/layout.py). None if the file has no /diagnostics group."""
    import h5py

    with h5py.File(path, "r", locking=False) as f:
        if Diagnostics.GROUP not in f:
            return None
        d = f[Diagnostics.GROUP]
        return {str(k): np.asarray(d[k][()], np.float64) for k in (d.keys() if names is None else names) if k in d}


# ---- run status (issue 14) ----------------------------------------------------------------------------------

def run_status(run_file: Path) -> dict:
    """dict(status, t [s] reached or None, message): result.h5's status attribute ("ok", "running": still
    running or killed, "interrupted": stopped by a signal, "blow-up", "error"; "unknown" if absent)."""
    import h5py

    try:
        with h5py.File(run_file, "r", locking=False) as f:
            a = f.attrs
            status = str(a.get(Root.STATUS, Root.STATUS_UNKNOWN))
            t = float(a[Root.T]) if Root.T in a else None
            if t is None and Frames.GROUP in f and len(f[Frames.GROUP]):
                g = f[Frames.GROUP]
                t = float(g[sorted(g.keys())[-1]].attrs[Frames.T])
            msg = str(a.get(Root.ERROR, ""))
    except (OSError, KeyError, ValueError):
        return dict(status=Root.STATUS_UNKNOWN, t=None, message="")
    return dict(status=status, t=t, message=msg)
