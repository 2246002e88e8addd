"""Row launches split over CPU threads (lavastruct/solve/threads.py, lavastruct/sph/rows.py; issue 12).

The reference is the one-thread run: a split launch computes every row with the same arithmetic and keeps
the order of every reduction's additions, so a run on 2 or 4 threads must be bit-identical to the run on 1
(no tolerance). What could break it, and what each test catches:
  * a part mapping that misses or repeats a row, or gives one Krylov slot (row % 64) to two parts (a race):
    ``test_parts_cover_each_row_once_and_own_their_slots``, on the real wp.func, for every part count;
  * a fold into a shared array that loses updates (Warp's CPU atomics are plain read-modify-writes):
    ``test_private_minimum_and_count_are_exact``;
  * a recorded launch re-issued with stale arguments: ``test_recorded_launches_follow_their_arguments``;
  * a kernel of the step that reads or writes another row's data: the whole-run comparisons (which cannot see
    the order of a Krylov slot's additions: float64 sums of float32 products come out the same in any order,
    so slot ownership is the mapping test's), on a semi-implicit
    scene with implicit no-slip walls (BiCGSTAB and the wall mirror), a coupled wall of Newton tiles and a
    lava scene with heat. The vector kernels' split threshold is lowered so that they split too.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import warp as wp
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation
from lavastruct.solve import threads as T
from lavastruct.sph.rows import SLOTS, Rows, part_dim, row_of

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(DEVICE != "cpu", reason="the split is a CPU path (one launch on CUDA)")


@wp.kernel
def mark_parts(owner: wp.array(dtype=wp.int32), hits: wp.array(dtype=wp.int32), rows: Rows):
    i = row_of(rows, wp.tid())
    if i < 0:
        return
    owner[i] = rows.part
    hits[i] = hits[i] + 1  # rows of different parts are distinct, so no other thread writes hits[i]


@given(n=st.integers(min_value=0, max_value=3000), parts=st.sampled_from([1, 2, 4, 8]))
@settings(max_examples=40, deadline=None)
def test_parts_cover_each_row_once_and_own_their_slots(n, parts):
    owner = wp.full(max(n, 1), -1, dtype=wp.int32, device="cpu")
    hits = wp.zeros(max(n, 1), dtype=wp.int32, device="cpu")
    dim = part_dim(n, parts)
    for w in range(parts):
        r = Rows()
        r.n, r.part, r.parts = n, w, parts
        wp.launch(mark_parts, dim=dim, device="cpu", inputs=[owner, hits, r])
    o, h = owner.numpy()[:n], hits.numpy()[:n]
    assert np.all(h == 1), "every row once"
    slot_owner = {}
    for i, w in enumerate(o):
        assert slot_owner.setdefault(i % SLOTS, w) == w, f"slot {i % SLOTS} in parts {slot_owner[i % SLOTS]} and {w}"
    # and the work is shared: past one block of 64 rows, every part owns slots
    if parts > 1 and n >= SLOTS:
        assert len(set(slot_owner.values())) == parts


@wp.kernel
def fold_rows(vals: wp.array(dtype=float), lo: wp.array(dtype=float), count: wp.array(dtype=wp.int32),
              rows: Rows):
    i = row_of(rows, wp.tid())
    if i < 0:
        return
    wp.atomic_min(lo, 0, vals[i])
    wp.atomic_add(count, 0, 1)


@pytest.mark.parametrize("parts", [2, 4])
def test_private_minimum_and_count_are_exact(monkeypatch, parts):
    """Each part folds into an array of its own (what the launches are given, checked directly: a lost update
    of a shared array needs the parts to overlap in time, which a loaded machine may not show), and the folds
    give the exact minimum and count, the minimum lying in the last part's rows."""
    n = 200_000
    rng = np.random.default_rng(1)
    v = rng.random(n).astype(np.float32) + 1.0
    last = SLOTS - 1  # row 63 belongs to the last part
    v[last] = 0.25
    vals = wp.array(v, dtype=float, device="cpu")
    launcher = T.RowLauncher("cpu", parts)
    given = []
    real = wp.launch

    def spy(kernel, *args, **kwargs):
        if kernel is fold_rows:
            given.append(kwargs["outputs"][:2])
        return real(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", spy)
    for repeat in range(3):  # the scratch copies are reset by the fold
        lo = wp.full(1, 1.0e30, dtype=float, device="cpu")
        count = wp.zeros(1, dtype=wp.int32, device="cpu")
        given.clear()
        launcher.launch(fold_rows, n, inputs=[vals], outputs=[T.Private(lo, "min"), T.Private(count, "sum")])
        assert len(given) == parts  # recorded: one launch per part
        assert given[0][0] is lo and given[0][1] is count
        ptrs = {(g[0].ptr, g[1].ptr) for g in given}
        assert len(ptrs) == parts, "every part writes its own copy"
        assert count.numpy()[0] == n
        assert lo.numpy()[0] == np.float32(0.25)


@wp.kernel
def scaled_rows(k: float, out: wp.array(dtype=float), rows: Rows):
    i = row_of(rows, wp.tid())
    if i >= 0:
        out[i] = k * float(i)


@wp.kernel
def shifted_rows(shift: wp.vec3, out: wp.array(dtype=float), rows: Rows):
    i = row_of(rows, wp.tid())
    if i >= 0:
        out[i] = float(i) + shift[0]


def test_recorded_launches_follow_their_arguments():
    """The parts' launches are recorded once and re-issued (solve/threads.py): another scalar value or another
    output array must get a record of its own (a key that leaves either out fails this), and an argument the
    key cannot hash (a vector) is launched without a record."""
    n = 4096
    launcher = T.RowLauncher("cpu", 2)
    a = wp.zeros(n, dtype=float, device="cpu")
    b = wp.zeros(n, dtype=float, device="cpu")
    launcher.launch(scaled_rows, n, inputs=[1.0], outputs=[a])
    launcher.launch(scaled_rows, n, inputs=[2.0], outputs=[a])
    launcher.launch(scaled_rows, n, inputs=[2.0], outputs=[b])
    assert np.array_equal(a.numpy(), 2.0 * np.arange(n, dtype=np.float32))
    assert np.array_equal(b.numpy(), a.numpy())
    for shift in (1.0, 3.0):
        launcher.launch(shifted_rows, n, inputs=[wp.vec3(shift, 0.0, 0.0)], outputs=[b])
        assert np.array_equal(b.numpy(), np.arange(n, dtype=np.float32) + shift)


class _InterruptOnce:
    """A worker's report queue whose first get() raises, as a Ctrl-C during the wait would."""

    def __init__(self, queue):
        self.queue, self.armed = queue, True

    def get(self):
        if self.armed:
            self.armed = False
            raise KeyboardInterrupt
        return self.queue.get()

    def put(self, item):
        self.queue.put(item)


def test_an_interrupt_leaves_the_workers_in_step():
    """Interrupted while waiting for its workers, a launch still takes every report: the next launch must wait
    for its own parts (taking the stale report would return with rows still unwritten)."""
    n = 200_000
    launcher = T.RowLauncher("cpu", 2)
    out = wp.zeros(n, dtype=float, device="cpu")
    launcher.launch(scaled_rows, n, inputs=[1.0], outputs=[out])  # records, starts the worker
    worker = T._workers(1)[0]
    real = worker.done
    worker.done = _InterruptOnce(real)
    try:
        with pytest.raises(KeyboardInterrupt):
            launcher.launch(scaled_rows, n, inputs=[1.0], outputs=[out])
    finally:
        worker.done = real
    time.sleep(0.2)  # the worker's part (~1 ms) has reported by now
    assert real.empty(), "a report left behind would end the next launch before its parts"
    for k in (2.0, 3.0):
        launcher.launch(scaled_rows, n, inputs=[k], outputs=[out])
        assert real.empty()
        assert np.array_equal(out.numpy(), k * np.arange(n, dtype=np.float32))


def test_thread_count_resolution(monkeypatch):
    monkeypatch.setenv("LAVASTRUCT_CPU_THREADS", "3")
    assert T.resolve_threads(0) == 2  # rounded down to a power of two (parts divide the 64 slots)
    monkeypatch.setenv("LAVASTRUCT_CPU_THREADS", "64")
    assert T.resolve_threads(0) == T.MAX_THREADS
    assert T.resolve_threads(4) == 4  # the scene's value wins
    with pytest.raises(ValueError):
        T.RowLauncher("cpu", 3)


def _run(name, overrides, threads, steps):
    sim = Simulation(load_scene(ROOT / "scenarios" / f"{name}.toml", overrides + [f"solver.cpu_threads={threads}"]),
                     DEVICE)
    sim.advance(steps)
    st_ = sim.state
    out = {k: getattr(st_, k).numpy().copy() for k in ("x", "v", "rho", "p", "t")}
    out["mu"] = sim.work.mu.numpy().copy()
    out["dt_log"] = sim.work.dt_log.numpy().copy()
    for name_, arr in sim.state.extra.items():
        out["extra:" + name_] = arr.numpy().copy()
    if sim.coupling is not None:
        out["body_force"] = sim.coupling.body_force.numpy().copy()
        out["body_q"] = sim.coupling.s0.body_q.numpy().copy()
    lin = getattr(sim.solvers.get("semi_implicit"), "linear", None)
    if lin is not None:
        s = lin.read_stats()
        out["iterations"] = np.array([s["iterations"], s["ell_overflow"]])
    return out


@pytest.mark.parametrize("name, overrides, steps", [
    ("dam_break_viscous", ["solver.dp=0.04"], 15),              # semi-implicit, implicit walls, BiCGSTAB
    ("wall_impact_small", [], 20),                              # explicit, Newton tiles
    ("crucible_incline", ["solver.dp=0.03", "fluid.0.temperature=1100"], 8),  # lava: VFT, heat, semi-implicit
    ("crucible_incline", ["solver.dp=0.03", 'material.viscosity.yield_law="bingham"',
                          "material.viscosity.yield_stress=50.0", "solver.scheme=\"explicit\""], 8),  # yield stress
])
def test_threaded_run_is_bit_identical(monkeypatch, name, overrides, steps):
    monkeypatch.setattr(T, "MIN_ROWS_VECTOR", 64)  # split the Krylov vector kernels too
    monkeypatch.setattr(T, "MIN_ROWS_PAIRS", 64)
    one = _run(name, overrides, 1, steps)
    for threads in (2, 4):
        many = _run(name, overrides, threads, steps)
        assert one.keys() == many.keys()
        for k in one:
            assert np.array_equal(one[k], many[k]), f"{name}, {threads} threads: {k} differs"
