"""Run output: one HDF5 file per run plus an XDMF sidecar for ParaView, and checkpoints.

Every group, dataset and attribute name, with its unit, shape and dtype, is in ``io/layout.py`` (the
one place, shared with the readers in ``report/``); README "Output layout" describes the same file.
Frames are flushed as they are written, so the file stays readable if the run dies.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import h5py
import numpy as np

from ..errors import SceneError
from ..solve.reorder import to_build_order
from .layout import (FORMAT, FORMAT_VERSION, RESOLVED_SCENE_FILE, RESULT_FILE, XDMF_FILE, Bodies, BodiesWall,
                     Boundary, Checkpoint, Diagnostics, Frames, Probes, Root, frame_key, probe_series)



def _series(group, name: str, tail: tuple, dtype: str, chunk: int):
    """An empty growable series (0, *tail) in ``group``, appended to row by row."""
    group.create_dataset(name, shape=(0,) + tail, maxshape=(None,) + tail, dtype=dtype, chunks=(chunk,) + tail)


def _cut(d, rows: int):
    """Cut a series back to its first ``rows`` rows."""
    d.resize((rows,) + d.shape[1:])


def _append(d, row):
    d.resize((d.shape[0] + 1,) + d.shape[1:])
    d[-1] = row


class RunWriter:
    """Writes DIR/result.h5 (layout: ``io/layout.py``) and its XDMF sidecar as the run goes.

    ``resume``: the host counters of a checkpoint (Simulation.restore): reopen DIR/result.h5 and cut
    every series back to the rows that checkpoint counts (rows a killed run wrote after it are dropped)."""

    def __init__(self, out_dir: Path, model, scene_dict: dict, scheme: str, resume: dict | None = None):
        from .. import __version__

        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / RESULT_FILE
        self.model = model
        self.scene_json = json.dumps(scene_dict)
        self.nb = model.n_boundary
        if resume is not None:
            self._reopen(resume)
            return
        self.run_id = uuid.uuid4().hex
        self.f = h5py.File(self.path, "w")
        a = self.f.attrs
        a[Root.RUN_ID] = self.run_id
        a[Root.STATUS] = Root.STATUS_RUNNING
        a[Root.FORMAT] = FORMAT
        a[Root.FORMAT_VERSION] = FORMAT_VERSION
        a[Root.LAVASTRUCT_VERSION] = __version__
        a[Root.SCENE] = json.dumps(scene_dict)
        a[Root.SCENE_SOURCE] = model.scene.source
        a[Root.DEVICE] = model.device
        a[Root.DP] = model.dp
        a[Root.H] = model.h
        a[Root.C0] = model.c0
        a[Root.RHO0] = model.rho0
        a[Root.N_FLUID] = model.n_fluid
        a[Root.N_BOUNDARY] = model.n_boundary
        a[Root.EFFECTS] = json.dumps(model.plan.names)
        a[Root.SCHEME] = scheme
        self.frames = self.f.create_group(Frames.GROUP)
        self.diag = self.f.create_group(Diagnostics.GROUP)
        self.n_frames = 0
        self._fields: dict[str, int] = {}
        self.frame_times: list[float] = []
        (self.dir / RESOLVED_SCENE_FILE).write_text(json.dumps(scene_dict, indent=2))
        self.f.flush()

    def _reopen(self, r: dict):
        try:
            self.f = h5py.File(self.path, "r+")
        except OSError as e:
            raise SceneError(f"{self.path}: cannot reopen the run file to resume ({e})") from None
        f, w = self.f, r["writer"]
        self.run_id = str(f.attrs.get(Root.RUN_ID, ""))
        if self.run_id != r.get("run_id"):
            f.close()
            raise SceneError(f"{self.path}: belongs to another run than checkpoint.h5 (run_id {self.run_id!r} vs "
                             f"{r.get('run_id')!r}); cannot resume")
        self.frames = f[Frames.GROUP]
        self.diag = f[Diagnostics.GROUP]
        n = int(w[Frames.GROUP])
        for k in list(self.frames.keys()):
            if int(k) >= n:
                del self.frames[k]
        self.n_frames = n
        self.frame_times = [float(self.frames[frame_key(k)].attrs[Frames.T]) for k in range(n)]
        self._fields = {}
        if n:
            g = self.frames[frame_key(0)]
            for name in g.keys():
                if name not in Frames.NOT_FIELDS:
                    self._fields[name] = 3 if g[name].ndim == 2 else 1
        for name in list(self.diag.keys()):
            if name not in w[Diagnostics.GROUP]:
                del self.diag[name]
            else:
                _cut(self.diag[name], int(w[Diagnostics.GROUP][name]))
        if Bodies.GROUP in f:
            self._body_names = json.loads(f[Bodies.GROUP].attrs[Bodies.NAMES])
            for name in self._body_names:
                for s in Bodies.SERIES:
                    _cut(f[Bodies.GROUP][name][s], int(w[Bodies.GROUP]))
            self._wall = BodiesWall.GROUP in f
            if self._wall:
                for s in BodiesWall.SERIES:
                    _cut(f[BodiesWall.GROUP][s], int(w[Bodies.GROUP]))
        if Probes.GROUP in f:
            self._probe_names = json.loads(f[Probes.GROUP].attrs[Probes.NAMES])
            for name in self._probe_names:
                for key, k in w[Probes.GROUP][name].items():
                    _cut(f[Probes.GROUP][name][key], int(k))
        if Root.ERROR in f.attrs:
            del f.attrs[Root.ERROR]
        f.attrs[Root.STATUS] = Root.STATUS_RUNNING
        f.attrs[Root.RESUMED] = int(f.attrs.get(Root.RESUMED, 0)) + 1
        f.flush()
        self._write_xdmf()

    def lengths(self) -> dict:
        """Row counts of every series (kept in a checkpoint; RunWriter(resume=...) cuts back to them)."""
        out = {Frames.GROUP: self.n_frames, Diagnostics.GROUP: {k: int(d.shape[0]) for k, d in self.diag.items()},
               Bodies.GROUP: 0, Probes.GROUP: {}}
        if Bodies.GROUP in self.f and getattr(self, "_body_names", None):
            out[Bodies.GROUP] = int(self.f[Bodies.GROUP][self._body_names[0]][Bodies.T].shape[0])
        if Probes.GROUP in self.f:
            out[Probes.GROUP] = {name: {k: int(d.shape[0]) for k, d in self.f[Probes.GROUP][name].items()}
                                 for name in self._probe_names}
        return out

    def write_static(self, state):
        x = state.x.numpy()
        self.f.create_dataset(f"{Boundary.GROUP}/{Boundary.X}", data=x[self.model.n_fluid:].astype(Boundary.X.dtype))
        self.f.flush()

    def write_frame(self, state, work, t: float, step: int, dt: float, with_boundary: bool = False,
                    extra: dict | None = None, ids: np.ndarray | None = None) -> int:
        """One frame of ``state`` (model.State) and the Workspace ``work``'s fields (mu, the effects' work
        fields): the fluid rows of every field not in Frames.NOT_STORED, in build order: ``ids`` int (n_fluid,)
        is the build index of each fluid row (solve/reorder.py; None: the rows are in build order)."""
        nf = self.model.n_fluid
        g = self.frames.create_group(frame_key(self.n_frames))
        g.attrs[Frames.T] = t
        g.attrs[Frames.STEP] = step
        g.attrs[Frames.DT] = dt
        for name, arr in (state.fields() | work.fields()).items():
            if name in Frames.NOT_STORED:
                continue
            data = arr.numpy()[:nf]
            if ids is not None:
                data = to_build_order(data, ids)
            if name == Frames.ACTIVE:
                data = data.astype(Frames.ACTIVE.dtype)
            g.create_dataset(name, data=data, compression="gzip", compression_opts=1)
            if name not in Frames.NOT_FIELDS:
                self._fields[name] = 3 if data.ndim == 2 else 1
        if with_boundary:
            g.create_dataset(Frames.BOUNDARY_P, data=state.p.numpy()[nf:])
        for name, data in (extra or {}).items():  # Frames.BODY_P, BODY_FORCE, BODY_POSE of the body coupling
            g.create_dataset(name, data=data)
        self.frame_times.append(t)
        self.n_frames += 1
        self.f.flush()
        self._write_xdmf()
        return self.n_frames - 1

    def append_diagnostics(self, row: dict):
        """One row per host sync (or per solve: Diagnostics.SOLVE_*). A per-sync series that first appears
        in a later row (a run resumed from a file written before the series existed) is filled with NaN
        up to that row, so every per-sync series stays aligned with /diagnostics/t by index."""
        per_solve = (Diagnostics.SOLVE_ITERATIONS, Diagnostics.SOLVE_RESIDUAL)
        for k, v in row.items():
            if k not in self.diag:
                _series(self.diag, k, (), Diagnostics.DTYPE, 256)
                t = self.diag.get(Diagnostics.T)
                if k not in per_solve and k != Diagnostics.T and t is not None and t.shape[0] > 1:
                    d = self.diag[k]
                    d.resize((t.shape[0] - 1,))  # this row's t is already appended (t comes first in a row)
                    d[...] = np.nan
            _append(self.diag[k], float(v))

    def write_bodies(self, coupling):
        """Static part of /bodies (README "Rigid bodies"); rows are appended by append_bodies."""
        B = Bodies
        g = self.f.create_group(B.GROUP)
        g.attrs[B.NAMES] = json.dumps([b.name for b in coupling.bodies])
        g.attrs[B.N_BODY_PARTICLES] = coupling.nbb
        g.attrs[B.SUBSTEPS] = coupling.substeps
        g.attrs[B.RELAXATION] = coupling.relax
        for b in coupling.bodies:
            h = g.create_group(b.name)
            h.attrs[B.KIND] = b.kind
            h.attrs[B.MODE] = b.mode
            h.attrs[B.MASS] = float(b.mass)
            h.attrs[B.COM0] = np.asarray(b.com0, float)
            h.attrs[B.HALF_EXTENTS] = np.asarray(b.half_extents, float)
            h.attrs[B.BOUNDS] = np.asarray(b.bounds, float)
            h.attrs[B.BASE_POINT] = np.asarray(b.base_point, float)
            h.attrs[B.BASE_AXIS] = np.asarray(b.base_axis, float)
            h.attrs[B.FIRST_PARTICLE] = int(b.first)
            h.attrs[B.N_PARTICLES] = int(b.n)
            h.attrs[B.BREAK_FORCE] = float(b.cfg.break_force)
            h.create_dataset(B.PARTICLE_INDEX, data=np.arange(b.first, b.first + b.n, dtype=B.PARTICLE_INDEX.dtype))
            h.create_dataset(B.X_LOCAL, data=b.x_local.astype(B.X_LOCAL.dtype))
            h.create_dataset(B.NORMAL_LOCAL, data=b.normal_local.astype(B.NORMAL_LOCAL.dtype))
            h.create_dataset(B.DEPTH, data=b.depth.astype(B.DEPTH.dtype))
            for s in B.SERIES:
                _series(h, s, s.tail, s.dtype, 256)
        self._body_names = [b.name for b in coupling.bodies]
        tiles = [b.name for b in coupling.bodies if b.kind == B.KIND_TILE]
        self._wall = bool(tiles)
        if tiles:
            w = self.f.create_group(BodiesWall.GROUP)
            w.attrs[BodiesWall.TILES] = json.dumps(tiles)
            for s in BodiesWall.SERIES:
                _series(w, s, s.tail, s.dtype, 256)
        self.f.flush()

    def append_bodies(self, rows: dict):
        """One row per body (arrays with the body as first axis) for every /bodies/<name> series."""
        for k, name in enumerate(self._body_names):
            h = self.f[Bodies.GROUP][name]
            for s in Bodies.SERIES:
                _append(h[s], rows[s][k])
        if getattr(self, "_wall", False):
            w = self.f[BodiesWall.GROUP]
            for s in BodiesWall.SERIES:
                key = BodiesWall.ROW_KEYS[s]
                _append(w[s], rows[key][0] if key == Bodies.T else rows[key])

    def write_probes(self, sampler):
        """Static part of /probes (README "Probes"); rows are appended by append_probes at every sync."""
        from ..sph.probes import UNITS

        P = Probes
        g = self.f.create_group(P.GROUP)
        g.attrs[P.NAMES] = json.dumps(sampler.names)
        for pr in sampler.probes:
            h = g.create_group(pr.name)
            h.attrs[P.QUANTITY] = pr.quantity
            h.attrs[P.UNIT] = UNITS[pr.quantity]
            h.attrs[P.POSITION] = np.asarray(pr.position, float)
            h.attrs[P.BODY] = pr.body
            h.attrs[P.INTERVAL] = float(pr.interval)
            for s, tail in probe_series(pr.quantity):
                _series(h, s, tail, s.dtype, 1024)
        self._probe_names = list(sampler.names)
        self.f.flush()

    def append_probes(self, rows: list[dict]):
        """The samples since the last sync, one dict per probe in scene order (ProbeSampler.read)."""
        for name, row in zip(self._probe_names, rows):
            h = self.f[Probes.GROUP][name]
            for key, data in row.items():
                if not len(data):
                    continue
                d = h[key]
                k = d.shape[0]
                d.resize((k + len(data),) + d.shape[1:])
                d[k:] = data

    def set_attr(self, key: str, value):
        self.f.attrs[key] = value
        self.f.flush()

    def _write_xdmf(self):
        nf = self.model.n_fluid
        name = self.path.name
        items = []
        for k, t in enumerate(self.frame_times):
            grp = f"/{Frames.GROUP}/{frame_key(k)}"
            attrs = []
            for field, ncomp in self._fields.items():
                kind, dims = ("Vector", f"{nf} 3") if ncomp == 3 else ("Scalar", f"{nf}")
                attrs.append(f'<Attribute Name="{field}" AttributeType="{kind}" Center="Node">'
                             f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="4" Format="HDF">'
                             f'{name}:{grp}/{field}</DataItem></Attribute>')
            items.append(
                f'<Grid Name="frame{k}" GridType="Uniform"><Time Value="{t:.9g}"/>'
                f'<Topology TopologyType="Polyvertex" NumberOfElements="{nf}"/>'
                f'<Geometry GeometryType="XYZ"><DataItem Dimensions="{nf} 3" NumberType="Float" Precision="4" '
                f'Format="HDF">{name}:{grp}/{Frames.X}</DataItem></Geometry>' + "".join(attrs) + "</Grid>")
        text = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain><Grid Name="fluid" GridType="Collection" '
                'CollectionType="Temporal">' + "\n".join(items) + "</Grid></Domain></Xdmf>\n")
        tmp = self.dir / (XDMF_FILE + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.dir / XDMF_FILE)

    def close(self):
        if self.f:
            self.f.flush()
            self.f.close()
            self.f = None


def write_checkpoint(path: Path, state, work, t: float, step: int, dt: float, bodies: dict | None = None,
                     arrays: dict | None = None, run: dict | None = None, scene: str | None = None):
    """The full state (``io/layout.py`` Checkpoint), written atomically: to a temporary file, fsync'ed,
    renamed over ``path`` (and the directory fsync'ed), so a crash or a kill while writing leaves the
    previous checkpoint. Root: Checkpoint.STATE (from the State ``state``, mu from the Workspace ``work``)
    and the effects' fields (state.extra and work.extra); /more: ``arrays``
    (the rest of what a step depends on, Simulation._checkpoint); /bodies: the rigid-body state of the
    coupling (``NewtonCoupling.checkpoint_arrays``). Attrs: t [s], step, dt [s], run (JSON of the
    host counters of the run loop and of result.h5), scene (JSON of the resolved scene)."""
    C = Checkpoint
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs[C.A_FORMAT] = C.FORMAT
        f.attrs[C.T] = t
        f.attrs[C.STEP] = step
        f.attrs[C.DT] = dt
        if run is not None:
            f.attrs[C.RUN] = json.dumps(run)
        if scene is not None:
            f.attrs[C.SCENE] = scene
        for name in C.STATE:
            f.create_dataset(name, data=getattr(state if hasattr(state, name) else work, name).numpy())
        for name, arr in (state.extra | work.extra).items():
            f.create_dataset(name, data=arr.numpy())
        if arrays:
            g = f.create_group(C.MORE)
            for name, arr in arrays.items():
                g.create_dataset(name, data=arr)
        if bodies:
            g = f.create_group(C.BODIES)
            for name, arr in bodies.items():
                g.create_dataset(name, data=arr)
    fsync_replace(tmp, path)


def fsync_replace(tmp: Path, path: Path):
    """Make the finished file ``tmp`` durable, rename it to ``path`` (atomic on POSIX) and make the
    rename durable: a crash leaves either the old file or the new one, never a partial one."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    try:
        fd = os.open(Path(path).parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass  # directories cannot be fsync'ed everywhere


def read_checkpoint(path) -> dict:
    """A checkpoint as dict(t, step, dt, run (dict or None), scene (JSON text or None), arrays (every
    state array by name: root and /more), bodies (dict))."""
    C = Checkpoint
    with h5py.File(path, "r") as f:
        a = f.attrs
        arrays = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
        if C.MORE in f:
            arrays.update({k: v[()] for k, v in f[C.MORE].items()})
        bodies = {k: v[()] for k, v in f[C.BODIES].items()} if C.BODIES in f else {}
        return dict(t=float(a[C.T]), step=int(a[C.STEP]), dt=float(a[C.DT]),
                    run=json.loads(a[C.RUN]) if C.RUN in a else None,
                    scene=str(a[C.SCENE]) if C.SCENE in a else None, arrays=arrays, bodies=bodies)
