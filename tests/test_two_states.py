"""The solvers' contract, Newton's: ``step(state_in, state_out, dt)`` reads the State at t^n and writes
every element of the State at t^(n+1) (issue 15). Two checks on the shipped scenes that between them
exercise every writer of a State (dynamic and dummy boundaries, the semi-implicit solve, periodic wrap,
temperature, rigid bodies, probes):

* every element of state_out is written: it is filled with NaN (integers with a sentinel) before the
  step, and no sentinel is left after it. A kernel that skipped some particles (a boundary particle,
  an inactive one) would leave the value of two steps before, which the old single State hid;
* the fluid rows of state_in and its advanced fields are read only: a step leaves them bit for bit.
  The only writes into state_in are its boundary rows, which the stage-0 boundary pass derives from
  the fluid (dummy-particle pressure and velocity, the mirrored temperature of fixed-temperature
  solids) before any rate reads them.

And the stepper swaps the two States: after n steps the current State is states[n % 2], and a
Simulation's ``state`` is always the one the last step wrote.
"""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
SCENES = [("dam_break", [], False), ("poiseuille", ['solver.scheme="semi_implicit"'], False),
          ("crucible_incline", ["solver.dp=0.04"], False),
          # T only sets the viscosity (VFT, no heat transfer): the step carries T over to state_out
          ("crucible_incline", ["solver.dp=0.04", 'heat.conduction="none"', 'heat.cooling="none"'], False),
          ("wall_impact_small", [], False),
          ("wall_impact_small", ['solver.dt_hold="on"'], True),  # a held host dt: Newton stepped with it
          ("spheric_test2", ["solver.dp=0.1"], False), ("dam_break_viscous", ["solver.dp=0.04"], False)]
IDS = ["dam_break", "poiseuille-si", "crucible", "crucible-vft-only", "wall", "wall-held-dt", "spheric", "viscous"]
SENTINEL_INT = -7


def _arrays(state) -> dict:
    out = {k: getattr(state, k) for k in ("x", "v", "rho", "p", "active", "t", "step")}
    out.update(state.extra)
    return out


def _poison(state):
    for a in _arrays(state).values():
        a.fill_(SENTINEL_INT if a.dtype == wp.int32 else np.nan)


def _unwritten(state) -> dict:
    bad = {}
    for k, a in _arrays(state).items():
        v = a.numpy()
        n = int(np.count_nonzero(v == SENTINEL_INT)) if a.dtype == wp.int32 else int(np.count_nonzero(np.isnan(v)))
        if n:
            bad[k] = n
    return bad


@pytest.mark.parametrize("name,ov,held", SCENES, ids=IDS)
def test_a_step_writes_all_of_state_out_and_reads_state_in(name, ov, held):
    sim = Simulation(load_scene(ROOT / "scenarios" / f"{name}.toml", ov), DEVICE)
    sim.advance(2)  # past the first step (hash-grid sizing) and into both directions
    sp = sim.stepper
    s_in, s_out = sp.states[sp.cur], sp.states[1 - sp.cur]
    nf = sim.model.n_fluid
    before = {k: a.numpy().copy() for k, a in _arrays(s_in).items()}
    dt = 0.5 * float(sim.work.dt_log.numpy()[0]) if held else None  # half the last limit
    _poison(s_out)
    sim.solvers[sim.scheme].step(s_in, s_out, dt)
    assert _unwritten(s_out) == {}, f"{name}: elements of state_out the step did not write"
    for k, a in _arrays(s_in).items():
        now = a.numpy()
        rows = slice(None) if k in ("t", "step", "active") else slice(0, nf)
        assert np.array_equal(now[rows], before[k][rows]), f"{name}: the step wrote state_in.{k} (fluid rows)"
    assert float(s_out.t.numpy()[0]) > float(s_in.t.numpy()[0])
    assert int(s_out.step.numpy()[0]) == int(s_in.step.numpy()[0]) + 1
    if held:
        assert float(s_out.t.numpy()[0] - s_in.t.numpy()[0]) == pytest.approx(dt, rel=1e-6)
        assert sim.solvers[sim.scheme].dt_host == pytest.approx(dt)


def test_a_step_refuses_a_dt_that_is_not_positive():
    """dt = None is adaptive; a held dt must be > 0 (a 0 would move the fluid by its own dt and not the bodies)."""
    sim = Simulation(load_scene(ROOT / "scenarios" / "dam_break.toml"), DEVICE)
    sp = sim.stepper
    for bad in (0.0, -1e-4):
        with pytest.raises(ValueError, match="dt must be > 0"):
            sim.solvers[sim.scheme].step(sp.states[0], sp.states[1], bad)


def test_the_stepper_swaps_the_two_states():
    sim = Simulation(load_scene(ROOT / "scenarios" / "dam_break.toml"), DEVICE)
    sp = sim.stepper
    assert sp.states[0] is not sp.states[1] and sp.states[0].x.ptr != sp.states[1].x.ptr
    first = sim.state
    sim.advance(3)
    assert sim.state is sp.states[1] and sim.state is not first
    assert sim.steps() == 3 and int(sp.states[0].step.numpy()[0]) == 2  # the other holds the step before
    sim.advance(1)
    assert sim.state is first and sim.steps() == 4
