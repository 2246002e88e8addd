"""The neighbour list of a stage (issue 12; sph/neighbours.py, solver.neighbour_list): the hash grid is
queried once per particle and stage and every pair kernel reads the list row of its centre. A row keeps
the query's candidates within the support in the query's order, so each sum folds the same pairs in the
same order: on the CPU (one thread, deterministic sums) every array after 20 steps must be bit-identical
to the run with the list off (solver.neighbour_list = "on" / "off"), for every kind of pair kernel the shipped
scenes launch:

* the semi-implicit viscous dam break: assembled operator, implicit wall mirror, dummy walls;
* a wall of Newton tiles: body loads and the boundary state of body particles;
* the lava crucible with a yield stress: conduction, wall temperature, surface cooling (its solid scan
  around a point that is no particle takes the query path), the strain rate of the yield law;
* the dam break periodic in y: periodic images coded in the list entries, dynamic walls.

A row longer than the list's width falls back to the query: with the width cut to 16 slots most fluid
rows overflow and the run must still be bit-identical; so must a run with the rows in the CUDA layout.
The rows themselves are checked against a brute force count of the pairs within the list radius, and
the dry boundary must have no row (it does no neighbour work)."""

from pathlib import Path

import numpy as np
import pytest

from conftest import DEVICE
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
YIELD = ['material.viscosity.yield_law="bingham"', "material.viscosity.yield_stress=50.0"]
CASES = {"dam_break_viscous_semi_implicit": ("dam_break_viscous", ["solver.dp=0.04"]),
         "wall_impact_small": ("wall_impact_small", []),
         "crucible_lava_yield": ("crucible_incline", ["solver.dp=0.04"] + YIELD),
         "dam_break_periodic": ("dam_break", [])}
STEPS = 20


def _sim(scene_name, overrides, on):
    scene = load_scene(ROOT / "scenarios" / f"{scene_name}.toml", overrides + [f'solver.neighbour_list="{on}"'])
    return Simulation(scene, DEVICE)


def _arrays(sim):
    st, w = sim.state, sim.work
    out = {k: getattr(st, k).numpy().copy() for k in ("x", "v", "rho", "p")}
    out.update({k: getattr(w, k).numpy().copy() for k in ("a", "drho", "xh", "vh", "rhoh", "ph", "mu")})
    out.update({k: a.numpy().copy() for k, a in (st.extra | w.extra).items()})
    if sim.coupling is not None:
        out["body_force"] = sim.coupling.body_force.numpy().copy()
        out["body_q"] = sim.coupling.s0.body_q.numpy().copy()
    return out


def _assert_identical(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


@pytest.mark.parametrize("case", list(CASES))
def test_list_changes_nothing(case):
    scene_name, overrides = CASES[case]
    runs = {}
    for on in ("on", "off"):
        sim = _sim(scene_name, overrides, on)
        sim.advance(STEPS)
        runs[on] = _arrays(sim)
        if on == "on":
            nb = sim.solvers[sim.scheme].nb
            assert nb.on == 1
            if case == "dam_break_periodic":
                # rows hold periodic images (entry = j * 32 + k, k != 13 for a shifted image)
                assert sim.model.params.n_images > 1
                codes = nb.index.numpy() % 32
                assert np.any((codes != 0) & (codes != 13))
    _assert_identical(runs["on"], runs["off"])


def test_rows_overflowing_the_width_take_the_query_path():
    sim = _sim("dam_break_viscous", ["solver.dp=0.04"], "on")
    nb = sim.solvers[sim.scheme].nb
    nb.width = 16  # a row (about 70 neighbours in the bulk) longer than 16 slots queries the grid instead
    sim.advance(STEPS)
    count = nb.count.numpy()[: sim.model.n_fluid]
    assert np.mean(count == -1) > 0.5, "most fluid rows should have overflowed"
    ref = _sim("dam_break_viscous", ["solver.dp=0.04"], "off")
    ref.advance(STEPS)
    _assert_identical(_arrays(sim), _arrays(ref))


def test_cuda_layout_of_the_rows():
    """What CUDA runs differently, forced on the CPU: the CUDA layout (slot stride N: entry e of row i at
    i + e N, so neighbouring threads read neighbouring words) of the neighbour list and of the viscous
    operator's ELL rows (fluid rows, their wall entries, the implicit wall mirror's rows, numbered by an atomic
    count instead of the CPU's prefix sum), BiCGSTAB with its scalar steps folded into the vector kernels
    (bicg_*_fused), and the products' reductions summed over blocks (apply_assembled_blocks). The run must be
    bit-identical to the query path in the CPU's row-contiguous layout with the one-thread scalar kernels."""
    sim = _sim("dam_break_viscous", ["solver.dp=0.04"], "on")
    solver = sim.solvers[sim.scheme]
    nb, lin = solver.nb, solver.linear
    assert (nb.row_stride, nb.slot_stride) == (nb.width, 1)  # the CPU's contiguous rows
    assert lin.ss == 1 and lin.k_wall > 0 and lin.k_b > 0  # implicit walls: all three kinds of ELL rows
    assert lin.method == "bicgstab" and not lin.fused
    nb.row_stride, nb.slot_stride = 1, sim.model.n
    lin.ss = sim.model.n
    lin.ss_b = sim.model.n_boundary
    assert lin.compact_wet
    lin.compact_wet = False  # CUDA numbers the wet wall rows with an atomic count, the CPU by a prefix sum
    lin.fused = True
    lin.blocks = True  # the products' reductions summed over blocks (a CPU block is one thread: the same sums)
    sim.advance(STEPS)
    assert np.all(nb.count.numpy()[: sim.model.n_fluid] > 0)
    ref = _sim("dam_break_viscous", ["solver.dp=0.04"], "off")
    ref.advance(STEPS)
    _assert_identical(_arrays(sim), _arrays(ref))


def test_rows_are_the_pairs_within_the_radius():
    """After a step, row i of every active fluid particle and of every wet wall particle holds exactly the
    j with |x_i - x_j| < radius at the stage the list was built on (the predictor's x*), each once; a dry
    wall particle has no row (count -1)."""
    sim = _sim("dam_break_viscous", ["solver.dp=0.04"], "on")
    sim.advance(3)
    solver = sim.solvers[sim.scheme]
    nb, m = solver.nb, sim.model
    x = sim.work.xh.numpy().astype(np.float64)  # the last stage built (stage 1, x*)
    count, index = nb.count.numpy(), nb.index.numpy()
    wet = solver.wet.numpy()
    kind = m.kind.numpy()
    rows = np.flatnonzero((kind == 0) | (wet != 0))
    assert np.all(count[rows] >= 0)
    dry = np.flatnonzero((kind != 0) & (wet == 0) & (np.arange(m.n) < m.body_start))
    assert dry.size > 0.5 * m.n_boundary and np.all(count[dry] == -1)
    r2 = nb.radius ** 2
    rng = np.random.default_rng(0)
    for i in rng.choice(rows, 200, replace=False):
        d2 = np.sum((x - x[i]) ** 2, axis=1)
        # a pair at the radius to float32 rounding may fall either way: compare away from it (0.1%)
        sure_in = set(np.flatnonzero(d2 < r2 * 0.999))
        maybe = set(np.flatnonzero(d2 < r2 * 1.001))
        e = index[i * nb.row_stride + np.arange(count[i]) * nb.slot_stride]
        j = e // 32
        assert len(set(j)) == len(j), "a neighbour listed twice"
        assert sure_in <= set(j) <= maybe


def test_auto_builds_the_list_where_it_pays():
    """solver.neighbour_list = "auto": the semi-implicit solver (viscous operator passes) and a scene with heat
    transfer or a yield stress build the list; the explicit step of an isothermal Newtonian fluid, where it cost
    5-8% on the CPU (benchmarks/RESULTS.md), does not, and in a scheme = "auto" scene only its semi-implicit
    solver does."""
    def lists(scene_name, overrides):
        sim = _sim(scene_name, overrides, "auto")
        return {k: s.nb.on for k, s in sim.solvers.items()}

    assert lists("dam_break", []) == {"explicit": 0}
    assert lists("dam_break_viscous", ["solver.dp=0.04"]) == {"semi_implicit": 1}
    assert lists("dam_break_viscous", ["solver.dp=0.04", 'solver.scheme="auto"']) == {"explicit": 0,
                                                                                      "semi_implicit": 1}
    assert lists("crucible_incline", ["solver.dp=0.04", 'solver.scheme="explicit"']) == {"explicit": 1}


def test_auto_scheme_declares_what_each_solver_launches():
    """In a scheme = "auto" scene the semi-implicit solver builds the list and the explicit one marks the wet
    boundary with mark_wet: running a step with each, every kernel launched is one the effect plan declares
    (what `lavastruct validate` prints; tests/test_composed_step.py checks the shipped scenes)."""
    from test_composed_step import launched, matches

    sim = _sim("dam_break_viscous", ["solver.dp=0.04", 'solver.scheme="auto"'], "auto")
    got = set()
    for scheme in ("explicit", "semi_implicit"):
        sim.scheme = scheme
        got |= launched(sim, 1)
    assert {"mark_wet", "neighbour_list", "neighbour_list_solid"} <= got
    declared = sim.model.plan.kernels
    assert not [n for n in got if not matches(n, declared)]


def test_a_run_too_large_for_one_list_array_queries_the_grid():
    """N * width above 2^31 - 1 entries cannot be one Warp array (16.7M particles at h = 1.3 dp, width 128): the
    solver then queries the grid (nb.on = 0) instead of failing to build; just below it the list is allocated."""
    from types import SimpleNamespace

    from lavastruct.solve.integrators import LIST_MAX_ENTRIES, make_neighbours
    from lavastruct.solve.linear import neighbour_slots

    width = neighbour_slots(1.3)
    scene = SimpleNamespace(solver=SimpleNamespace(neighbour_list="on"))
    big = SimpleNamespace(scene=scene, n=LIST_MAX_ENTRIES // width + 1, h=1.3e-3, dp=1e-3, support=2.6e-3,
                          device="cpu")
    nb = make_neighbours(big, SimpleNamespace(id=0), "explicit")
    assert nb.on == 0 and nb.index.shape == (1,)
    small = SimpleNamespace(scene=scene, n=1000, h=1.3e-3, dp=1e-3, support=2.6e-3, device="cpu")
    nb = make_neighbours(small, SimpleNamespace(id=0), "explicit")
    assert nb.on == 1 and nb.index.shape == (1000 * width,)
