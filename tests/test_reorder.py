"""The fluid re-sorted by cell during a run (solver.resort_every, solve/reorder.py): the device's keys are the
build's Morton keys, a sort is a permutation of the fluid rows applied to every per-particle array (and to
nothing else), a run with re-sorts follows the run without them to float32 rounding, its frames stay in build
order, and a run resumed from a checkpoint written after a re-sort equals the uninterrupted run bit for bit."""

from __future__ import annotations

import json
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


def _every_array_of_n_rows(root, n):
    """Every wp.array and numpy array with n rows reachable from ``root`` through any object (Newton's too),
    by identity: an independent, broader walk than solve/reorder.py particle_arrays."""
    seen, out, stack = set(), {}, [(root, 0)]
    while stack:
        o, d = stack.pop()
        if id(o) in seen or d > 12 or isinstance(o, (str, bytes, int, float, bool, type(None), type)):
            continue
        seen.add(id(o))
        if isinstance(o, (wp.array, np.ndarray)):
            if o.ndim >= 1 and o.shape[0] == n:
                out[id(o)] = o
            continue
        if isinstance(o, dict):
            stack += [(v, d + 1) for v in o.values()]
        elif isinstance(o, (list, tuple, set)):
            stack += [(v, d + 1) for v in o]
        elif hasattr(o, "_cls") and type(o).__module__.startswith("warp"):
            stack += [(getattr(o, k, None), d + 1) for k in getattr(o._cls, "vars", {})]
        elif hasattr(o, "__dict__"):
            stack += [(v, d + 1) for v in vars(o).values()]
    return out


CRUCIBLE = ROOT / "scenarios" / "crucible_incline.toml"
#: the crucible at dp 0.03 at its own 1323 K: semi-implicit with the extrapolated guess, VFT viscosity from T,
#: conduction and cooling, implicit walls (BiCGSTAB): the scene with the most per-particle arrays
FLOWING_LAVA = ["solver.dp=0.03", "solver.resort_every=0"]


@pytest.mark.parametrize("scene,overrides,steps", [(WALL, ["solver.resort_every=0"], 150),
                                                   (CRUCIBLE, FLOWING_LAVA, 60)], ids=["wall", "lava"])
def test_a_sort_permutes_every_particle_array_and_only_the_fluid_rows(scene, overrides, steps):
    """Every array of N rows anywhere in the run (found by a walk through every object, Newton's included) is
    one a sort permutes, or the Model's host region, or ids. Then one permutation (the impact: a sort, after
    which the fluid's keys are in order; the lava: a random one): each permuted array's fluid rows are its
    old rows in the order of the permutation, its other rows untouched, and so for region."""
    sim = _sim(scene, overrides)
    for _ in range(steps // 10):
        sim.advance(10)
    m, r = sim.model, sim.stepper.reorder
    nf = m.n_fluid
    arrays = particle_arrays(r.roots, m.n)
    found = _every_array_of_n_rows(sim.stepper, m.n)
    permuted = {id(a) for a in arrays.values()} | {id(r.ids), id(m.region)}
    missed = [type(a).__name__ for k, a in found.items() if k not in permuted]
    assert not missed, missed
    before = {k: a.numpy().copy() for k, a in arrays.items()}
    region = np.asarray(m.region).copy()
    if scene == WALL:  # the impact moved the fluid out of its cells: a sort
        r._keys = wp.zeros(2 * nf, dtype=wp.uint64, device=DEVICE)  # resort_every = 0 allocates no sort
        r._values = wp.zeros(2 * nf, dtype=wp.int32, device=DEVICE)
        r.sort(sim.state.x, steps)
        keys = cell_keys_host(sim.state.x.numpy()[:nf], r.cell, r.origin)
        assert np.all(keys[1:] >= keys[:-1])
    else:  # the lava barely left its cells in 60 steps: a random permutation
        r.permute(wp.array(np.random.default_rng(5).permutation(nf).astype(np.int32), dtype=wp.int32, device=DEVICE))
    ids = r.host_ids()
    perm = ids[:nf]
    assert np.array_equal(np.sort(perm), np.arange(nf)) and not np.array_equal(perm, np.arange(nf))
    assert np.array_equal(ids[nf:], np.arange(nf, m.n))
    for k, a in arrays.items():
        now = a.numpy()
        assert np.array_equal(now[:nf], before[k][perm]), k
        assert np.array_equal(now[nf:], before[k][nf:]), k
    assert np.array_equal(m.region[:nf], region[:nf][perm]) and np.array_equal(m.region[nf:], region[nf:])


def test_a_random_permutation_changes_the_lava_run_only_at_rounding():
    """The flowing lava (semi-implicit, T, VFT viscosity, cooling, implicit walls): two runs of 40 steps, then
    the fluid rows of one permuted at random (Reorder.permute), then 30 more steps each. Any per-particle
    state left out of the permutation would put a particle's value on another particle. Measured (388 fluid
    particles): the same 248 Krylov iterations; x and T identical; v within 1.5e-6 of the largest speed (float32
    rounding: the pair sums meet their terms in another order). Bounds: the iterations equal, x within 1e-5 of
    dp, v within 5e-5 of the largest speed (33x the rounding), T within 1e-4 of its range. Leaving out the
    extrapolated guess's u^(n-1) gave 249 iterations; leaving out T, T off by 0.57 of its range (both fail)."""
    runs = []
    for permute in (False, True):
        sim = _sim(CRUCIBLE, FLOWING_LAVA)
        for _ in range(4):
            sim.advance(10)
        if permute:
            nf = sim.model.n_fluid
            perm = np.random.default_rng(7).permutation(nf).astype(np.int32)
            sim.stepper.reorder.permute(wp.array(perm, dtype=wp.int32, device=DEVICE))
            sim.stepper.reorder.sorts += 1  # in_build_order reads ids
        for _ in range(3):
            sim.advance(10)
        st = sim.state
        f = {k: sim.in_build_order(getattr(st, k).numpy())[: sim.model.n_fluid] for k in ("x", "v")}
        f["T"] = sim.in_build_order(st.extra["T"].numpy())[: sim.model.n_fluid]
        runs.append((f, sim.linear_stats()["iterations"], sim.model.dp))
    (a, it_a, dp), (b, it_b, _) = runs
    assert it_a == it_b
    assert np.abs(a["x"] - b["x"]).max() < 1e-5 * dp
    assert np.abs(a["v"] - b["v"]).max() < 5e-5 * np.abs(a["v"]).max()
    assert np.abs(a["T"] - b["T"]).max() < 1e-4 * (a["T"].max() - a["T"].min())


def _run(overrides, steps):
    sim = _sim(WALL, overrides)
    for _ in range(steps // 20):
        sim.advance(20)
    st = sim.state
    f = {k: sim.in_build_order(getattr(st, k).numpy())[: sim.model.n_fluid] for k in ("x", "v", "rho")}
    f["body_force"] = sim.coupling.body_force.numpy().copy()
    return f, sim


def test_resorted_run_follows_the_unsorted_one_to_rounding():
    """wall_impact_small for 900 steps (the surge reaches the tiles at about step 750) sorted every 20 steps,
    against no sort. The same particles and values; a pair sum meets its terms in another order, so the runs
    part at float32 rounding and the impact amplifies it. Measured: x 6.8e-5 of dp, v 9.8e-5 of the largest
    speed, rho 3.3e-6 of rho0, the body-particle forces 1.4e-3 of the largest; the lattice order against the
    cell order (another summation order, no sort) parts by more: 1.1e-4, 3.6e-4, 5.9e-6, 2.4e-3. Bounds: 10x
    the measured differences (a particle's values put on another give differences of order dp and rho0)."""
    a, _ = _run(["solver.resort_every=0"], 900)
    b, sim = _run(["solver.resort_every=20"], 900)
    r = sim.stepper.reorder
    assert r.sorts == 44 and not r.is_identity()
    sc = sim.scene
    f_max = np.abs(a["body_force"]).max()
    assert f_max > 1.0  # the impact is on [N]
    assert np.abs(a["x"] - b["x"]).max() < 1e-3 * sc.solver.dp
    assert np.abs(a["v"] - b["v"]).max() < 1e-3 * np.abs(a["v"]).max()
    assert np.abs(a["rho"] - b["rho"]).max() < 3e-5 * sc.material.density
    assert np.abs(a["body_force"] - b["body_force"]).max() < 1.5e-2 * f_max


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "lavastruct", *map(str, args)], capture_output=True, text=True)


def test_frames_in_build_order_and_resume_after_a_sort(tmp_path):
    """result.h5 frames of a run sorted every 30 steps hold the particles in build order (the unsorted run's
    frames within 1e-4 of dp: the surge has not reached the tiles by t = 0.12 s, and before the impact the
    runs part by under 1e-5 of dp); and a run stopped after its sorts and resumed from its checkpoint (which
    holds the row order and the step of the last sort) writes the uninterrupted run's result.h5 bit for bit
    (CPU: fixed kernel order)."""
    ov = ["--set", "output.interval=0.02", "--set", "output.checkpoint_every_steps=25"]
    runs = {"plain": ["--set", "solver.resort_every=0", "--set", "solver.t_end=0.12"],
            "ref": ["--set", "solver.resort_every=30", "--set", "solver.t_end=0.12"],
            "cut": ["--set", "solver.resort_every=30", "--set", "solver.t_end=0.06"]}
    for name, extra in runs.items():
        r = _cli("run", WALL, "--out", tmp_path / name, "--no-progress", *ov, *extra)
        assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "cut" / "checkpoint.h5", "r") as f:  # the checkpoint the resume starts from
        ids = f["more/particle_ids"][()]
        run = json.loads(f.attrs["run"])
    nf = _sim(WALL).model.n_fluid
    assert np.array_equal(np.sort(ids[:nf]), np.arange(nf)) and not np.array_equal(ids[:nf], np.arange(nf))
    # a sort is due 30 steps after the last one, which need not be the checkpoint's step: the resumed run must
    # know it (a lost counter sorts at another step and the runs part)
    assert 0 < run["reorder"]["sorted_at"] < run["steps_total"]
    r = _cli("run", WALL, "--out", tmp_path / "cut", "--no-progress", "--resume", *ov, "--set",
             "solver.resort_every=30", "--set", "solver.t_end=0.12")
    assert r.returncode == 0, r.stderr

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
