"""CUDA sums the Krylov reductions of the viscous solves over thread blocks before their float64 atomic adds
(sph/viscous_implicit.py block_accumulate: apply_assembled_blocks, cg_update_xr_blocks, bicg_xr_fused). Forced
on the CPU, where a block is one thread, the block sum of one term is that term and its slot is its row's
(i % 64), so a run must be bit-identical to the CPU's one-add-a-row kernels, on both Krylov paths: BiCGSTAB
(implicit no-slip walls, the crucible at the viscosity cap) and CG (walls lagged one stage). A block kernel that
dropped a row, added a row twice or added another quantity would change the reductions' sums and with them every
iterate (a term of CG's r.z scaled by 1.0001 fails the test). Which of the 64 slots a block adds to changes only
the order of float64 additions, below what the float32 iterates see, and is not what this test checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lavastruct.scene.loader import load_scene
from lavastruct.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
CRUCIBLE = ROOT / "scenarios" / "crucible_incline.toml"
CAP = ["fluid.0.temperature=1100", "solver.dp=0.02"]
STEPS = 10


def _run(overrides, blocks):
    sim = Simulation(load_scene(CRUCIBLE, overrides=CAP + overrides), "cpu")
    lin = sim.solvers["semi_implicit"].linear
    lin.blocks = blocks
    sim.advance(STEPS)
    return lin, {"x": sim.state.x.numpy(), "v": sim.state.v.numpy(), "stats": lin.stats.numpy(),
                 "acc": lin.acc.numpy()}


@pytest.mark.parametrize("case", ["bicgstab", "cg"])
def test_block_sums_forced_on_the_cpu_are_the_row_sums(case):
    overrides = [] if case == "bicgstab" else ["solver.linear.implicit_walls=false"]
    lin, ref = _run(overrides, False)
    assert lin.method == case and not lin.blocks
    lin, got = _run(overrides, True)
    assert lin.blocks
    assert got["stats"][0] == 2 * STEPS and got["stats"][1] > 4 * STEPS  # solves that iterated
    for k in ref:
        assert np.array_equal(ref[k], got[k]), k
