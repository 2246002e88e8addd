"""The recorder: what a run writes, called by the run loop at host syncs only (DIR/result.h5 through
io/hdf5.py RunWriter, DIR/checkpoint.h5, DIR/FAILED.txt). A run without an output directory gets a
recorder that writes nothing (``Recorder(sim, None)``) but still drains the probe ring.

At each sync: probe rows (before the health check, so they are kept up to a blow-up), then, once
the state is known healthy, the diagnostics row, the linear-solver history, one row per body, and
the frame when an output time is reached; checkpoints when due (at t = 0, at every frame, every N
steps or minutes, on a signal).
"""

from __future__ import annotations

from pathlib import Path

from .io.layout import Diagnostics as D, Root
from .scene.loader import scene_to_dict


class Recorder:
    def __init__(self, sim, out_dir: str | Path | None, resume: dict | None = None):
        from .io.hdf5 import RunWriter

        self.sim = sim
        self.boundary = sim.scene.output.boundary
        self.writer = None
        if out_dir is None:
            return
        scene, scheme = scene_to_dict(sim.scene), sim.scene.solver.scheme
        if resume is not None:
            self.writer = RunWriter(Path(out_dir), sim.model, scene, scheme, resume=resume)
            return
        w = self.writer = RunWriter(Path(out_dir), sim.model, scene, scheme)
        w.write_static(sim.state)
        if sim.coupling is not None:
            w.write_bodies(sim.coupling)
            w.append_bodies(sim.coupling.sync_rows(0.0))
        if sim.probes is not None:
            w.write_probes(sim.probes)
        w.write_frame(sim.state, sim.work, 0.0, 0, 0.0, self.boundary, self._frame_extra(), self._ids())

    @property
    def active(self) -> bool:
        return self.writer is not None

    def _frame_extra(self) -> dict:
        c = self.sim.coupling
        return c.frame_arrays(self.sim.state) if c is not None else {}

    def _ids(self):
        """The build index of each fluid row once the fluid was re-sorted (solve/reorder.py), else None."""
        r = self.sim.stepper.reorder
        return None if r.sorts == 0 else r.host_ids()[: self.sim.model.n_fluid]

    # -- at a sync ----------------------------------------------------------------------
    def probes(self):
        """Drain the probe ring (every sync, with or without a file: the ring never overflows)."""
        if self.sim.probes is not None:
            rows = self.sim.probes.read()
            if self.writer is not None:
                self.writer.append_probes(rows)

    def rows(self, t: float):
        """The diagnostics row, the solve history and the body rows of the chunk that ended at t."""
        w, sim = self.writer, self.sim
        if w is None:
            return
        w.append_diagnostics(sim.diagnostics())
        if "semi_implicit" in sim.solvers:
            for it, res in sim.solvers["semi_implicit"].linear.read_history():
                w.append_diagnostics({D.SOLVE_ITERATIONS: it, D.SOLVE_RESIDUAL: res})
        if sim.coupling is not None:
            w.append_bodies(sim.coupling.sync_rows(t))

    def frame(self, t: float, dt: float):
        if self.writer is not None:
            self.writer.write_frame(self.sim.state, self.sim.work, t, self.sim.steps(), dt, self.boundary,
                                    self._frame_extra(), self._ids())

    def checkpoint(self, run: dict):
        """Write DIR/checkpoint.h5 atomically (io/hdf5.py write_checkpoint) with everything a step
        depends on and the host counters of the loop and of result.h5 (``run``)."""
        from .io.hdf5 import write_checkpoint

        sim, w = self.sim, self.writer
        st, wk = sim.state, sim.work
        w.f.flush()  # result.h5 on disk holds every row the checkpoint counts
        arrays = dict(model_v_wall=sim.model.v_wall.numpy(), model_wall_nd=sim.model.wall_nd.numpy(),
                      particle_ids=sim.stepper.reorder.host_ids())
        for name in ("t", "step"):
            arrays[name] = getattr(st, name).numpy()
        for name in ("xh", "vh", "rhoh", "ph", "a", "drho", "dt_terms", "dt_log", "health", "vmax"):
            arrays[name] = getattr(wk, name).numpy()
        arrays["dt_array"] = wk.dt.numpy()
        si = sim.solvers.get("semi_implicit")
        if si is not None:
            arrays["linear_stats"] = si.linear.stats.numpy()
            if si.extrapolate:  # u^(n-1), t^(n-1) of the extrapolated guess
                arrays["previous_v"], arrays["previous_t"] = si.v_prev.numpy(), si.t_prev.numpy()
            if si.linear.coarse is not None:  # the two-level preconditioner's aggregates and inverses
                arrays.update(si.linear.coarse.checkpoint_arrays())
        if sim.probes is not None:
            arrays["probes_next_t"] = sim.probes.next_t.numpy()
        run = dict(run, scheme=sim.scheme, steps_by_scheme=sim.steps_by_scheme, run_id=w.run_id,
                   writer=w.lengths(),
                   dt_hold=dict(safety=sim.stepper.safety, held_over_limit=sim.health.held_over_limit,
                                worst_ratio=sim.health.worst_hold_ratio),
                   reorder=dict(sorted_at=sim.stepper.reorder.sorted_at, sorts=sim.stepper.reorder.sorts))
        t, step = run["t"], sim.steps()
        write_checkpoint(w.dir / "checkpoint.h5", st, wk, t, step, run["dt"],
                         sim.coupling.checkpoint_arrays() if sim.coupling is not None else None,
                         arrays=arrays, run=run, scene=w.scene_json)
        sim.last_checkpoint = (w.dir / "checkpoint.h5", t, step)

    # -- the end ------------------------------------------------------------------------
    def failed(self, status: str, error: str, note: str | None = None):
        """Mark the run ``status`` with ``error``; a blow-up also gets DIR/FAILED.txt with ``note``."""
        if self.writer is None:
            return
        self.writer.set_attr(Root.STATUS, status)
        self.writer.set_attr(Root.ERROR, error)
        if note is not None:
            (self.writer.dir / "FAILED.txt").write_text(error + "\n" + note + "\n")

    def close(self, summary, completed: bool):
        w = self.writer
        if w is None:
            return
        summary.frames = w.n_frames
        if completed:
            w.set_attr(Root.STATUS, Root.STATUS_OK)
        elif summary.status == Root.STATUS_INTERRUPTED and summary.message:
            w.set_attr(Root.STATUS, Root.STATUS_INTERRUPTED)
            w.set_attr(Root.ERROR, summary.message)
        w.set_attr(Root.WALL_S, summary.wall_s)
        w.set_attr(Root.STEPS, summary.steps)
        w.set_attr(Root.T, summary.t)
        w.close()


__all__ = ["Recorder"]
