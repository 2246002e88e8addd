"""Several threads a row in the assembled products (solver.linear.row_lanes; CUDA's default,
sph/viscous_implicit.py apply_assembled_lanes and wall_mirror_apply_lanes), run on the CPU with Warp's CPU
blocks (wp.config.enable_cpu_blocks: a block's lanes are real, so the block sum wp.tile_sum adds lanes' partial
sums as on a GPU). The products are the one-thread products in another order of float32 addition: every entry
must agree with the one-thread kernel's to within the float32 bound of reordering a sum of n terms,
n eps32 sum |terms| (Higham 2002, "Accuracy and Stability of Numerical Algorithms", 2nd ed., eq. 4.4), and the
reductions the product accumulates must be the float64 dot products of the vectors it wrote. A run in CUDA's
layout with lanes converges every solve and stays within the solver's tolerance of the CPU's run."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import warp as wp

from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation
from lavastruct.sph import viscous_implicit as K

ROOT = Path(__file__).resolve().parents[1]
CRUCIBLE = ROOT / "scenarios" / "crucible_incline.toml"
#: the crucible with the lava at the viscosity cap (issue 12's case) at 1,288 fluid rows
EPS32 = float(np.finfo(np.float32).eps)


def _sim(overrides=()):
    return Simulation(load_scene(CRUCIBLE, overrides=["fluid.0.temperature=1100", "solver.dp=0.02", *overrides]),
                      "cpu")


def _product(lin, lanes, u, w):
    """y = A u and the mirror s_b(u) with ``lanes`` threads a row; the w . y and y . y slot sums."""
    n = lin.model.n
    lin.lanes = lanes
    y = wp.zeros(n, dtype=wp.vec3, device="cpu")
    acc = wp.zeros((K.N_Q, K.N_SLOTS), dtype=wp.vec3d, device="cpu")
    lin.sb.zero_()
    with mock.patch.object(wp.config, "enable_cpu_blocks", lanes > 1):
        lin._apply(None, None, None, None, None, None, u, w, y, acc)
    return y.numpy().astype(np.float64), lin.sb.numpy().astype(np.float64), acc.numpy().sum(axis=1)


def _rows(cols, vals, count, width, rows):
    """(row, column, value) of the first count[r] entries of the row-contiguous ELL rows ``rows``."""
    r = np.repeat(rows, count[rows])
    e = np.concatenate([np.arange(c) for c in count[rows]]) if rows.size else np.zeros(0, int)
    k = r * width + e
    return r, cols[k], vals[k].astype(np.float64)


@pytest.mark.parametrize("lanes", [2, 4, 32])
def test_lanes_products_are_the_one_thread_products_reordered(lanes):
    """The crucible at the cap (implicit no-slip walls: BiCGSTAB, fluid rows with wall entries, mirror rows) after 3
    steps: the rows of its last assembly applied to random u with ``lanes`` threads a row against one thread a
    row (lanes = 32 leaves most lanes of a row idle: about 70 entries). Bounds per entry and component:
    fine row i, n_i = count_i + wcount_i + 2 terms, |dy| <= 2 n_i eps32 m_i (|u_i| (1 + d_i) + sum |a_e| (|u_i| +
    |u_j|) + sum |c_e| |s_b|), the factor 2 for the two sums compared (each within n eps of the exact one);
    mirror row b, |d s_b| <= 2 n_b eps32 sum |w_bf| |u_f|. The slot sums: float64 sums of float64 products of
    float32 numbers, within 1e-12 of sum |w y| of numpy's float64 dot."""
    sim = _sim()
    sim.advance(3)
    lin = sim.solvers["semi_implicit"].linear
    assert lin.method == "bicgstab" and lin.ss == 1 and lin.ss_b == 1 and lin.lanes == 1
    m = sim.model
    rng = np.random.default_rng(3)
    u_np = rng.normal(size=(m.n, 3)).astype(np.float32)
    w_np = rng.normal(size=(m.n, 3)).astype(np.float32)
    u = wp.array(u_np, dtype=wp.vec3, device="cpu")
    w = wp.array(w_np, dtype=wp.vec3, device="cpu")
    y1, sb1, acc1 = _product(lin, 1, u, w)
    yl, sbl, accl = _product(lin, lanes, u, w)
    lin.lanes = 1
    kind, active = m.kind.numpy(), lin.active.numpy()
    nf = m.n_fluid
    fluid = np.flatnonzero((kind[:nf] == 0) & (active[:nf] != 0))
    count, wcount = lin.count.numpy(), lin.wcount.numpy()
    assert fluid.size > 1000 and count[fluid].mean() > 40 and wcount[fluid].max() > 0
    ua = np.abs(u_np.astype(np.float64))
    # the mirror rows: s_b = sum_f w_bf u_f
    n_wet = int(lin.n_wet.numpy()[0])
    assert n_wet > 100
    wet = lin.wet_rows.numpy()[:n_wet]
    bcount = lin.bcount.numpy()
    r, j, c = _rows(lin.bcols.numpy(), lin.bvals.numpy(), bcount, lin.k_b, np.arange(n_wet))
    bound_b = np.zeros((n_wet, 3))
    np.add.at(bound_b, r, np.abs(c)[:, None] * ua[j])
    bound_b *= 2 * (bcount[:n_wet, None] + 1) * EPS32
    assert np.all(np.abs(sbl[wet] - sb1[wet]) <= bound_b), "mirror rows"
    assert np.abs(sbl[wet] - sb1[wet]).max() > 0 or lanes == 1  # a reordered sum, not the same code path
    # the fluid rows
    r, j, c = _rows(lin.cols.numpy(), lin.vals.numpy(), count, lin.k_max, fluid)
    bound = np.zeros((m.n, 3))
    np.add.at(bound, r, np.abs(c)[:, None] * (ua[r] + ua[j]))
    r, j, c = _rows(lin.wcols.numpy(), lin.wvals.numpy(), wcount, lin.k_wall, fluid)
    np.add.at(bound, r, np.abs(c)[:, None] * np.abs(sb1[j]))
    wd, mass = lin.wall_diag.numpy().astype(np.float64), m.mass.numpy().astype(np.float64)
    bound += ua * (1.0 + np.abs(wd))[:, None]
    bound *= mass[:, None] * 2 * (count + wcount + 2)[:, None] * EPS32
    assert np.all(np.abs(yl[fluid] - y1[fluid]) <= bound[fluid]), "fluid rows"
    assert np.all(yl[nf:] == 0.0) and np.all(y1[nf:] == 0.0)
    # the reductions of the product: w . y and y . y of what it wrote
    w64 = w_np.astype(np.float64)
    for q, (a, b) in ((K.Q_PAP, (w64, yl)), (K.Q_YY, (yl, yl))):
        ref = np.sum(a * b, axis=0)
        assert np.all(np.abs(accl[q] - ref) <= 1e-12 * np.sum(np.abs(a * b), axis=0)), q


def test_a_run_with_lanes_in_cudas_layout_converges_to_the_same_flow():
    """The crucible at the cap run 10 steps as CUDA runs it (4 lanes a row, rows slot-contiguous, wet wall rows
    numbered by an atomic count, the fused BiCGSTAB) against the CPU's one-thread run: every solve reaches the
    tolerance (float32 epsilon relative residual), and the velocities differ by less than 1e-5 of the largest
    speed. The two runs solve the same systems up to float32 reordering, so they differ by the solves'
    error, |du|/|u| <= kappa * tol with tol = 1.19e-7: 1e-5 allows a condition number of ~80 for the
    preconditioned system (measured: 2.7e-7, the runs agree to float32 rounding); a lane's entries dropped
    (1/4 of a row) would change the operator itself, the velocities by far more."""
    ref = _sim()
    ref.advance(10)
    sim = _sim()
    lin = sim.solvers["semi_implicit"].linear
    lin.lanes, lin.compact_wet, lin.fused = 4, False, True
    with mock.patch.object(wp.config, "enable_cpu_blocks", True):
        sim.advance(10)
    for s in (ref, sim):
        stats = s.solvers["semi_implicit"].linear.stats.numpy()
        assert stats[0] == 20 and stats[3] == 0, stats
    v, v_ref = sim.state.v.numpy(), ref.state.v.numpy()
    scale = np.abs(v_ref).max()
    assert scale > 1e-4  # the lava has begun to move (0.65 mm/s after 10 steps)
    assert np.abs(v - v_ref).max() <= 1e-5 * scale
