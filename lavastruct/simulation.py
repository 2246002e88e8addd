"""A run: model + state + solver, stepping in chunks between host syncs, writing frames,
diagnostics and checkpoints, and stopping with a diagnosis when the state blows up.

Between two syncs the steps only launch kernels (captured once in a CUDA graph on CUDA).
At a sync the host reads t, dt and the health counters; frames are written at the first
sync at or after each output time (their exact t is stored).
"""

from __future__ import annotations

import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import warp as wp

from .errors import BlowUpError
from .model import build, kinetic_energy
from .scene.loader import scene_to_dict
from .health import Health
from .io.layout import Diagnostics as D, Root
from .recorder import Recorder
from .stepper import Stepper

log = logging.getLogger("lavastruct")


@dataclass
class RunSummary:
    steps: int = 0
    t: float = 0.0
    wall_s: float = 0.0
    frames: int = 0
    scheme_steps: dict = field(default_factory=dict)
    linear: dict = field(default_factory=dict)
    status: str = Root.STATUS_OK
    message: str = ""
    resumed_from: float | None = None

    @property
    def ms_per_step(self) -> float:
        return 1e3 * self.wall_s / max(self.steps, 1)


class Simulation:
    """Build once, then ``advance(n)`` steps or ``run(...)`` to t_end.

    Composed of a :class:`~lavastruct.stepper.Stepper` (solvers, effects, graphs, held dt: the
    steps between syncs), a :class:`~lavastruct.health.Health` (the diagnosis at each sync) and the
    run loop below, which records at syncs (frames, diagnostics, body rows, probes, checkpoints)."""

    def __init__(self, scene, device: str = "cpu"):
        self.scene = scene
        self.device = device
        self.model, state, self.work = build(scene, device)
        self.stepper = Stepper(self.model, state, self.work, device)
        self.health = Health(self.model, self.work, self.stepper)
        self.solvers = self.stepper.solvers
        self.extensions = self.stepper.extensions
        self.coupling = self.stepper.coupling
        self.probes = self.stepper.probes
        self.steps_by_scheme = self.stepper.steps_by_scheme
        self._cost = {k: None for k in self.solvers}  # measured wall seconds per step
        #: set (to the signal number) by the CLI's SIGINT / SIGTERM handler: the run stops at the next sync
        self.stop_signal: int | None = None
        #: (path, t, step) of the last checkpoint this run wrote (None: none yet)
        self.last_checkpoint: tuple | None = None
        self._resume: dict | None = None  # host counters read from a checkpoint by restore()

    @property
    def state(self):
        """The current State (model.State: the solution at t; the stepper double-buffers two)."""
        return self.stepper.state

    @property
    def scheme(self) -> str:
        return self.stepper.scheme

    @scheme.setter
    def scheme(self, value: str):
        self.stepper.scheme = value

    def in_build_order(self, a: np.ndarray) -> np.ndarray:
        """The rows of a per-particle host array ``a`` (N, ...) (e.g. ``sim.state.x.numpy()``) in build order:
        row i is the particle the build put at row i, wherever re-sorts of the fluid moved it since
        (solver.resort_every, solve/reorder.py). Reads the device (the row order): at syncs only."""
        return self.stepper.reorder.in_build_order(a)

    # -- stepping (lavastruct/stepper.py) ---------------------------------------------------
    def step(self):
        self.stepper.advance(1)

    def advance(self, n: int):
        self.stepper.advance(n)

    # -- host-side reads (only at sync points) -----------------------------------------------
    def time(self) -> float:
        return self.stepper.time()

    def dt(self) -> float:
        return self.stepper.dt()

    def steps(self) -> int:
        return self.stepper.steps()

    def check_health(self):
        """Raise BlowUpError if a step since the last call blew up (lavastruct/health.py)."""
        self.health.check()

    def linear_stats(self) -> dict:
        s = self.solvers.get("semi_implicit")
        return s.linear.read_stats() if s else {}

    def diagnostics(self) -> dict:
        w = self.work
        lg = w.dt_log.numpy()
        row = {D.T: self.time(), D.STEP: self.steps(), D.DT: float(w.dt.numpy()[0]), D.DT_LIMIT: float(lg[0]),
               D.DT_ACCELERATION: float(lg[1]), D.DT_SOUND: float(lg[2]), D.DT_VISCOUS: float(lg[3]),
               D.KINETIC_ENERGY: kinetic_energy(self.model, self.state), D.VMAX: float(w.vmax.numpy()[0]),
               D.LOST: int(w.health.numpy()[2]), D.SCHEME: 0 if self.scheme == "explicit" else 1}
        if self.stepper.hold:
            row.update({D.DT_HELD: self.stepper.held, D.DT_HELD_OVER_LIMIT: self.health.held_over_limit})
        ls = self.linear_stats()
        if ls:
            row.update({D.CG_SOLVES: ls["solves"], D.CG_ITERATIONS: ls["iterations"],
                        D.CG_NOT_CONVERGED: ls["not_converged"], D.CG_LAST_RESIDUAL: ls["last_residual"]})
        w.vmax.zero_()
        return row

    def _choose_scheme(self, chunk_wall: float, chunk_steps: int):
        """auto: pick the scheme with the smaller wall time per simulated second, from the
        measured cost per step and the dt each scheme would take (the source's proposed
        dynamic switching; decided per chunk of steps, at host syncs)."""
        self._cost[self.scheme] = chunk_wall / max(chunk_steps, 1)
        if self.scene.solver.scheme != "auto":
            return
        other = "semi_implicit" if self.scheme == "explicit" else "explicit"
        if self._cost[other] is None:
            self.scheme = other  # measure both once
            return
        solver = self.solvers["explicit"]
        rate = {"explicit": self._cost["explicit"] / solver.predicted_dt(viscous=True),
                "semi_implicit": self._cost["semi_implicit"] / solver.predicted_dt(viscous=False)}
        best = min(rate, key=rate.get)
        if best != self.scheme:
            log.info("auto: switching to %s (%.3g vs %.3g wall s per simulated s)", best, rate[best], rate[self.scheme])
        self.scheme = best

    def restore(self, path: str | Path) -> dict:
        """Load ``path`` (a checkpoint.h5 of this scene) into the state, the solvers, the effects and
        the bodies; the run loop continues from it (``run(..., resume=True)``). Returns its host
        counters. Raises SceneError if the checkpoint does not belong to this scene."""
        import json

        from .errors import SceneError
        from .io.hdf5 import read_checkpoint

        path = Path(path)
        try:
            ck = read_checkpoint(path)
        except (OSError, KeyError, ValueError, json.JSONDecodeError) as e:
            raise SceneError(f"{path}: not a readable lavastruct checkpoint ({e}); cannot resume") from None
        run = ck["run"]
        if run is None:
            raise SceneError(f"{path}: a checkpoint without the run counters (written before resume existed); "
                             f"cannot resume")
        mine, theirs = scene_to_dict(self.scene), json.loads(ck["scene"])
        diff = _scene_diff(theirs, mine)
        diff = [k for k in diff if k != "solver.t_end"]
        if diff:
            raise SceneError(f"{path}: the checkpoint was written by a different scene (keys differ: "
                             f"{', '.join(diff[:8])}{' ...' if len(diff) > 8 else ''}); resume with the same scene "
                             f"and --set options (only solver.t_end may change)")
        st, arrays = self.state, ck["arrays"]
        self._restore_order(path, arrays.get("particle_ids"), (run.get("reorder") or {}))

        def put(dst, name):
            src = arrays.get(name)
            if src is not None and name in ("dt_log", "health") and src.shape[0] < dst.shape[0]:
                pad = np.zeros(dst.shape[0] - src.shape[0], src.dtype)  # a checkpoint of before the held dt
                if name == "dt_log":
                    pad[:] = 1.0
                src = np.concatenate([src, pad])
            if src is None or src.shape[:1] != tuple(dst.shape)[:1]:
                raise SceneError(f"{path}: array {name!r} has shape {None if src is None else src.shape}, the "
                                 f"scene builds {dst.shape}; cannot resume")
            dst.assign(src)

        w = self.work
        for name in ("x", "v", "rho", "p", "active", "t", "step"):
            put(getattr(st, name), name)
        for name in ("xh", "vh", "rhoh", "ph", "a", "drho", "mu", "dt_terms", "dt_log", "health", "vmax"):
            put(getattr(w, name), name)
        for name, arr in list(st.extra.items()) + list(w.extra.items()):
            if name in arrays:
                put(arr, name)
        put(w.dt, "dt_array")
        si = self.solvers.get("semi_implicit")
        if si is not None and si.extrapolate:
            if "previous_v" in arrays:  # u^(n-1), t^(n-1) of the extrapolated guess
                put(si.v_prev, "previous_v")
                put(si.t_prev, "previous_t")
            else:  # a checkpoint of before the guess: the first step after it starts from u^n
                wp.copy(si.v_prev, st.v)
                wp.copy(si.t_prev, st.t)
        put(self.model.v_wall, "model_v_wall")
        put(self.model.wall_nd, "model_wall_nd")
        si = self.solvers.get("semi_implicit")
        if si is not None and "linear_stats" in arrays:
            put(si.linear.stats, "linear_stats")
            si.linear._read = int(arrays["linear_stats"][0])
        if si is not None and si.linear.coarse is not None:
            si.linear.coarse.restore(arrays, path)
        if self.probes is not None and "probes_next_t" in arrays:
            put(self.probes.next_t, "probes_next_t")
        if self.coupling is not None:
            self.coupling.restore(ck["bodies"], st)
        self.scheme = run["scheme"] if run["scheme"] in self.solvers else self.scheme
        self.steps_by_scheme.update({k: int(v) for k, v in run["steps_by_scheme"].items() if k in self.solvers})
        self.last_checkpoint = (path, run["t"], int(ck["step"]))
        hold = run.get("dt_hold")  # absent in checkpoints written before the held dt
        if hold:
            self.stepper.safety = float(hold["safety"])
            self.health.held_over_limit = int(hold["held_over_limit"])
            self.health.worst_hold_ratio = float(hold["worst_ratio"])
        self._resume = run
        return run

    def _restore_order(self, path: Path, ids, counters: dict):
        """Put the fluid rows in the order of the checkpoint (solve/reorder.py): ``ids`` int (N,), the build
        index of each of its rows. Permutes every per-particle array of this run, the Model's constants
        included, before the checkpoint's arrays are loaded into them. (A checkpoint without particle_ids was
        written before solver.resort_every existed, and its scene differs from this one's by that key, which
        restore refuses before it gets here.)"""
        from .errors import SceneError
        from .solve.reorder import to_build_order

        r, m = self.stepper.reorder, self.model
        if ids is None:
            return
        ids = np.asarray(ids, np.int64)
        nf = m.n_fluid
        if ids.shape != (m.n,) or not np.array_equal(np.sort(ids[:nf]), np.arange(nf)) or \
                not np.array_equal(ids[nf:], np.arange(nf, m.n)):
            raise SceneError(f"{path}: particle_ids is not an order of this scene's {nf} fluid rows followed by "
                             f"its {m.n - nf} other rows; cannot resume")
        row_of_build = to_build_order(np.arange(m.n), r.host_ids())  # where each built particle is now
        perm = row_of_build[ids]  # row k of the checkpoint is row perm[k] of this run now
        if not np.array_equal(perm, np.arange(m.n)):
            r.permute(wp.array(perm[:nf].astype(np.int32), dtype=wp.int32, device=self.device))
        r.sorted_at = int(counters.get("sorted_at", 0))
        r.sorts = int(counters.get("sorts", 0 if np.array_equal(ids, np.arange(m.n)) else 1))

    # -- the run ---------------------------------------------------------------------------
    def run(self, out_dir: str | Path | None = None, progress: bool | None = None, t_end: float | None = None,
            max_steps: int | None = None, resume: bool = False) -> RunSummary:
        """Step to t_end writing DIR/result.h5. ``resume``: continue the run in ``out_dir`` from the state
        ``restore`` loaded (result.h5 is truncated to the rows that checkpoint counts). Stops early, with
        status "interrupted" and a checkpoint, once ``stop_signal`` is set (at the next sync)."""
        s, o = self.scene.solver, self.scene.output
        t_end = t_end if t_end is not None else s.t_end
        interval = o.interval or t_end / 20.0
        every_steps = int(getattr(o, "checkpoint_every_steps", 0) or 0)
        every_s = 60.0 * float(getattr(o, "checkpoint_every_minutes", 0.0) or 0.0)
        r = self._resume if resume else None
        if resume and r is None:
            raise ValueError("run(resume=True) needs restore(checkpoint) first")
        rec = Recorder(self, out_dir, resume=r)
        keep = rec.active and o.checkpoint
        summary = RunSummary()
        bar = _progress(t_end, progress)
        wall0 = time.perf_counter()
        if r is not None:
            next_out, steps_total, dt, t = float(r["next_out"]), int(r["steps_total"]), float(r["dt"]), float(r["t"])
            summary.resumed_from = float(r["t"])
        else:
            next_out, steps_total, dt, t = interval, 0, s.dt_max, 0.0

        def counters():
            return dict(t=t, dt=dt, next_out=next_out, steps_total=steps_total, interval=interval)

        if keep and r is None:
            rec.checkpoint(counters())  # t = 0: a blow-up or a kill always has a state to go back to
        last_ck_step, last_ck_wall = steps_total, time.perf_counter()
        completed = False
        try:
            while t < t_end * (1 - 1e-9) and (max_steps is None or steps_total < max_steps):
                if self.stop_signal is not None:
                    break
                target = min(next_out, t_end)
                n = int(min(s.sync_interval, max(1, math.ceil((target - t) / max(dt, 1e-30)))))
                if max_steps is not None:
                    n = min(n, max_steps - steps_total)
                c0 = time.perf_counter()
                self.advance(n)
                t = self.time()   # the sync: everything below reads the device
                dt = self.dt()
                wp.synchronize_device(self.device)
                chunk = time.perf_counter() - c0
                steps_total += n
                rec.probes()
                self.check_health()
                self._choose_scheme(chunk, n)
                rec.rows(t)
                frame = False
                if t >= next_out * (1 - 1e-9) or t >= t_end * (1 - 1e-9):
                    rec.frame(t, dt)
                    frame = rec.active
                    while next_out <= t:
                        next_out += interval
                bar.update(t, dt, steps_total, time.perf_counter() - wall0)
                if keep:
                    now = time.perf_counter()
                    due = frame or (every_steps and steps_total - last_ck_step >= every_steps) or \
                        (every_s and now - last_ck_wall >= every_s) or self.stop_signal is not None
                    if due:
                        rec.checkpoint(counters())
                        last_ck_step, last_ck_wall = steps_total, now
            completed = self.stop_signal is None or t >= t_end * (1 - 1e-9)
            if not completed:
                summary.status = Root.STATUS_INTERRUPTED
                summary.message = f"interrupted by signal {self.stop_signal} at t = {t:.6g} s"
                if keep and (self.last_checkpoint is None or self.last_checkpoint[2] != self.steps()):
                    rec.checkpoint(counters())
        except BlowUpError as e:
            summary.status, summary.message = Root.STATUS_BLOW_UP, str(e)
            rec.failed(Root.STATUS_BLOW_UP, str(e), self.checkpoint_note())
            raise
        except BaseException as e:  # KeyboardInterrupt, an error in a kernel or the writer: never "ok"
            summary.status = Root.STATUS_INTERRUPTED if isinstance(e, KeyboardInterrupt) else Root.STATUS_ERROR
            rec.failed(summary.status, f"{type(e).__name__}: {e}")
            raise
        finally:
            bar.close()
            summary.steps = steps_total
            summary.t = t
            summary.wall_s = time.perf_counter() - wall0
            summary.scheme_steps = dict(self.steps_by_scheme)
            summary.linear = self.linear_stats()
            rec.close(summary, completed)
        ls = summary.linear
        if ls and ls.get("not_converged"):
            log.warning("%d of %d linear solves did not reach the tolerance %.3g (max residual %.3g)",
                        ls["not_converged"], ls["solves"], ls["tolerance"], ls["max_residual"])
        return summary

    def checkpoint_note(self) -> str:
        """One line for FAILED.txt and the console: where the last healthy state of this run is."""
        if self.last_checkpoint is None:
            return "No checkpoint of this run was written (output.checkpoint = false)."
        path, t, step = self.last_checkpoint
        return (f"The last healthy state is {Path(path).name} (t = {t:.6g} s, step {step}); continue with "
                f"lavastruct run SCENE --out DIR --resume.")


def _scene_diff(a, b, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two resolved scenes (dicts / lists of plain data)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in a or k not in b:
                out.append(key)
            else:
                out += _scene_diff(a[k], b[k], key)
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        out = []
        for k, (x, y) in enumerate(zip(a, b)):
            out += _scene_diff(x, y, f"{prefix}[{k}]")
        return out
    return [] if a == b else [prefix or "scene"]


class _progress:
    """tqdm bar on a terminal (simulated time, dt, steps/s, ETA); plain log lines otherwise."""

    def __init__(self, t_end: float, enabled: bool | None):
        self.t_end = t_end
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.bar = None
        self.last_log = 0.0
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=t_end, unit="s(sim)", bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s "
                            "[{elapsed}<{remaining}{postfix}]")

    def update(self, t, dt, steps, wall):
        if self.bar is not None:
            self.bar.n = min(t, self.t_end)
            self.bar.set_postfix_str(f"dt={dt:.3g}s, {steps / max(wall, 1e-9):.1f} steps/s", refresh=True)
        elif wall - self.last_log > 10.0:
            self.last_log = wall
            log.info("t = %.5g / %.5g s, dt = %.3g s, steps = %d, %.1f steps/s", t, self.t_end, dt, steps,
                     steps / max(wall, 1e-9))

    def close(self):
        if self.bar is not None:
            self.bar.close()


__all__ = ["Simulation", "RunSummary"]
