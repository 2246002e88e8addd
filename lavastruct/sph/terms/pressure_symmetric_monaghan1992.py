"""Symmetric pressure gradient (Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543, eq. 3.3):

    a_i = - sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad_i W_ij

antisymmetric in i, j, so the pair forces conserve momentum. Implemented by the fused rates kernel
``fluid_rates`` (lavastruct/sph/fluid.py:make_fluid_rates, the ``acc -= mj * (pterm_i + p[j] /
(rhoj * rhoj)) * grad`` term); the same pair force is lavastruct/sph/kernels.py:pressure_pair_force
(used for the loads on rigid bodies, coupling/kernels.py).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("pressure.symmetric", "Monaghan 1992, eq. 3.3", ("x", "rho", "p", "mass"), ("a",), ("fluid_rates",))
