"""Health diagnosis at host syncs: read the device's health counters (sph/fluid.py wrap_and_check,
compute_dt), reset them, and stop a run that blew up with a diagnosis a user can act on.

health int32 (8,): [0] NaN count and [1] overspeed count of the current step, [2] particles lost
through the domain faces, [3] collapsed time steps, [4] [5] the largest NaN / overspeed counts of a
step since the last read, [6] steps whose held dt exceeded their own limit (lavastruct/stepper.py),
[7] unused. dt_log float32 (6,): dt limit, acceleration, sound, viscous, thermal limits [s], the
smallest limit / held-dt ratio since the last read [-].
"""

from __future__ import annotations

import logging

from .errors import BlowUpError

log = logging.getLogger("lavastruct")


class Health:
    def __init__(self, model, work, stepper):
        self.model, self.work, self.stepper = model, work, stepper
        self.held_over_limit = 0     # steps whose held dt exceeded their limit, whole run
        self.worst_hold_ratio = 1.0  # smallest limit / held dt of those steps

    def check(self):
        """Raise BlowUpError if a step since the last call had a NaN / overspeed particle or a collapsed
        dt. Counts are of particles in the worst step (sph/fluid.py compute_dt), reset here once read.
        A held dt above a step's limit lowers the stepper's safety factor (logged, counted)."""
        st = self.work
        h = st.health.numpy().copy()  # on the CPU numpy() is a view of the array, reset below
        n_nan, n_fast = max(h[0], h[4]), max(h[1], h[5])
        reset = h.copy()
        reset[[0, 1, 3, 4, 5, 6]] = 0
        st.health.assign(reset)
        log_ = st.dt_log.numpy().copy()
        if h[6]:
            ratio = float(log_[5])
            self.held_over_limit += int(h[6])
            self.worst_hold_ratio = min(self.worst_hold_ratio, ratio)
            self.stepper.lower_safety(ratio)
            log.warning("%d step(s) took a held dt %.3g s above their own limit (smallest limit / held %.3f); "
                        "the next chunks hold %.3g x the limit", h[6], self.stepper.held, ratio, self.stepper.safety)
            log_[5] = 1.0
            st.dt_log.assign(log_)
        elif self.stepper.hold:
            self.stepper.recover_safety()
        if n_nan or n_fast or h[3]:
            raise BlowUpError(self.diagnosis(n_nan, n_fast, h[3], log_))

    def diagnosis(self, n_nan: int, n_fast: int, collapsed: int, log_) -> str:
        sp = self.stepper
        s = self.model.scene.solver
        t, step = sp.time(), sp.steps()
        vmax = float(self.work.vmax.numpy()[0])
        parts = []
        if n_nan:
            parts.append(f"{n_nan} particle(s) with NaN/inf position, velocity or density")
        if n_fast:
            parts.append(f"{n_fast} particle(s) faster than v_limit = {self.model.v_limit:.4g} m/s "
                         f"(max {vmax:.4g} m/s)")
        if collapsed:
            parts.append(f"time step collapsed to {log_[0]:.3g} s, below dt_min = {s.dt_min:.3g} s "
                         f"(limits: acceleration {log_[1]:.3g} s, sound {log_[2]:.3g} s, viscous {log_[3]:.3g} s); "
                         f"stopped at the last step above it")
        hint = ""
        if n_fast or n_nan:
            if sp.scheme == "explicit" and log_[3] < log_[2]:
                hint = " The viscous limit dominates: try solver.scheme = \"semi_implicit\"."
            else:
                hint = " Check c0 (solver.c0) against the flow speed, dp, and the CFL coefficients."
            if self.held_over_limit:
                hint += (f" {self.held_over_limit} step(s) ran with a held dt above their limit (smallest "
                         f"limit / held {self.worst_hold_ratio:.3f}): try solver.dt_hold = \"off\" or a lower "
                         f"solver.dt_hold_safety.")
        return f"blow-up at t = {t:.6g} s, step {step}: " + "; ".join(parts) + "." + hint


__all__ = ["Health"]
