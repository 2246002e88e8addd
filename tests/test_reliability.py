"""Reliability (issue 14): inputs that used to crash or slip through are exit 2 naming the key; an honest
run status (running / interrupted / blow-up, signals, dt_min, health counts, output directories); resume
from a killed run equal bit for bit to the uninterrupted run (CPU); memory estimated before allocating;
and a property-based test that no mutated shipped scene ends in a traceback."""

from __future__ import annotations

import copy
import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from lavastruct.cli import main

ROOT = Path(__file__).resolve().parents[1]
DAM = ROOT / "scenarios" / "dam_break.toml"
WALL = ROOT / "scenarios" / "wall_impact.toml"
# the dam-break slab at dp = 0.02 m (a periodic axis must span 4h): 300 fluid + 1188 boundary particles
SMALL = ["--set", "solver.dp=0.02", "--set", "domain.hi=[0.6, 0.12, 0.3]", "--set", "fluid.0.hi=[0.1, 0.12, 0.2]"]

# a tiny coupled scene: a dam break onto a resting block, with a probe (about 1.4k particles, ~30 ms a step)
TINY_BODY = """
name = "tiny_body"
gravity = [0.0, 0.0, -9.81]

[domain]
lo = [0.0, 0.0, 0.0]
hi = [0.4, 0.12, 0.3]
periodic = ["y"]

[solver]
dp = 0.02
t_end = 0.1

[material]
density = 1000.0
viscosity = { law = "constant", nu = 1e-4 }

[[fluid]]
type = "box"
lo = [0.0, 0.0, 0.0]
hi = [0.14, 0.12, 0.16]

[[boundary]]
type = "tank"
lo = [0.0, -1.0, 0.0]
hi = [0.4, 2.0, 0.3]
open_faces = ["+z", "-y", "+y"]

[[body]]
name = "block"
type = "box"
size = [0.06, 0.12, 0.06]
position = [0.3, 0.06, 0.03]
density = 600.0
mode = "resting"

[[probe]]
name = "p0"
quantity = "pressure"
position = [0.05, 0.06, 0.02]
interval = 0.004

[output]
interval = 0.02
checkpoint_every_steps = 20
"""


def cli(capsys, *argv):
    """``lavastruct ARGV`` in-process: (exit code, stderr)."""
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def run_proc(*argv, cwd=None, timeout=600):
    return subprocess.run([sys.executable, "-m", "lavastruct", *map(str, argv)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


# -- 1. inputs that crashed or slipped through ----------------------------------------------------------
BAD_SETS = [
    (DAM, "solver.dp=inf", "solver.dp: expected a finite number"),
    (DAM, "solver.t_end=inf", "solver.t_end: expected a finite number"),
    (DAM, "solver.c0=inf", "solver.c0: expected a finite number"),
    (DAM, "domain.hi=[inf, 0.06, 0.3]", "domain.hi[0]: expected a finite number"),
    (DAM, "material.density=inf", "material.density: expected a finite number"),
    (DAM, "gravity=[nan, 0.0, -9.81]", "gravity[0]: expected a finite number"),
    (DAM, "gravity=[0.0, 0.0, inf]", "gravity[2]: expected a finite number"),
    (DAM, "gravity=[]", "gravity: expected a list of 3 numbers, got 0"),
    (DAM, "fluid.0.velocity=[nan, 0.0, 0.0]", "fluid[0].velocity[0]: expected a finite number"),
    (DAM, "solver.dt_min=0.5", "solver.dt_min: expected a value <= solver.dt_max"),
    (DAM, "heat.k=inf", "heat.k: expected a finite number"),
    (DAM, "boundary.0.normal=[nan, 0.0, 1.0]", "boundary[0].normal[0]: expected a finite number"),
    (DAM, "boundary.0.angle=nan", "boundary[0].angle: expected a finite number"),
    (DAM, "solver.sync_interval=99999999999", "solver.sync_interval: expected an integer of magnitude below 2^31"),
    (DAM, "solver.boundary_layers=1000", "solver.boundary_layers: expected a value <= 32"),
    (DAM, 'name="../../x"', "name: expected a plain name"),
    (DAM, 'material.viscosity={law="vft"}', "material.viscosity.vft_C"),
    (WALL, "body.0.density=inf", "body[0].density: expected a finite number"),
    (WALL, "body.0.position=[10.85, 0.05, 0.05]", "body[0].position: body 'tile_r0c0' spans"),
    (WALL, "body.1.position=[0.85, 0.07, 0.05]", "body[1].position: body 'tile_r0c1' overlaps body 'tile_r0c0'"),
    (WALL, "body.0.position=[nan, 0.05, 0.05]", "body[0].position[0]: expected a finite number"),
    (WALL, "body.0.external_force=[0.0, nan, 0.0]", "body[0].external_force[1]: expected a finite number"),
]


@pytest.mark.parametrize("scene,override,message", BAD_SETS, ids=[b[1] for b in BAD_SETS])
def test_bad_value_is_exit_2_naming_the_key(capsys, tmp_path, scene, override, message):
    extra = ["--set", "heat.T_fluid=600"] if "vft" in override else []  # vft_C = 610 K above the fluid
    for cmd in (["validate", scene], ["run", scene, "--out", tmp_path / "out", "--no-progress"]):
        rc, err = cli(capsys, *cmd, "--set", override, *extra)
        assert rc == 2, err
        assert message in err, err
        assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_touching_tiles_stay_accepted():
    from lavastruct.scene import load_scene

    load_scene(WALL)  # 3 x 3 stacked tiles share faces


def test_validate_json_is_strict(capsys):
    rc = main(["validate", str(DAM), "--json", *SMALL])
    out = capsys.readouterr().out
    assert rc == 0
    info = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert info["memory"]["particles"] == info["particles"]["total"]


def test_out_refusals_before_building(capsys, tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    rc, err = cli(capsys, "run", DAM, "--out", a_file, "--no-progress")
    assert rc == 2 and "is not a directory" in err
    rc, err = cli(capsys, "run", DAM, "--out", a_file / "sub" / "run", "--no-progress")
    assert rc == 2 and "which is a file" in err
    rc, err = cli(capsys, "run", DAM, "--out", "/proc/lavastruct_run", "--no-progress")
    assert rc == 2 and "cannot write to /proc" in err
    busy = tmp_path / "busy"
    (busy / "result.h5").mkdir(parents=True)
    rc, err = cli(capsys, "run", DAM, "--out", busy, "--no-progress")
    assert rc == 2 and "is a directory where the run writes a file" in err
    assert sorted(p.name for p in busy.iterdir()) == ["result.h5"]  # nothing left behind
    rc, err = cli(capsys, "run", DAM, "--out", busy, "--no-progress", "--overwrite")
    assert rc == 2 and "is a directory where the run writes a file" in err
    assert "Traceback" not in err


# -- 2. honest status ---------------------------------------------------------------------------------
def test_existing_run_dir_refused_unless_overwrite_or_resume(tmp_path):
    out = tmp_path / "run"
    args = ["run", DAM, "--out", out, "--no-progress", *SMALL, "--set", "solver.t_end=0.004"]
    assert run_proc(*args).returncode == 0
    r = run_proc(*args)
    assert r.returncode == 2 and "already holds a run" in r.stderr and "--resume" in r.stderr
    (out / "FAILED.txt").write_text("stale")
    r = run_proc(*args, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert not (out / "FAILED.txt").exists()  # nothing of the previous run is presented as this one's
    with h5py.File(out / "result.h5", "r") as f:
        assert f.attrs["status"] == "ok"
    assert (out / "run.log").read_text().count(" INFO done:") == 1


def test_blow_up_before_first_frame_names_the_t0_checkpoint(tmp_path):
    out = tmp_path / "run"
    r = run_proc("run", DAM, "--out", out, "--no-progress", *SMALL, "--set", "solver.c0=0.6",
                 "--set", "output.interval=1.0")
    assert r.returncode == 3, r.stderr
    text = (out / "FAILED.txt").read_text()
    assert "checkpoint.h5 (t = 0 s, step 0)" in text, text
    with h5py.File(out / "checkpoint.h5", "r") as f:
        assert f.attrs["step"] == 0 and f.attrs["t"] == 0.0
    out2 = tmp_path / "run2"
    r = run_proc("run", DAM, "--out", out2, "--no-progress", *SMALL, "--set", "solver.c0=0.6",
                 "--set", "output.interval=1.0", "--set", "output.checkpoint=false")
    assert r.returncode == 3
    assert "No checkpoint of this run was written" in (out2 / "FAILED.txt").read_text()
    assert not (out2 / "checkpoint.h5").exists()


def test_dt_min_stops_at_once(tmp_path):
    """The sound-speed limit at dp = 0.02 m is 3.3e-4 s: dt_min = 5e-4 collapses the first step; the run
    must stop there (t = 0), not keep stepping at dt_min."""
    out = tmp_path / "run"
    r = run_proc("run", DAM, "--out", out, "--no-progress", *SMALL, "--set", "solver.dt_min=5e-4",
                 "--set", "solver.t_end=0.01")
    assert r.returncode == 3, r.stderr
    assert "blow-up at t = 0 s, step 0" in r.stderr and "below dt_min" in r.stderr, r.stderr


def test_health_counts_particles_not_particle_steps():
    from lavastruct.errors import BlowUpError
    from lavastruct.scene import load_scene
    from lavastruct.simulation import Simulation

    sim = Simulation(load_scene(DAM, [s for s in SMALL if s != "--set"]), "cpu")
    nf = sim.model.n_fluid
    v = sim.state.v.numpy()
    v[:nf] = np.nan
    sim.state.v.assign(v)
    sim.advance(10)
    with pytest.raises(BlowUpError, match=rf"\b{nf} particle\(s\) with NaN"):
        sim.check_health()
    assert not sim.work.health.numpy()[[0, 1, 3, 4, 5]].any()  # reset once reported


def _wait_for_checkpoint(path: Path, step: int, proc, timeout=300) -> None:
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < timeout:
        try:
            with h5py.File(path, "r", locking=False) as f:
                if int(f.attrs["step"]) >= step:
                    return
        except (OSError, KeyError):
            pass
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint at step >= {step} (rc {proc.poll()})")


def _read_all(path: Path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def _assert_same_run(ref: Path, cut: Path) -> dict:
    """Every dataset of cut/result.h5 equals ref/result.h5's bit for bit (NaN = NaN); returns ref's datasets."""
    a, b = _read_all(ref / "result.h5"), _read_all(cut / "result.h5")
    assert sorted(a) == sorted(b)
    differ = [k for k in a if not (a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True))]
    assert not differ, differ
    return a


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_signal_checkpoints_and_marks_interrupted(tmp_path, sig, code):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "lavastruct", "run", DAM, "--out", out, "--no-progress", *SMALL,
                          "--set", "output.interval=0.01", "--set", "solver.t_end=1.0"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_checkpoint(out / "checkpoint.h5", 1, p)
    with h5py.File(out / "result.h5", "r", locking=False) as f:
        assert f.attrs["status"] == "running"
    p.send_signal(sig)
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err
    assert "Traceback" not in err and "interrupted by signal" in err
    with h5py.File(out / "result.h5", "r") as f:
        assert f.attrs["status"] == "interrupted"
        t_file = float(f.attrs["t"])
    with h5py.File(out / "checkpoint.h5", "r") as f:
        assert float(f.attrs["t"]) == t_file > 0  # the final checkpoint is the state the run stopped at


# -- 3. resume ----------------------------------------------------------------------------------------
def test_resume_after_sigkill_equals_uninterrupted_run(tmp_path):
    """CPU: Warp runs kernels in a fixed order, so with every array a step reads restored (checkpoint.h5)
    the resumed frames, diagnostics, body rows and probe samples equal the uninterrupted run's bit for bit."""
    scene = tmp_path / "tiny_body.toml"
    scene.write_text(TINY_BODY)
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    r = run_proc("run", scene, "--out", ref, "--no-progress")
    assert r.returncode == 0, r.stderr
    p = subprocess.Popen([sys.executable, "-m", "lavastruct", "run", scene, "--out", cut, "--no-progress"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for_checkpoint(cut / "checkpoint.h5", 100, p)  # a sync checkpoint (every 20 steps), between frames
    p.kill()
    p.wait()
    with h5py.File(cut / "result.h5", "r", locking=False) as f:
        assert f.attrs["status"] == "running"  # killed: never "ok"
    r = run_proc("run", scene, "--out", cut, "--no-progress", "--resume")
    assert r.returncode == 0, r.stderr
    assert "resuming from" in r.stderr
    a = _assert_same_run(ref, cut)
    assert any(k.startswith("bodies/block/") for k in a) and any(k.startswith("probes/p0/") for k in a)
    print(f"\nresume: {len(a)} datasets (frames, diagnostics, /bodies, /probes) bit-equal to the uninterrupted run")
    with h5py.File(cut / "result.h5", "r") as f:
        assert f.attrs["status"] == "ok" and f.attrs["resumed"] == 1
    # a different scene is refused
    r = run_proc("run", scene, "--out", cut, "--no-progress", "--resume", "--set", "material.viscosity.nu=2e-4")
    assert r.returncode == 2 and "different scene" in r.stderr and "material.viscosity.nu" in r.stderr


def test_resume_of_a_semi_implicit_lava_run_equals_the_uninterrupted_run(tmp_path):
    """The semi-implicit scheme with the lava at the viscosity cap: besides the State and the Workspace, a
    step reads the linear solver's previous velocity and time (the extrapolated initial guess,
    solve/initial_guess.py). A run stopped at t_end = 0.003 s and resumed to 0.006 s writes the frames and
    diagnostics of the uninterrupted run bit for bit (CPU: fixed kernel order)."""
    crucible = ROOT / "scenarios" / "crucible_incline.toml"
    ov = ["--set", "solver.dp=0.05", "--set", "fluid.0.temperature=1100", "--set", 'solver.scheme="semi_implicit"',
          "--set", "output.interval=0.001", "--set", "output.checkpoint_every_steps=5"]
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    r = run_proc("run", crucible, "--out", ref, "--no-progress", *ov, "--set", "solver.t_end=0.006")
    assert r.returncode == 0, r.stderr
    r = run_proc("run", crucible, "--out", cut, "--no-progress", *ov, "--set", "solver.t_end=0.003")
    assert r.returncode == 0, r.stderr
    r = run_proc("run", crucible, "--out", cut, "--no-progress", "--resume", *ov, "--set", "solver.t_end=0.006")
    assert r.returncode == 0, r.stderr
    a = _assert_same_run(ref, cut)
    assert any(k.endswith("/T") for k in a) and "diagnostics/cg_iterations" in a


def test_resume_of_a_wall_with_resting_tiles_equals_the_uninterrupted_run(tmp_path):
    """Resting tiles: Newton's sticky contact matching keeps the previous step's contacts, so a checkpoint
    must hold them too (coupling/newton_coupling.py _newton_history). Without them the resumed tiles'
    velocities differed from the uninterrupted run's by up to 2.5e-4 m/s; with them, bit for bit."""
    wall = ROOT / "scenarios" / "wall_impact_small.toml"
    ov = ["--set", "output.interval=0.005", "--set", "output.checkpoint_every_steps=5"]
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    for out, extra in ((ref, ["--set", "solver.t_end=0.02"]), (cut, ["--set", "solver.t_end=0.01"]),
                       (cut, ["--resume", "--set", "solver.t_end=0.02"])):
        r = run_proc("run", wall, "--out", out, "--no-progress", *ov, *extra)
        assert r.returncode == 0, r.stderr
    a = _assert_same_run(ref, cut)
    assert sum(k.startswith("bodies/tile_") and k.endswith("/velocity") for k in a) == 6  # the 3 x 2 wall


def test_checkpoint_is_atomic_and_complete(tmp_path):
    from lavastruct.io.hdf5 import read_checkpoint

    out = tmp_path / "run"
    r = run_proc("run", DAM, "--out", out, "--no-progress", *SMALL, "--set", "solver.t_end=0.004",
                 "--set", "output.checkpoint_every_steps=5")
    assert r.returncode == 0, r.stderr
    assert not list(out.glob("*.tmp"))
    ck = read_checkpoint(out / "checkpoint.h5")
    for name in ("x", "v", "rho", "p", "xh", "vh", "dt_array", "t", "step", "model_v_wall", "model_wall_nd"):
        assert name in ck["arrays"], name
    assert ck["run"]["writer"]["frames"] >= 2 and "next_out" in ck["run"]


# -- 4. memory ----------------------------------------------------------------------------------------
def _warp_bytes(root) -> int:
    import warp as wp

    seen, total, stack = set(), 0, [root]
    while stack:
        o = stack.pop()
        if id(o) in seen:
            continue
        seen.add(id(o))
        if isinstance(o, wp.array):
            total += o.capacity
        elif isinstance(o, (list, tuple)):
            stack.extend(o)
        elif isinstance(o, dict):
            stack.extend(o.values())
        elif hasattr(o, "__dict__") and any(c.__module__.startswith(("lavastruct", "newton")) for c in type(o).__mro__):
            # (a @wp.struct instance of lavastruct's, e.g. the solvers' Neighbours, has its class in its MRO)
            stack.extend(vars(o).values())
    return total


@pytest.mark.parametrize("scheme", ["explicit", "semi_implicit"])
def test_memory_estimate_within_25_percent(tmp_path, scheme):
    import tracemalloc

    from lavastruct.build.particles import build_particles
    from lavastruct.model import estimate_memory
    from lavastruct.scene import load_scene
    from lavastruct.simulation import Simulation

    if scheme == "explicit":
        path = tmp_path / "s.toml"
        path.write_text(TINY_BODY)
        scene = load_scene(path)
    else:
        scene = load_scene(DAM, [s for s in SMALL if s != "--set"] + ['solver.scheme="semi_implicit"'])
    pre = estimate_memory(scene)  # from the lattice only, nothing built
    tracemalloc.start()
    build_particles(scene)
    host_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    sim = Simulation(scene, "cpu")
    est = estimate_memory(sim.model)
    actual = _warp_bytes(sim)
    print(f"\nmemory ({scheme}): Warp arrays {actual} B, estimated {est['device_arrays']} B "
          f"({est['device_arrays'] / actual:.3f}); lattice build peak {host_peak} B, estimated {pre['host_build']} B "
          f"({pre['host_build'] / host_peak:.3f})")
    assert abs(est["device_arrays"] / actual - 1) < 0.25
    assert abs(pre["host_build"] / host_peak - 1) < 0.25


@pytest.mark.parametrize("override", ["solver.dp=1e-9", "domain.hi=[1e4, 0.06, 1e4]"])
def test_huge_request_refused_quickly(capsys, override):
    t0 = time.perf_counter()
    rc, err = cli(capsys, "validate", DAM, "--set", override, *(["--set", "domain.periodic=[]"]
                                                                  if "domain" in override else []))
    assert rc == 2 and "memory: this scene needs" in err and "available" in err, err
    assert time.perf_counter() - t0 < 10


def test_assembled_operator_beyond_one_array_refused():
    """The assembled viscous operator holds n x slots ELL entries in one Warp array (2^31 - 1 elements at most,
    the int32 index range of its kernels); past it the run is refused with the key to change, not overflowed."""
    from lavastruct.errors import SceneError
    from lavastruct.model import ARRAY_MAX_ELEMENTS, ell_array_limit
    from lavastruct.scene.loader import load_scene
    from lavastruct.solve.linear import neighbour_slots

    scene = load_scene(ROOT / "scenarios" / "dam_break_viscous.toml")
    slots = neighbour_slots(scene.solver.h_factor)
    n_max = ARRAY_MAX_ELEMENTS // slots
    ell_array_limit(scene, n_max)  # fits
    with pytest.raises(SceneError, match="solver.linear.operator"):
        ell_array_limit(scene, n_max + 1)
    ell_array_limit(load_scene(ROOT / "scenarios" / "dam_break_viscous.toml",
                               ['solver.linear.operator="matrix_free"']), n_max + 1)  # no ELL rows
    ell_array_limit(load_scene(DAM), n_max + 1)  # explicit: no operator


# -- 5. property-based: no mutated shipped scene ends in a traceback ------------------------------------
SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))
RAW = {p.name: tomllib.loads(p.read_text()) for p in SHIPPED}


def _paths(node, prefix=()):
    """Every (path, value) of a scene tree (tables, arrays of tables, leaves)."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _set(tree, path, value):
    node = tree
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value


def _delete(tree, path):
    node = tree
    for k in path[:-1]:
        node = node[k]
    del node[path[-1]]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _toml(tree: dict) -> str:
    """A scene tree as TOML (every table inline), enough for the mutated scenes."""
    return "".join(f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in tree.items())


#: built by the property test's in-process validate (seconds each); the mesh and body scenes take 5-20 s to
#: build on 2 cores, so their mutations go through the scene checks and the memory estimate only
FAST = ("dam_break.toml", "hydrostatic.toml", "poiseuille.toml", "spheric_test2.toml")


def test_mutated_scenes_never_traceback(tmp_path_factory, monkeypatch, capsys):
    """60 mutations (fixed seed) of the shipped scenes: replaced values (NaN, inf, out of range, wrong types,
    bad vectors, odd paths), deleted keys, unknown keys. Each outcome of `lavastruct validate` (in-process)
    is exit 0, or exit 2 with a message and nothing written; never an exception."""
    hyp = pytest.importorskip("hypothesis")
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    import lavastruct.model as M
    from lavastruct.errors import LavastructError
    from lavastruct.scene.loader import scene_from_dict

    # 1 GiB "available": a mutated size that would take minutes to build is refused at once (exit 2)
    monkeypatch.setattr(M, "available_memory", lambda device: (2**30, None))
    weird = st.one_of(st.just(math.nan), st.just(math.inf), st.just(-math.inf), st.just(0.0), st.just(-1.0),
                      st.just(1e300), st.just(1e-300), st.just(""), st.just("../../etc"), st.just("/tmp/x"),
                      st.just("no_such_mesh.stl"), st.just([]), st.just([1.0]), st.just([math.nan, 0.0, 0.0]),
                      st.just([1e6, 1e6, 1e6]), st.just({}), st.just(True), st.just(2**40), st.integers(-5, 50),
                      st.floats(allow_nan=True, allow_infinity=True),
                      st.text(st.characters(blacklist_categories=("Cs",)), max_size=6))

    @st.composite
    def mutated(draw):
        name = draw(st.sampled_from(sorted(RAW)))
        tree = copy.deepcopy(RAW[name])
        for _ in range(draw(st.integers(1, 3))):
            paths = [p for p, _ in _paths(tree) if p]
            if not paths:
                break
            path = draw(st.sampled_from(paths))
            what = draw(st.sampled_from(["replace", "replace", "replace", "delete", "unknown"]))
            if what == "delete":
                _delete(tree, path)
            elif what == "unknown":
                node = tree
                for k in path[:-1]:
                    node = node[k]
                if isinstance(node, dict):
                    node["no_such_key"] = draw(weird)
            else:
                _set(tree, path, draw(weird))
        return name, tree

    outcomes = {0: 0, 2: 0}

    @settings(max_examples=60, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(mutated())
    def check(case):
        name, tree = case
        work = tmp_path_factory.mktemp("m")
        path = work / name
        path.write_text(_toml(tree))
        before = sorted(os.listdir(work))
        if name in FAST:
            cwd = os.getcwd()
            os.chdir(work)
            try:
                rc = main(["validate", str(path), "--json"])
            finally:
                os.chdir(cwd)
            out, err = capsys.readouterr()
            assert rc in (0, 2), (rc, err)
            if rc == 2:
                assert err.startswith("lavastruct: error: ") and "Traceback" not in err
            else:
                json.loads(out)
        else:  # the scene checks and the memory estimate of validate, without building
            try:
                scene = scene_from_dict(tomllib.loads(path.read_text()), source=name, scene_dir=ROOT / "scenarios")
                M.check_memory(scene, "cpu")
                json.dumps(M.estimate_memory(scene), allow_nan=False)
                rc = 0
            except LavastructError:
                rc = 2
        assert sorted(os.listdir(work)) == before, "validate wrote something"
        outcomes[rc] += 1

    t0 = time.perf_counter()
    check()
    wall = time.perf_counter() - t0
    print(f"\nproperty test: {sum(outcomes.values())} mutated scenes, {outcomes[0]} valid, {outcomes[2]} refused "
          f"(exit 2), {wall:.1f} s")
    assert wall < 120
    assert hyp is not None
