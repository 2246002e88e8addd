"""Float32 vs float64: how far the float32 implicit viscous solve is from the exact (float64)
solution of the same assembled system, for the symmetric (CG) and the implicit-wall
(BiCGSTAB) variants, at a lava viscosity where the explicit scheme is hopeless."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from conftest import DEVICE, channel
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation


def ell_row(cols, vals, r, width, c, ss):
    """Entries (columns, values) 0..c-1 of ELL row r of ``width`` slots in the solver's layout (slot stride
    ss: 1 = row-contiguous, the CPU's; the row count = interleaved, CUDA's; sph/viscous_implicit.py
    ell_row_stride)."""
    k = r * (width if ss == 1 else 1) + np.arange(c) * ss
    return cols[k], vals[k]


def assembled_system(solver):
    """The last solve's matrix and right-hand side over the fluid unknowns, in float64."""
    lin = solver.linear
    m = solver.model
    nf = m.n_fluid
    mass = m.mass.numpy().astype(np.float64)
    cols, vals, count = lin.cols.numpy(), lin.vals.numpy().astype(np.float64), lin.count.numpy()
    wcols, wvals, wcount = lin.wcols.numpy(), lin.wvals.numpy().astype(np.float64), lin.wcount.numpy()
    bcols, bvals, bcount = lin.bcols.numpy(), lin.bvals.numpy().astype(np.float64), lin.bcount.numpy()
    wd = lin.wall_diag.numpy().astype(np.float64)
    # the mirror row of wall particle b is row t of its place in wet_rows (viscous_implicit.wall_mirror_assemble)
    wet = lin.wet_rows.numpy()[: lin.n_wet.numpy()[0]]
    mirror_row = {int(b): t for t, b in enumerate(wet)}
    rows, cc, data = [], [], []
    for i in range(nf):
        k = count[i]
        c, v = ell_row(cols, vals, i, lin.k_max, k, lin.ss)
        rows += [i] * (k + 1)
        cc += [i] + list(c)
        data += [mass[i] * (1.0 + wd[i] + v.sum())] + list(-mass[i] * v)
        if lin.implicit_walls:
            wc, wv = ell_row(wcols, wvals, i, lin.k_wall, wcount[i], lin.ss)
            for b, cib in zip(wc, wv):
                t = mirror_row[int(b)]
                n = bcount[t]
                fc, fw = ell_row(bcols, bvals, t, lin.k_b, n, lin.ss_b)
                rows += [i] * n
                cc += list(fc)
                data += list(mass[i] * cib * fw)
    A = sp.csr_matrix((data, (rows, cc)), shape=(nf, nf))
    b = mass[:nf, None] * (solver.rhs.numpy()[:nf].astype(np.float64) + lin.wall_rhs.numpy()[:nf])
    return A, b


@pytest.mark.parametrize("implicit_walls,interleaved", [(False, False), (True, False), (True, True)],
                         ids=["cg", "bicgstab", "bicgstab_cuda_layout"])
def test_float32_solve_against_float64(implicit_walls, interleaved):
    L, nu, F = 0.1, 46.45, 8.0  # the source's low viscosity cap in a 10 cm channel
    d = channel(L / 12, L, nu, F, solver={"scheme": "semi_implicit", "c0": 3.0, "dt_max": 1.0,
                                          "linear": {"implicit_walls": implicit_walls}})
    sim = Simulation(scene_from_dict(d), DEVICE)
    if interleaved:  # CUDA's ELL layout (slot stride N), forced on the CPU: the system read back must be the same
        sim.solvers["semi_implicit"].linear.ss = sim.model.n
        sim.solvers["semi_implicit"].linear.ss_b = sim.model.n_boundary
    sim.advance(3)
    solver = sim.solvers["semi_implicit"]
    assert solver.linear.method == ("bicgstab" if implicit_walls else "cg")
    A, b = assembled_system(solver)
    x32 = solver.v_new.numpy()[: sim.model.n_fluid].astype(np.float64)
    x64 = np.column_stack([spla.spsolve(A.tocsc(), b[:, c]) for c in range(3)])
    comp = 0  # the driven component
    true_res = np.linalg.norm(b[:, comp] - A @ x32[:, comp]) / np.linalg.norm(b[:, comp])
    sol_err = np.linalg.norm(x32[:, comp] - x64[:, comp]) / np.linalg.norm(x64[:, comp])
    dt = sim.dt()
    print(f"{solver.linear.method}: dt = {dt:.3g} s = {dt / sim.work.dt_log.numpy()[3]:.0f}x the viscous limit; "
          f"float32 CG residual {solver.linear.read_stats()['last_residual']:.2e}, "
          f"true float64 residual {true_res:.2e}, solution error vs float64 {sol_err:.2e}")
    # the solver stops at float32 machine epsilon (1.2e-7) in its own (float32) residual; the true
    # residual sits a few times above it from float32 rounding of A x, and the solution error is
    # at the float32 level (1e-7): both stay far below a per-step velocity change
    assert true_res < 1e-5
    assert sol_err < 1e-5
