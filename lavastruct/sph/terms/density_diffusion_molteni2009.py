"""Density diffusion, delta-SPH (Molteni & Colagrossi 2009, Comput. Phys. Commun. 180:861, eq. 9):

    drho_i/dt += 2 delta h c0 sum_j (rho_j - rho_i) (x_j - x_i) . grad_i W_ij / r_ij^2  m_j / rho_j

over fluid pairs only (delta = ``solver.delta``). Implemented by the fused rates kernel ``fluid_rates``
(lavastruct/sph/fluid.py:make_fluid_rates with diffusion = DIFFUSION_MOLTENI: the term is compiled in
only for scenes that activate it). Optional (``effects_disable``).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("density_diffusion.molteni2009", "Molteni & Colagrossi 2009, Comput. Phys. Commun. 180:861, eq. 9",
                ("x", "rho", "mass"), ("drho",), ("fluid_rates",), optional=True,
                active=lambda sc: sc.solver.density_diffusion == "molteni2009" and sc.solver.delta > 0)
