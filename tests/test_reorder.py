"""The fluid re-sorted by cell during a run (solver.resort_every, solve/reorder.py): the device's keys are the
build's Morton keys, a sort is a permutation of the fluid rows applied to every per-particle array (and to
nothing else), a run with re-sorts follows the run without them to float32 rounding, its frames stay in build
order, and a run resumed from a checkpoint written after a re-sort equals the uninterrupted run bit for bit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from lavastruct.build.particles import morton_keys
from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation
from lavastruct.solve.reorder import cell_keys_host, morton_cell_keys, particle_arrays

ROOT = Path(__file__).resolve().parents[1]
WALL = ROOT / "scenarios" / "wall_impact_small.toml"
DEVICE = "cpu"


def _sim(path, overrides=()):
    return Simulation(load_scene(path, overrides=list(overrides)), DEVICE)


def test_device_keys_are_the_builds_morton_keys():
    """morton_cell_keys (uint64 bit spreading on the device) against build/particles.py morton_keys (a loop over
    bits on the host), for random positions over a range of cells, negative ones included (clamped to 0)."""
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.3, 2.0, (4000, 3)).astype(np.float32)
    cell, origin = 0.026, np.array([-5, -12, -3])
    keys = wp.zeros(8000, dtype=wp.uint64, device=DEVICE)
    vals = wp.zeros(8000, dtype=wp.int32, device=DEVICE)
    wp.launch(morton_cell_keys, dim=4000, device=DEVICE,
              inputs=[wp.array(x, dtype=wp.vec3, device=DEVICE), float(np.float32(1 / cell)), wp.vec3i(*origin)],
              outputs=[keys, vals])
    assert np.array_equal(keys.numpy()[:4000], cell_keys_host(x, cell, origin))
    c = np.clip(np.floor(x * np.float32(1 / cell)).astype(np.int64) - origin, 0, None)
    assert np.array_equal(cell_keys_host(x, cell, origin), morton_keys(c))
    assert np.array_equal(vals.numpy()[:4000], np.arange(4000))


def test_a_sort_of_the_built_order_moves_nothing():
    """The build sorted the fluid by these keys (stable), so a sort before the first step is the identity."""
    sim = _sim(WALL)
    r = sim.stepper.reorder
    x = sim.state.x.numpy().copy()
    r.sort(sim.state.x, 0)
    assert np.array_equal(r.host_ids(), np.arange(sim.model.n))
    assert np.array_equal(sim.state.x.numpy(), x)


def test_a_sort_permutes_every_particle_array_and_only_the_fluid_rows():
    """After 150 steps of the impact (the fluid has left its cells), one sort: the fluid's keys are in
    order, every per-particle array's fluid rows are its old rows taken in the order of the permutation,
    its other rows are untouched, and every field an effect owns (effects.py FieldSpec) is among them."""
    sim = _sim(WALL, ["solver.resort_every=0"])
    sim.advance(150)
    m, r = sim.model, sim.stepper.reorder
    nf = m.n_fluid
    arrays = particle_arrays(r.roots, m.n)
    before = {k: a.numpy().copy() for k, a in arrays.items()}
    owned = {id(a) for st in sim.stepper.states for a in st.fields().values()} | \
        {id(a) for a in sim.work.fields().values()} | {id(m.mass), id(m.kind), id(m.v_wall), id(m.wall_nd)}
    assert owned <= {id(a) for a in arrays.values()}
    r._keys = wp.zeros(2 * nf, dtype=wp.uint64, device=DEVICE)  # resort_every = 0 allocates no sort
    r._values = wp.zeros(2 * nf, dtype=wp.int32, device=DEVICE)
    r.sort(sim.state.x, 150)
    ids = r.host_ids()
    perm = ids[:nf]
    assert np.array_equal(np.sort(perm), np.arange(nf)) and not np.array_equal(perm, np.arange(nf))
    assert np.array_equal(ids[nf:], np.arange(nf, m.n))
    keys = cell_keys_host(sim.state.x.numpy()[:nf], r.cell, r.origin)
    assert np.all(np.diff(keys.astype(np.float64)) >= 0)
    for k, a in arrays.items():
        now = a.numpy()
        assert np.array_equal(now[:nf], before[k][perm]), k
        assert np.array_equal(now[nf:], before[k][nf:]), k


def _run(overrides, steps):
    sim = _sim(WALL, overrides)
    for _ in range(steps // 20):
        sim.advance(20)
    st = sim.state
    f = {k: sim.in_build_order(getattr(st, k).numpy())[: sim.model.n_fluid] for k in ("x", "v", "rho")}
    f["body_force"] = sim.coupling.body_force.numpy().copy()
    return f, sim


def test_resorted_run_follows_the_unsorted_one_to_rounding():
    """wall_impact_small for 400 steps with a sort every 20 steps against none. The particles and values are
    the same; a pair sum meets its terms in another order, so the runs part at float32 rounding and the
    impact amplifies it: bounds of 1e-4 of dp, of the largest speed, of rho0 and of the largest body force,
    as tests/test_particle_order.py allows the cell order against the lattice's after 200 steps (a wrong
    permutation of any one array gives differences of order dp and rho0)."""
    a, _ = _run(["solver.resort_every=0"], 400)
    b, sim = _run(["solver.resort_every=20"], 400)
    r = sim.stepper.reorder
    assert r.sorts == 19 and not r.is_identity()
    sc = sim.scene
    tol = 1e-4
    assert np.abs(a["x"] - b["x"]).max() < tol * sc.solver.dp
    assert np.abs(a["v"] - b["v"]).max() < tol * np.abs(a["v"]).max()
    assert np.abs(a["rho"] - b["rho"]).max() < tol * sc.material.density
    assert np.abs(a["body_force"] - b["body_force"]).max() <= tol * np.abs(a["body_force"]).max()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "lavastruct", *map(str, args)], capture_output=True, text=True)


def test_frames_in_build_order_and_resume_after_a_sort(tmp_path):
    """result.h5 frames of a run sorted every 10 steps hold the particles in build order (the unsorted run's
    frames to rounding, as above); and a run stopped after its sorts and resumed from its checkpoint (which
    holds the row order) writes the uninterrupted run's result.h5 bit for bit (CPU: fixed kernel order)."""
    ov = ["--set", "output.interval=0.02", "--set", "output.checkpoint_every_steps=25"]
    runs = {"plain": ["--set", "solver.resort_every=0", "--set", "solver.t_end=0.12"],
            "ref": ["--set", "solver.resort_every=10", "--set", "solver.t_end=0.12"],
            "cut": ["--set", "solver.resort_every=10", "--set", "solver.t_end=0.06"]}
    for name, extra in runs.items():
        r = _cli("run", WALL, "--out", tmp_path / name, "--no-progress", *ov, *extra)
        assert r.returncode == 0, r.stderr
    r = _cli("run", WALL, "--out", tmp_path / "cut", "--no-progress", "--resume", *ov, "--set",
             "solver.resort_every=10", "--set", "solver.t_end=0.12")
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "cut" / "checkpoint.h5", "r") as f:
        ids = f["more/particle_ids"][()]
    nf = _sim(WALL).model.n_fluid
    assert np.array_equal(np.sort(ids[:nf]), np.arange(nf)) and not np.array_equal(ids[:nf], np.arange(nf))

    def frames(name):
        with h5py.File(tmp_path / name / "result.h5", "r") as f:
            return {k: {q: f["frames"][k][q][()] for q in f["frames"][k]} for k in f["frames"]}, \
                {k: f["diagnostics"][k][()] for k in f["diagnostics"]}

    (plain, _), (ref, dref), (cut, dcut) = frames("plain"), frames("ref"), frames("cut")
    assert plain.keys() == ref.keys() == cut.keys() and len(ref) >= 4
    dp = load_scene(WALL).solver.dp
    last = sorted(ref)[-1]
    assert np.abs(plain[last]["x"] - ref[last]["x"]).max() < 1e-4 * dp
    for k in ref:
        for q in ref[k]:
            assert np.array_equal(ref[k][q], cut[k][q], equal_nan=True), (k, q)
    for k in dref:
        assert np.array_equal(dref[k], dcut[k], equal_nan=True), k


@pytest.mark.parametrize("bad", ["-1", "1.5", '"often"'])
def test_bad_resort_every_is_exit_2(bad, tmp_path):
    r = _cli("run", WALL, "--out", tmp_path / "o", "--no-progress", "--set", f"solver.resort_every={bad}")
    assert r.returncode == 2 and "solver.resort_every" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()
