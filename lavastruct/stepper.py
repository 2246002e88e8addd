"""The stepper: the solvers of a scene's schemes and the effects they share, advancing the run's two
States (double-buffered, as Newton's: each step reads one and writes the other, then they swap) by
chunks of steps between host syncs; on CUDA (and not for a coupled scene whose dt is not held) each step
is replayed from a captured CUDA graph.

Between two syncs ``advance(n)`` only launches kernels (or replays a graph). There is one graph per
scheme, held-dt rung and direction (state 0 -> 1 or 1 -> 0: the arrays a graph reads and writes are fixed
when it is recorded). The first step of each runs uncaptured (it compiles modules and sizes the hash
grid), then the same step is recorded without running, and the graph serves the following steps of that
key.

Held dt (``solver.dt_hold``). Newton's SolverXPBD takes dt as a host float, so a step with bodies
that reads dt back from the device (one read per step) cannot be captured. In hold mode the host
picks, at each sync, the chunk's dt from the last step's limit (sph/fluid.py compute_dt: dt_log[0]):

    dt_held = dt_max 2^(-k/16),  k = ceil(16 log2(dt_max / (safety dt_limit))),  k >= 0,

a ladder so that a graph recorded for one value serves every chunk at that value. The device takes
dt_held for every step of the chunk (``step(state_in, state_out, dt_held)`` writes it to work.dt_hold),
the bodies are advanced by the same host value (the solver's ``dt_host``); a step whose own limit fell below
dt_held is counted (health[6], smallest ratio in dt_log[5]) and the host lowers the safety factor for the
following chunks (``Health``). With safety 0.9 the held dt is on average 0.9 x 2^(-1/32) = 0.88 of the
adaptive one: the price, in steps, of a captured coupled step.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import warp as wp

from .solve.integrators import make_extensions, make_solver
from .solve.reorder import Reorder

log = logging.getLogger("lavastruct")

#: rungs of the held-dt ladder per factor 2 (dt_max 2^(-k/LADDER))
LADDER = 16


class Stepper:
    """Solvers of the scene's schemes (``auto``: both) sharing one set of effects and one Workspace,
    advancing two States; ``advance(n)``. ``state`` is the current one (the last step's state_out)."""

    def __init__(self, model, state, work, device: str):
        self.model, self.work, self.device = model, work, device
        s = model.scene.solver
        self.extensions = make_extensions(model, state, work)  # initial values of the effects go into ``state``
        self.states = [state, state.copy()]
        self.cur = 0             # index of the current State in self.states
        names = ("explicit", "semi_implicit") if s.scheme == "auto" else (s.scheme,)
        self.solvers = {k: make_solver(model, state, work, k, self.extensions) for k in names}
        self.scheme = "explicit" if s.scheme == "auto" else s.scheme
        self.coupling = next((e for e in self.extensions if hasattr(e, "sync_rows")), None)
        # [[probe]] sampling (sph/probes.py): device ring buffer, read at every sync
        self.probes = next((e for e in self.extensions if getattr(e, "is_probe_sampler", False)), None)
        host_dt = any(getattr(e, "needs_host_dt", False) for e in self.extensions)
        capture = bool(s.cuda_graph) and wp.get_device(device).is_cuda
        self.hold = s.dt_hold == "on" or (s.dt_hold == "auto" and host_dt and capture)
        self.use_graph = capture and (self.hold or not host_dt)
        self.safety = float(s.dt_hold_safety)
        self.held = 0.0          # [s] the dt held over the current chunk (0: adaptive)
        self._graphs: dict[tuple, object] = {}
        self.steps_by_scheme = {k: 0 for k in self.solvers}
        # the fluid's memory order, re-sorted by cell every solver.resort_every steps (solve/reorder.py); the
        # arrays keep their pointers, so the graphs recorded before a sort serve after it
        every = int(s.resort_every) if s.particle_order == "cells" else 0
        self.reorder = Reorder(model, {"model": model, "states": self.states, "work": work, "solvers": self.solvers,
                                       "extensions": self.extensions}, every, state.x)

    @property
    def state(self):
        """The current State (t^n of the next step)."""
        return self.states[self.cur]

    # -- held dt ------------------------------------------------------------------------
    def held_dt(self, limit: float) -> tuple[int, float]:
        """(k, dt_max 2^(-k/LADDER)): the largest rung of the ladder at or below safety x limit [s]."""
        dt_max = float(self.model.scene.solver.dt_max)
        target = self.safety * float(limit)
        if not target > 0.0 or not math.isfinite(target):
            return 0, dt_max
        k = max(0, math.ceil(LADDER * math.log2(dt_max / target) - 1e-9))
        return k, dt_max * 2.0 ** (-k / LADDER)

    def _begin_chunk(self) -> int | None:
        """At a host sync, hold mode: set the chunk's dt on the device and for the bodies. Returns the
        ladder rung (the graph key), None when the step is adaptive (before the first step)."""
        if not self.hold:
            return None
        if int(self.state.step.numpy()[0]) == 0:
            self.held = 0.0  # no limit known yet: the first step is adaptive (and uncaptured)
            return None
        k, self.held = self.held_dt(self.limit())
        return k

    def limit(self) -> float:
        """[s] The last step's dt limit for the scheme about to run (host read, at a sync): acceleration,
        sound and dt_max, the viscous limit for the explicit scheme with viscosity, the thermal one where
        it applies (sph/fluid.py compute_dt; dt_log holds every limit, so a scheme switch of ``auto``
        holds the new scheme's limit, not the one the previous scheme used)."""
        lg = self.work.dt_log.numpy()
        solver = self.solvers[self.scheme]
        d = min(float(lg[1]), float(lg[2]), float(self.model.scene.solver.dt_max))
        if self.scheme == "explicit" and getattr(solver, "viscous", 0):
            d = min(d, float(lg[3]))
        if solver.use_thermal:
            d = min(d, float(lg[4]))
        return d

    # -- stepping -----------------------------------------------------------------------
    def step(self, key=None):
        """One step from the current State into the other, then swap (``key``: the held-dt rung, None when
        adaptive)."""
        solver = self.solvers[self.scheme]
        s_in, s_out = self.states[self.cur], self.states[1 - self.cur]
        dt = self.held if (self.hold and key is not None) else None
        if not self.use_graph or (self.hold and key is None):
            solver.step(s_in, s_out, dt)
        else:
            gkey = (self.scheme, key, self.cur)
            g = self._graphs.get(gkey)
            if g is None:
                # this step runs uncaptured (it compiles modules and sizes the hash grid), then the graph of
                # the same step is recorded, not run: it serves the following steps of this direction
                solver.step(s_in, s_out, dt)
                wp.synchronize_device(self.device)
                with wp.ScopedCapture(device=self.device, force_module_load=False) as cap:
                    solver.step(s_in, s_out, dt)
                self._graphs[gkey] = cap.graph
            else:
                wp.capture_launch(g)
        self.cur = 1 - self.cur

    def advance(self, n: int):
        """n steps; host reads only before the first (hold mode: the chunk's dt). A re-sort of the fluid's
        memory order (solver.resort_every) that is due runs first, on the device; a refresh of the two-level
        preconditioner (solve/coarse.py) that is due runs after the last, so that a checkpoint written after
        the chunk holds it and the rows it reads are numbered as the fluid is."""
        if n > 0 and self.reorder.due(self.total_steps()):
            self.reorder.sort(self.state.x, self.total_steps())
        key = self._begin_chunk()
        done = 0
        if self.hold and key is None and n > 0:
            self.step(None)  # adaptive first step: its limits set the held dt of the rest
            done = 1
            key = self._begin_chunk()
        for _ in range(n - done):
            self.step(key)
        self.steps_by_scheme[self.scheme] += n
        coarse = self.coarse
        if n > 0 and coarse is not None:  # begins only after a semi-implicit chunk (see at_chunk_end)
            coarse.at_chunk_end(self.state, self.total_steps(), self.scheme == "semi_implicit")

    @property
    def coarse(self):
        """The semi-implicit solves' two-level preconditioner (solve/coarse.py), or None."""
        si = self.solvers.get("semi_implicit")
        return getattr(getattr(si, "linear", None), "coarse", None)

    def total_steps(self) -> int:
        """Steps of this run (host counter; a resumed run counts those before the checkpoint)."""
        return sum(self.steps_by_scheme.values())

    # -- host-side reads (only at sync points) -------------------------------------------
    def time(self) -> float:
        return float(self.state.t.numpy()[0])

    def dt(self) -> float:
        return float(self.work.dt.numpy()[0])

    def steps(self) -> int:
        return int(self.state.step.numpy()[0])

    def lower_safety(self, ratio: float):
        """A held dt exceeded a step's limit (smallest limit / held = ``ratio``): the next chunks hold
        min(0.8, ratio) x the current safety (at least 0.25)."""
        self.safety = max(0.25, self.safety * min(0.8, float(ratio) if np.isfinite(ratio) else 0.8))

    def recover_safety(self):
        """A chunk without a held step above its limit: the safety factor creeps back (x 1.05 per chunk)
        towards solver.dt_hold_safety, so one transient does not slow the rest of the run."""
        self.safety = min(float(self.model.scene.solver.dt_hold_safety), self.safety * 1.05)


__all__ = ["Stepper", "LADDER"]
