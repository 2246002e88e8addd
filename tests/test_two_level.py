"""The two-level preconditioner of the viscous solves (solver.linear.preconditioner = "two_level",
solve/coarse.py): its coarse inverse is the inverse of P^T A P for the operator the solver applies, the
operator it derives for the predictor is that solve's (every term of A but the mass is proportional to
theta dt), solves with it reach the tolerance the Jacobi ones reach (the same answer to within the tolerance)
in fewer iterations, on both Krylov paths (BiCGSTAB with implicit walls, CG with lagged ones), and a run
resumed from a checkpoint equals the uninterrupted one bit for bit; where A is close to its mass (little
viscosity) it costs no iterations."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation
from lavastruct.sph.kernels import FLUID

ROOT = Path(__file__).resolve().parents[1]
CRUCIBLE = ROOT / "scenarios" / "crucible_incline.toml"
DAM = ROOT / "scenarios" / "dam_break_viscous.toml"
DEVICE = "cpu"
#: the crucible with the lava at the viscosity cap (issue 12's case), coarse enough for the CPU (1,288 fluid rows)
CAP = ["fluid.0.temperature=1100", "solver.dp=0.02"]
TWO = ['solver.linear.preconditioner="two_level"']
JACOBI = ['solver.linear.preconditioner="jacobi"']  # explicit: the crucible's scene asks for two_level


def _sim(path, overrides):
    return Simulation(load_scene(path, overrides=list(overrides)), DEVICE)


def _linear(sim):
    return sim.solvers["semi_implicit"].linear


def _advance(sim, steps, chunk=10):
    done = 0
    while done < steps:
        sim.advance(min(chunk, steps - done))
        done += min(chunk, steps - done)


def _force_cuda_layout(sim):
    """What CUDA runs differently, on the CPU (as tests/test_neighbour_list.py test_cuda_layout_of_the_rows): the
    ELL slot stride N, the wet wall rows numbered by an atomic count, the fused BiCGSTAB, the products' sums over
    blocks, and the coarse product in chunks of 32 columns a thread (atomic adds of the chunks)."""
    solver = sim.solvers["semi_implicit"]
    nb, lin = solver.nb, solver.linear
    nb.row_stride, nb.slot_stride = 1, sim.model.n
    lin.ss, lin.ss_b = sim.model.n, sim.model.n_boundary
    lin.compact_wet, lin.fused, lin.blocks = False, True, True
    cz = lin.coarse
    cz.chunk = 32
    cz.parts = -(-cz.nc_max // cz.chunk)


def _refreshed(layout):
    """The crucible at the cap after its first chunk (10 steps: one refresh), in the CPU's or CUDA's layout."""
    sim = _sim(CRUCIBLE, CAP + TWO)
    if layout == "cuda":
        _force_cuda_layout(sim)
    _advance(sim, 10)
    lin = _linear(sim)
    assert lin.coarse.refreshes == 1
    return sim, lin, lin.coarse


@pytest.mark.parametrize("layout", ["cpu", "cuda"])
def test_coarse_inverse_inverts_the_galerkin_operator_of_the_solvers_product(layout):
    """After a refresh, the stored coarse inverse applied to P^T A P e gives back e for random coarse vectors e,
    A the product the solver itself applies (ViscousSolver._apply on the rows of the latest solve, theta = 1,
    the wall mirror included); the predictor's inverse (derived, not assembled) does the same for the rows a
    theta = 1/2 solve of the same stage assembles; D_c of that solve is the aggregates' sums of 1 / dinv. The
    comparison is in float32 (the inverse is stored in float32): 1e-4 of |e| is ~100 float32 roundings of the
    inverse's entries summed over a row of up to a few hundred terms. In CUDA's layout
    (forced on the CPU) the aggregates are the same and the run's iterations within one a solve of the CPU's."""
    sim, lin, cz = _refreshed(layout)
    assert cz.theta == 1.0
    nc, nf = cz.n_coarse, sim.model.n_fluid
    agg = cz.agg.numpy()
    assert nc > 20 and agg[:nf].max() == nc - 1 and np.all(agg[nf:] == -1)
    assert np.array_equal(np.unique(agg[agg >= 0]), np.arange(nc))  # every aggregate holds a row
    ainv = cz.ainv[1.0].numpy()[:nc, :nc].T.astype(np.float64)  # stored transposed
    rng = np.random.default_rng(3)
    st, w = sim.state, sim.work

    def check(inverse, theta):
        for _ in range(3):
            e = rng.standard_normal((nc, 3))
            u = np.zeros((sim.model.n, 3), np.float32)
            u[agg >= 0] = e[agg[agg >= 0]]
            ua = wp.array(u, dtype=wp.vec3, device=DEVICE)
            y = wp.zeros_like(ua)
            lin._apply(None, st.x, st.rho, w.mu, w.dt, theta, ua, ua, y)
            lin.acc.zero_()
            yn = y.numpy().astype(np.float64)
            g = np.zeros((nc, 3))
            np.add.at(g, agg[agg >= 0], yn[agg >= 0])
            assert np.abs(inverse @ g - e).max() < 1e-4 * np.abs(e).max()

    check(ainv, 1.0)
    # the predictor's: assemble theta = 1/2 rows at the corrector's stage (the refresh's), then the same check
    sol = sim.solvers["semi_implicit"]
    lin.solve(sol.nb, w.xh, w.rhoh, w.mu, w.vh, st.active, w.dt, 0.5, st.v, wp.clone(st.v))
    check(cz.ainv[0.5].numpy()[:nc, :nc].T.astype(np.float64), 0.5)
    dinv = lin.dinv.numpy().astype(np.float64)
    dc = np.zeros(nc)
    np.add.at(dc, agg[agg >= 0], 1.0 / dinv[agg >= 0])
    np.testing.assert_allclose(cz.dc.numpy()[:nc, 0], dc, rtol=1e-5)  # float32 sums of ~20 terms
    if layout == "cuda":
        ref = _sim(CRUCIBLE, CAP + TWO)
        _advance(ref, 10)
        assert np.array_equal(_linear(ref).coarse.agg.numpy(), agg)
        lin.read_history()  # from here, the same solves in both (the theta = 1/2 one above was this run's only)
        _linear(ref).read_history()
        for s_ in (sim, ref):
            _advance(s_, 20)
        h, hr = lin.read_history(), _linear(ref).read_history()
        assert h.shape == hr.shape and np.abs(h[:, 0] - hr[:, 0]).max() <= 1
        assert lin.stats.numpy()[3] == 0


def test_the_assembly_is_linear_in_theta_dt():
    """The refresh derives the predictor's coarse operator from the corrector's, A(theta) = M + theta dt (...):
    the stored rows (fluid, wall, wall mirror) of assemble_viscous at theta = 1/2 are half those at theta = 1,
    exactly (one float32 product by theta dt; halving is exact), the mirror rows are independent of theta."""
    sim = _sim(CRUCIBLE, CAP + TWO)
    _advance(sim, 3)
    lin = _linear(sim)
    st, w = sim.state, sim.work
    nb = sim.solvers["semi_implicit"].nb
    out = {}
    for th in (0.5, 1.0):
        lin.solve(nb, w.xh, w.rhoh, w.mu, w.vh, st.active, w.dt, th, st.v, wp.clone(st.v))
        out[th] = {k: getattr(lin, k).numpy().copy() for k in ("vals", "wvals", "wall_diag", "bvals", "count")}
    assert np.array_equal(out[0.5]["count"], out[1.0]["count"])
    for k in ("vals", "wvals", "wall_diag"):
        assert np.abs(out[1.0][k]).max() > 0
        assert np.array_equal(2.0 * out[0.5][k], out[1.0][k]), k
    assert np.array_equal(out[0.5]["bvals"], out[1.0]["bvals"])


#: most two-level iterations against Jacobi's: implicit walls (BiCGSTAB) measured 0.55 here, lagged walls (CG, an
#: easier system: 4.3 Jacobi iterations a solve) 0.79
BOUND = {"implicit": 0.75, "lagged": 0.9}


@pytest.mark.parametrize("walls", ["implicit", "lagged"])
def test_two_level_reaches_the_jacobi_answer_in_fewer_iterations(walls):
    """The crucible at the cap, 40 steps after the same 10 (BiCGSTAB with the implicit wall mirror; CG with the
    walls lagged): the same tolerance (|r|/|b| <= 1.19e-7 per component) reached by both preconditioners, so
    the velocities agree to what that tolerance leaves (measured 5e-7 and 1.9e-6 of the largest speed; bound
    1e-5, the difference the tolerance study measured between 1.19e-7 and 1e-5 after 20 steps being 6e-6),
    positions to 1e-5 dp = 2e-7 m (two float32 ulps of a coordinate near 1 m: measured 0 and 1 ulp); and the
    two-level solves take at most BOUND of Jacobi's iterations (BiCGSTAB measured 0.64 at this
    resolution, 0.52 at dp 0.016, at dp 0.008 0.54 with the CPU's 239 aggregates and 0.33 with CUDA's 1,443:
    the coarse space removes the smooth error Jacobi
    leaves, whose share grows with dt nu / h^2; a broken coarse correction costs iterations or diverges)."""
    extra = [] if walls == "implicit" else ["solver.linear.implicit_walls=false"]
    runs = {}
    for name, ov in (("jacobi", JACOBI), ("two_level", TWO)):
        sim = _sim(CRUCIBLE, CAP + extra + ov)
        _advance(sim, 10)
        lin = _linear(sim)
        lin.read_history()
        its = []
        for _ in range(4):  # chunks of 10 steps: 20 solves, within the history's ring
            _advance(sim, 10)
            its.append(lin.read_history()[:, 0])
        its = np.concatenate(its)
        assert lin.stats.numpy()[3] == 0, f"{name}: a solve did not converge"
        assert its.size == 80
        # predictor (theta = 1/2) and corrector solves alternate
        runs[name] = dict(its=np.array([its[0::2].mean(), its[1::2].mean()]),
                          v=sim.in_build_order(sim.state.v.numpy()),
                          x=sim.in_build_order(sim.state.x.numpy()), method=lin.method,
                          refreshes=0 if lin.coarse is None else lin.coarse.refreshes)
    assert runs["jacobi"]["method"] == ("bicgstab" if walls == "implicit" else "cg")
    assert runs["two_level"]["refreshes"] == 1  # after the first chunk; the next is due coarse_every steps later
    nf = load_scene(CRUCIBLE, overrides=CAP).solver.dp
    vj, vt = runs["jacobi"]["v"], runs["two_level"]["v"]
    vmax = np.abs(vj).max()
    assert vmax > 0
    assert np.abs(vt - vj).max() < 1e-5 * vmax
    assert np.abs(runs["two_level"]["x"] - runs["jacobi"]["x"]).max() < 1e-5 * nf
    assert np.all(runs["two_level"]["its"] <= BOUND[walls] * runs["jacobi"]["its"]), \
        (runs["jacobi"]["its"], runs["two_level"]["its"])


@pytest.mark.parametrize("layout", ["cpu", "cuda"])
def test_rows_that_stop_being_unknowns_between_refreshes_are_left_alone(layout):
    """Fluid rows that leave the domain are deactivated (sph/fluid.py) and keep the aggregate of the last refresh
    until the next one. With every row of five aggregates and every seventh row elsewhere switched off after a
    refresh, a corrector solve with the two-level preconditioner prolongs nothing onto those rows (its last
    preconditioned vectors are zero there), leaves their velocities exactly as they were (the coarse
    restriction, D_c and the prolongation skip them; an empty aggregate only adds zeros), meets
    the tolerance, and reaches the answer of the Jacobi solve of the same system to within what the tolerance
    leaves (1e-5 of the largest speed, as test_two_level_reaches_the_jacobi_answer_in_fewer_iterations) in no
    more iterations. In CUDA's layout (forced on the CPU) the restriction runs inside the fused BiCGSTAB's
    vector kernels (sph/two_level.py bicg_p_restrict, bicg_s_restrict)."""
    sim, lin, cz = _refreshed(layout)
    agg = cz.agg.numpy()
    rows = np.arange(agg.size)
    off = np.isin(agg, np.arange(5)) | ((rows % 7 == 0) & (agg >= 0))
    assert off.sum() > 100 and (agg[~off] >= 0).sum() > 500
    st, w = sim.state, sim.work
    act = st.active.numpy().copy()
    act[off] = 0
    active = wp.array(act, dtype=wp.int32, device=DEVICE)
    sol = sim.solvers["semi_implicit"]
    guess = st.v.numpy().copy()
    guess[off] = 7.0  # a value no solve would write
    out = {}
    for name in ("two_level", "jacobi"):
        lin.coarse = cz if name == "two_level" else None
        u = wp.array(guess, dtype=wp.vec3, device=DEVICE)
        lin.read_history()
        lin.solve(sol.nb, w.xh, w.rhoh, w.mu, w.vh, active, w.dt, 1.0, st.v, u)
        hist = lin.read_history()
        out[name] = (u.numpy(), int(hist[-1, 0]))
        if name == "two_level":  # the last preconditioned vectors: nothing prolonged onto the rows switched off
            assert lin.method == "bicgstab"
            assert np.all(lin.phat.numpy()[off] == 0.0) and np.all(lin.shat.numpy()[off] == 0.0)
    lin.coarse = cz
    assert lin.stats.numpy()[3] == 0, "a solve did not converge"
    (ut, it_t), (uj, it_j) = out["two_level"], out["jacobi"]
    assert np.all(ut[off] == 7.0) and np.all(uj[off] == 7.0)
    fluid = (agg >= 0) & ~off
    vmax = np.abs(uj[fluid]).max()
    assert vmax > 0
    assert np.abs(ut[fluid] - uj[fluid]).max() < 1e-5 * vmax
    assert it_t <= it_j, (it_t, it_j)


def test_a_lagged_refresh_installs_the_inverse_of_its_own_assembly_steps_later():
    """solver.linear.coarse_lag (CUDA's auto: 400 steps; the host inverts in a worker thread meanwhile). The
    run's first refresh (step 10) is installed at once, lag or not. The second, begun at step 30 (coarse_every
    20) with a lag of 20 steps, leaves the first's inverse live until the chunk end of step 50, which installs
    what a refresh without lag installs at step 30, bit for bit: the same aggregates (compared in build order,
    the fluid re-sorted every 10 steps between assembly and install, which permutes agg_next with the rows) and
    the same inverses (one float64 inversion of the same matrix: the two runs are the same run to step 30).
    Steps 31-50 take exactly the iterations of a run that keeps the first inverse (coarse_every 1000)."""
    resort = ["solver.resort_every=10", "solver.linear.coarse_every=20"]
    now = _sim(CRUCIBLE, CAP + TWO + resort + ["solver.linear.coarse_lag=0"])
    lagged = _sim(CRUCIBLE, CAP + TWO + resort + ["solver.linear.coarse_lag=20"])
    kept = _sim(CRUCIBLE, CAP + TWO + ["solver.resort_every=10", "solver.linear.coarse_every=1000"])
    for sim in (now, lagged, kept):
        _advance(sim, 10)
        assert _linear(sim).coarse.refreshes == 1  # the first at once
    _advance(now, 20)
    _advance(lagged, 20)
    _advance(kept, 20)
    cz = _linear(lagged).coarse
    assert cz.lag == 20 and cz.refreshes == 1 and cz._pending is not None and cz.refreshed_at == 30
    its = {}
    for name, sim in (("lagged", lagged), ("kept", kept)):
        _linear(sim).read_history()
        _advance(sim, 10)
        its[name] = _linear(sim).read_history()[:, 0]
    assert cz.refreshes == 1
    assert np.array_equal(its["lagged"], its["kept"]), its
    _advance(lagged, 10)
    _advance(kept, 10)
    assert cz.refreshes == 2 and cz._pending.step == 50 and lagged.stepper.reorder.sorts >= 4  # the next begun
    ref = _linear(now).coarse
    assert ref.refreshes == 2 and ref.refreshed_at == 30
    assert cz.n_coarse == ref.n_coarse > 20
    assert np.array_equal(lagged.in_build_order(cz.agg.numpy()), now.in_build_order(ref.agg.numpy()))
    for th in (0.5, 1.0):
        assert np.array_equal(cz.ainv[th].numpy(), ref.ainv[th].numpy())


def test_a_failed_refresh_in_flight_is_checkpointed_and_holds_off_the_next(monkeypatch, caplog):
    """A refresh whose inversion fails (a singular coarse operator) installs nothing and keeps the live inverse;
    until its install step it holds off the next refresh. A checkpoint taken while it is in flight keeps it (its
    step, size 0 = failed, no arrays), so a resumed run begins the next refresh at the step the uninterrupted
    run does (a review found a resumed run began it 10 steps earlier)."""
    import lavastruct.solve.coarse as C

    sim = _sim(CRUCIBLE, CAP + TWO + ["solver.linear.coarse_every=20", "solver.linear.coarse_lag=35"])
    _advance(sim, 10)
    cz = _linear(sim).coarse
    assert cz.refreshes == 1
    live = cz.ainv[1.0].numpy().copy()
    monkeypatch.setattr(C, "invert_coarse", lambda *a: (None, "forced for the test", 0.0))
    _advance(sim, 20)
    assert cz._pending.step == 30
    arrays = cz.checkpoint_arrays()
    c = arrays["coarse_counters"]
    assert c[5] == 30 and c[6] == 0 and "coarse_next_agg" not in arrays
    cz._pending = None
    cz.restore(arrays)
    assert cz._pending is not None and cz._pending.step == 30
    assert not cz.due(60)  # held off until its install at the chunk end of step 70 (30 + 35, rounded up)
    _advance(sim, 40)
    assert cz.refreshes == 1 and cz._pending.step == 70
    assert np.array_equal(cz.ainv[1.0].numpy(), live)
    assert "refresh begun at step 30 installs nothing (its inversion failed before the checkpoint)" in caplog.text


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "lavastruct", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env={**__import__("os").environ, "LAVASTRUCT_CPU_THREADS": "1"})


@pytest.mark.parametrize("lag", [0, 35])
def test_resume_with_the_two_level_preconditioner_is_bit_identical(tmp_path, lag):
    """A viscous dam break with refreshes every 20 steps and re-sorts of the fluid every 10 (which permute the
    aggregates with the rows), stopped and resumed from a checkpoint taken between two refreshes (which holds
    the aggregates, both coarse inverses and the step of the last refresh), writes the uninterrupted run's
    result.h5 bit for bit (CPU: fixed kernel order). With a lag of 35 steps (> coarse_every: after the run's
    first refresh, installed at once, one is always in flight) the checkpoint also holds the refresh in flight,
    installed by the resumed run at the chunk end the uninterrupted run installs it."""
    ov = ["--set", "output.interval=0.01", "--set", "output.checkpoint_every_steps=30", "--set", "solver.dp=0.04",
          "--set", 'solver.linear.preconditioner="two_level"', "--set", "solver.linear.coarse_every=20",
          "--set", "solver.sync_interval=10", "--set", "solver.resort_every=10",
          "--set", f"solver.linear.coarse_lag={lag}"]
    for name, t_end in (("ref", 0.06), ("cut", 0.03)):
        r = _cli("run", DAM, "--out", tmp_path / name, "--no-progress", *ov, "--set", f"solver.t_end={t_end}")
        assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "cut" / "checkpoint.h5", "r") as f:
        c = f["more/coarse_counters"][()]
        assert c[1] >= 1  # a refresh happened before the checkpoint
        assert (c[5] >= 0) == (lag > 0)  # one in flight, with the lag
    r = _cli("run", DAM, "--out", tmp_path / "cut", "--no-progress", "--resume", *ov, "--set", "solver.t_end=0.06")
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "ref" / "result.h5", "r") as a, h5py.File(tmp_path / "cut" / "result.h5", "r") as b:
        assert sorted(a["frames"]) == sorted(b["frames"]) and len(a["frames"]) >= 4
        for k in a["frames"]:
            for q in a["frames"][k]:
                assert np.array_equal(a["frames"][k][q][()], b["frames"][k][q][()], equal_nan=True), (k, q)


def test_two_level_with_the_matrix_free_operator_is_exit_2(tmp_path):
    r = _cli("run", DAM, "--out", tmp_path / "o", "--no-progress", "--set", 'solver.linear.preconditioner="two_level"',
             "--set", 'solver.linear.operator="matrix_free"')
    assert r.returncode == 2, r.stderr
    assert "solver.linear.preconditioner" in r.stderr and "assembled" in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("key,bad", [("preconditioner", '"ilu"'), ("coarse_max", "-1"), ("coarse_every", "-3"),
                                     ("coarse_cell", "0"), ("coarse_lag", "-2")])
def test_bad_preconditioner_keys_are_exit_2(key, bad, tmp_path):
    r = _cli("run", DAM, "--out", tmp_path / "o", "--no-progress", "--set", f"solver.linear.{key}={bad}")
    assert r.returncode == 2, r.stderr
    assert f"solver.linear.{key}" in r.stderr
    assert not (tmp_path / "o").exists()


def test_boundary_rows_have_no_aggregate():
    """Boundary rows get aggregate -1 (they are not unknowns: is_unknown of sph/viscous_implicit.py), every
    unknown fluid row an aggregate (no fluid row is inactive here: the inactive case is the same is_unknown
    test, in coarse_restrict / coarse_prolong / coarse_diag too)."""
    sim = _sim(DAM, ["solver.dp=0.04"] + TWO)
    _advance(sim, 10)
    cz = _linear(sim).coarse
    agg = cz.agg.numpy()
    kind, active = sim.model.kind.numpy(), sim.state.active.numpy()
    unknown = (kind == FLUID) & (active != 0)
    assert np.all(agg[~unknown] == -1) and np.all(agg[unknown] >= 0)


@pytest.mark.parametrize("cell", [0.013, 0.05, 0.4, 10.0])
def test_occupied_cells_number_the_cells_as_unique_rows(cell):
    """solve/coarse.py occupied_cells (one int64 key a cell) numbers the cells of the aggregates exactly as
    np.unique over the rows of cell indices, which the refresh used before: the same count and, point by point,
    the same cell number (so the same aggregates, bit for bit), from one cell (a single point) to thousands."""
    from lavastruct.build.particles import cell_indices
    from lavastruct.solve.coarse import occupied_cells

    rng = np.random.default_rng(7)
    for n in (1, 2, 5000):
        x = (rng.random((n, 3)) * np.array([1.2, 0.6, 0.3])).astype(np.float32)
        x0 = x - x.min(axis=0)
        uniq, inv = np.unique(cell_indices(x0, cell), axis=0, return_inverse=True)
        nc, got = occupied_cells(x0, cell)
        assert nc == uniq.shape[0]
        assert np.array_equal(got, inv.reshape(-1))
