"""The particles' memory order (issue 12; build/particles.py order_by_cells, solver.particle_order).

The build sorts the fluid block and the boundary block, each by the Z-order of its particles' cells of
the hash grid (width 2h). Two claims are checked:

* **It changes nothing but the order.** The particle set is the same (every per-particle field, row for
  row, once both are sorted by position). A run starts bit-identical: every pair sum walks the hash grid's
  cells in the grid's order and, inside a cell, the points in index order (Warp sorts the points by cell
  with a stable sort); the Z-order sort is stable too (ties in lattice order), so as long as the particles
  of a cell all come from one starting cell, the order of every float32 sum is the lattice's. On the CPU
  (one thread, deterministic) the states after 20 steps must be bit-identical once mapped back to one
  order: the semi-implicit viscous dam break (its Krylov dot products are float64 sums, in another slot
  order, rounded to float32: they come out identical) and a wall of Newton tiles (body loads). Once
  particles from different starting cells share a cell, their Z-order and lattice order can disagree and
  that cell's sums are added in another order: the runs then differ at float32 rounding, which the flow
  amplifies as it would any rounding change. The wall impact after 200 steps (a splashing front):
  measured max |dx| = 2.4e-6 dp, max |dv| = 7.6e-6 v_max, max |drho| = 4.9e-7 rho0. The bound 1e-4 (of dp,
  v_max, rho0) is 13x the largest of them, and 100x below the 1% at which a flow quantity would be
  considered changed; an order that lost or doubled a pair would move a particle's density by ~1%
  (one of ~75 neighbours) at once.
* **It does what it is for.** The neighbours of a fluid particle sit in fewer runs of nearby indices:
  counted as the distinct blocks of 32 consecutive indices (384 B of positions) among each fluid
  particle's neighbours within 2h, a proxy for the cache lines a gather reads. Measured on the crucible
  at dp 0.016 (20,630 particles): 13.86 blocks per fluid particle in lattice order, 11.28 in cell order
  (0.81); at dp 0.008 (102k particles) 18.6 against 11.7 (0.63): the gain grows with the lattice's planes.
  The bound 0.9 is above the measured 0.81 for float noise in the build, and below 1 so that an order that
  does nothing (or the lattice's) fails.
"""

from pathlib import Path

import numpy as np
import pytest

from conftest import DEVICE
from lavastruct.build.particles import build_particles, morton_keys, neighbour_blocks
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("x", "v", "rho", "kind", "v_wall", "region", "wall_nd")


def _scene(name, overrides, order):
    return load_scene(ROOT / "scenarios" / f"{name}.toml", overrides + [f'solver.particle_order="{order}"'])


def test_morton_keys_interleave_bits():
    # (x, y, z) = (1, 0, 0) -> bit 0, (0, 1, 0) -> bit 1, (0, 0, 1) -> bit 2, (2, 0, 0) -> bit 3
    keys = morton_keys(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0], [3, 3, 3]]))
    assert keys.tolist() == [1, 2, 4, 8, 63]


def test_same_particles_each_block_in_place():
    parts = {o: build_particles(_scene("wall_impact_small", [], o)) for o in ("lattice", "cells")}
    a, b = parts["lattice"], parts["cells"]
    assert a.n == b.n and a.n_fluid == b.n_fluid
    assert not np.array_equal(a.x, b.x), "the cell order should differ from the lattice's"
    # the fluid stays first, the boundary after it, the body particles last and untouched
    for p in (a, b):
        assert np.all(p.kind[: p.n_fluid] == 0) and np.all(p.kind[p.n_fluid:] != 0)
    assert np.array_equal(a.body_id, b.body_id)
    nb = int(np.count_nonzero(a.body_id < 0))
    assert np.array_equal(a.x[nb:], b.x[nb:])
    ka, kb = np.lexsort(a.x.T), np.lexsort(b.x.T)
    for f in FIELDS:
        assert np.array_equal(getattr(a, f)[ka], getattr(b, f)[kb]), f


def _states(name, overrides, checkpoints):
    """{order: [the fields at each step count of ``checkpoints``, in the lattice order's row order]}."""
    out = {}
    for order in ("lattice", "cells"):
        sim = Simulation(_scene(name, overrides, order), DEVICE)
        key = np.lexsort(sim.state.x.numpy().T)
        rows, done = [], 0
        for steps in checkpoints:
            while done < steps:  # in chunks of 20, as a run advances: the cells run re-sorts at step 100
                k = min(20, steps - done)
                sim.advance(k)
                done += k
            st = sim.state
            # in build order (the cells run re-sorts its fluid: solver.resort_every), then in lattice order
            f = {k: sim.in_build_order(getattr(st, k).numpy())[key] for k in ("x", "v", "rho", "p")}
            f["t"] = st.t.numpy().copy()
            f["mu"] = sim.in_build_order(sim.work.mu.numpy())[key]
            if sim.coupling is not None:
                f["body_force"] = sim.coupling.body_force.numpy().copy()
                f["body_q"] = sim.coupling.s0.body_q.numpy().copy()
            rows.append(f)
        out[order] = rows
    return out


def _assert_identical(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_viscous_dam_break_starts_identical():
    runs = _states("dam_break_viscous", ["solver.dp=0.04"], [20])
    _assert_identical(runs["lattice"][0], runs["cells"][0])


def test_wall_impact_identical_then_equal_to_rounding():
    runs = _states("wall_impact_small", [], [20, 200])
    _assert_identical(runs["lattice"][0], runs["cells"][0])
    a, b = runs["lattice"][1], runs["cells"][1]
    sc = _scene("wall_impact_small", [], "cells")
    dp, rho0, tol = sc.solver.dp, sc.material.density, 1e-4
    vmax = np.abs(a["v"]).max()
    assert np.abs(a["t"] - b["t"]).max() < tol * a["t"].max()
    assert np.abs(a["x"] - b["x"]).max() < tol * dp
    assert np.abs(a["v"] - b["v"]).max() < tol * vmax
    assert np.abs(a["rho"] - b["rho"]).max() < tol * rho0
    # the surge reaches the tiles at about step 750 (tests/test_reorder.py compares the loads after it): at step
    # 200 no body particle carries a force in either order
    assert np.abs(a["body_force"]).max() == 0.0 and np.abs(b["body_force"]).max() == 0.0


def test_cell_order_gathers_from_fewer_blocks():
    pytest.importorskip("scipy")
    dp = 0.016
    blocks = {}
    for order in ("lattice", "cells"):
        sc = _scene("crucible_incline", [f"solver.dp={dp}"], order)
        blocks[order] = neighbour_blocks(build_particles(sc), 2 * sc.solver.h_factor * dp)
    assert blocks["cells"] < 0.9 * blocks["lattice"], blocks
