"""No host synchronisation inside a step (issue 12): a step of every shipped scene without bodies is
captured in a graph (wp.ScopedCapture, which Warp supports on the CPU too) and replayed; the replayed
state equals, bit for bit, the state of the same scene stepped without capture. A step that read the
device back (a .numpy(), a host-side branch on a device value) would record a stale value at capture
time, and the replay would drift from the uncaptured run. The kernel launches of one step are
counted and printed per scene. Scenes are coarsened where they are large (CPU-sized; the launch
sequence does not depend on dp). Scenes with bodies: Newton's SolverXPBD takes dt on the host, so
they are captured with the dt held over the chunk (solver.dt_hold, lavastruct/stepper.py); the same
replay test holds for them, and a held step reads nothing back from the device."""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
SCENES = [("dam_break", []), ("hydrostatic", []), ("poiseuille", []),
          ("poiseuille", ['solver.scheme="semi_implicit"']),
          ("lava_column", ["solver.dp=0.04"]), ("lava_drop", ["solver.dp=0.04"]),
          ("crucible_incline", ["solver.dp=0.04"]), ("spheric_test2", ["solver.dp=0.1"]),
          ("dam_break_viscous", ["solver.dp=0.04"])]


def _sim(name, ov):
    return Simulation(load_scene(ROOT / "scenarios" / f"{name}.toml", ov), DEVICE)


def _step(sim, n=1, dt=None):
    """n steps through the solvers' contract step(state_in, state_out, dt), swapping the stepper's two
    States after each (what Stepper.step does, without its graphs)."""
    sp = sim.stepper
    for _ in range(n):
        sim.solvers[sim.scheme].step(sp.states[sp.cur], sp.states[1 - sp.cur], dt)
        sp.cur = 1 - sp.cur


def _same_state(a, b):
    for k in ("x", "v", "rho", "p", "active", "t", "step"):
        assert np.array_equal(getattr(a.state, k).numpy(), getattr(b.state, k).numpy()), k
    for k, arr in a.state.extra.items():
        assert np.array_equal(arr.numpy(), b.state.extra[k].numpy()), k
    assert np.array_equal(a.work.dt.numpy(), b.work.dt.numpy()), "dt"


def _spy_host_reads(monkeypatch) -> list:
    """Record every device-to-host read (wp.array.numpy) and host synchronisation while patched."""
    reads = []
    real_numpy, real_sync, real_sync_dev = wp.array.numpy, wp.synchronize, wp.synchronize_device
    monkeypatch.setattr(wp.array, "numpy", lambda self: reads.append("numpy") or real_numpy(self))
    monkeypatch.setattr(wp, "synchronize", lambda *a_, **k: reads.append("sync") or real_sync(*a_, **k))
    monkeypatch.setattr(wp, "synchronize_device", lambda *a_, **k: reads.append("sync") or real_sync_dev(*a_, **k))
    return reads


@pytest.mark.parametrize("name,ov", SCENES, ids=[f"{n}{'-' + o[0] if o else ''}" for n, o in SCENES])
def test_a_captured_step_replays_the_uncaptured_one(name, ov, monkeypatch):
    a, b = _sim(name, ov), _sim(name, ov)
    assert a.coupling is None
    launches = []
    real = wp.launch

    def spy(kernel, *args, **kw):
        launches.append(kernel.key)
        return real(kernel, *args, **kw)

    _step(a)
    reads = _spy_host_reads(monkeypatch)
    monkeypatch.setattr(wp, "launch", spy)
    _step(a)
    monkeypatch.undo()
    assert reads == [], f"{name}: a step read the device back: {reads}"
    _step(a, 3)
    _step(b)
    with wp.ScopedCapture(device=DEVICE, force_module_load=False) as cap:
        _step(b, 2)                    # recorded, not run: state 1 -> 0 -> 1 (both directions)
    for _ in range(2):
        wp.capture_launch(cap.graph)
    print(f"{name} {ov}: {a.model.n} particles, {len(launches)} kernel launches per step "
          f"({len(set(launches))} kernels), t = {a.time():.6g} s")
    assert a.time() > 0 and a.steps() == b.steps() == 5
    _same_state(a, b)


COUPLED = [("floating_block", ["solver.dp=0.04"]), ("wall_impact_small", []), ("wall_impact", ["solver.dp=0.04"])]


@pytest.mark.parametrize("name,ov", COUPLED, ids=[n for n, _ in COUPLED])
def test_a_coupled_step_with_a_held_dt_is_captured(name, ov, monkeypatch):
    """Held dt: after the adaptive first step, a coupled step launches kernels only (no .numpy(), no
    synchronize: counted with spies over a whole step), and a graph recorded from it replays the
    uncaptured steps bit for bit, bodies included (Newton's pose and velocity arrays)."""
    ov = ov + ['solver.dt_hold="on"']
    a, b = _sim(name, ov), _sim(name, ov)
    assert a.coupling is not None and a.stepper.hold
    a.advance(2)  # step 1 adaptive (no limit known yet), step 2 held: both pick the same ladder rung
    b.advance(2)
    held = a.stepper.held
    assert held > 0 and held == b.stepper.held
    assert held <= a.model.scene.solver.dt_hold_safety * float(a.work.dt_log.numpy()[0]) * (1 + 1e-6)
    reads = _spy_host_reads(monkeypatch)
    _step(a, dt=held)
    monkeypatch.undo()
    assert reads == [], f"{name}: a held coupled step read the device back: {reads}"
    assert a.solvers[a.scheme].dt_host == held  # Newton was stepped with the held host dt
    _step(a, 3, dt=held)
    with wp.ScopedCapture(device=DEVICE, force_module_load=False) as cap:
        _step(b, 2, dt=held)           # recorded, not run: both directions
    for _ in range(2):
        wp.capture_launch(cap.graph)
    assert a.steps() == b.steps() == 6
    assert float(a.work.dt.numpy()[0]) == pytest.approx(held, rel=1e-6)
    _same_state(a, b)
    for k in ("body_q", "body_qd"):
        assert np.array_equal(getattr(a.coupling.s0, k).numpy(), getattr(b.coupling.s0, k).numpy()), k
    print(f"{name}: held dt {held:.4g} s, {a.model.n} particles")


def test_a_held_dt_above_the_limit_is_counted_and_lowers_the_next_chunk():
    """compute_dt with a held dt: the step takes the held value; when the step's own limit is below
    it, health[6] counts the step and dt_log[5] keeps limit / held; Health lowers the stepper's
    safety factor by min(0.8, ratio) and the next rung is below the new safety x limit."""
    from lavastruct.sph import fluid as F

    sim = _sim("wall_impact_small", ['solver.dt_hold="on"'])
    st, w, s = sim.state, sim.work, sim.scene.solver
    c = s.cfl
    h = sim.model.h
    # limits: acceleration C1 sqrt(h/|a|) with |a| = 1 m/s^2, sound C2 h / c with c = 25 m/s
    w.dt_terms.assign(np.array([h / 1.0, h / 25.0, 1e30, 1e30], np.float32))
    limit = min(c.C1 * np.sqrt(h), c.C2 * h / 25.0, s.dt_max)
    held = 1.25 * limit
    w.dt_hold.fill_(held)
    wp.launch(F.compute_dt, dim=1, device=DEVICE,
              inputs=[w.dt_terms, c.C1, c.C2, c.C3, c.C4, 0, 0, s.dt_max, s.dt_min, w.dt_hold, st.t, st.step],
              outputs=[w.dt, st.t, st.step, w.dt_log, w.health])
    assert float(w.dt.numpy()[0]) == pytest.approx(held, rel=1e-6)
    assert int(w.health.numpy()[6]) == 1
    assert float(w.dt_log.numpy()[5]) == pytest.approx(1 / 1.25, rel=1e-5)
    assert float(w.dt_log.numpy()[0]) == pytest.approx(limit, rel=1e-5)
    safety0 = sim.stepper.safety
    sim.check_health()                        # no blow-up: logged, counted, safety lowered
    assert sim.health.held_over_limit == 1 and int(w.health.numpy()[6]) == 0
    assert sim.stepper.safety == pytest.approx(safety0 * 0.8)
    k, dt = sim.stepper.held_dt(limit)
    assert dt <= sim.stepper.safety * limit * (1 + 1e-9) and dt > sim.stepper.safety * limit * 2 ** (-1 / 16)


def test_a_scheme_switch_holds_the_new_schemes_limit():
    """solver.scheme = "auto" with a held dt: after semi-implicit chunks (whose dt ignores the viscous
    limit) an explicit chunk holds below the explicit limit, viscous one included (stepper.limit):
    no step of it exceeds its limit. The Poiseuille channel with nu = 1e-4 m^2/s, so that the viscous
    limit is the smallest one (asserted)."""
    sim = _sim("poiseuille", ['solver.scheme="auto"', 'solver.dt_hold="on"', "material.viscosity.nu=1e-4"])
    sim.scheme = "semi_implicit"
    sim.advance(3)
    sim.check_health()
    lg = sim.work.dt_log.numpy()
    assert lg[3] < min(lg[1], lg[2])  # the viscous limit is the one the switch must respect
    sim.scheme = "explicit"
    sim.advance(5)
    sim.check_health()
    lg = sim.work.dt_log.numpy()
    assert sim.health.held_over_limit == 0
    assert sim.stepper.held <= sim.stepper.safety * float(lg[3]) * (1 + 1e-6)


def test_a_frozen_step_leaves_the_bodies_in_place():
    """A step whose dt collapses below solver.dt_min is frozen (compute_dt: dt = 0, t and the step
    counter stay); in hold mode Newton is still stepped with the host's held dt, but the bodies must not
    move (coupling/kernels.py body_copy_state), and the next sync reports the blow-up."""
    from lavastruct.errors import BlowUpError

    sim = _sim("wall_impact_small", ['solver.dt_hold="on"'])
    sim.advance(3)
    q0, qd0 = sim.coupling.s0.body_q.numpy().copy(), sim.coupling.s0.body_qd.numpy().copy()
    t0, step0 = sim.time(), sim.steps()
    sim.scene.solver.dt_min = 1.0  # every limit is below 1 s: the next steps freeze
    sim.advance(2)
    assert sim.time() == t0 and sim.steps() == step0
    assert np.array_equal(sim.coupling.s0.body_q.numpy(), q0)
    assert np.array_equal(sim.coupling.s0.body_qd.numpy(), qd0)
    with pytest.raises(BlowUpError, match="collapsed"):
        sim.check_health()
