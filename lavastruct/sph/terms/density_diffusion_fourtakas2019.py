"""Density diffusion less its hydrostatic part (Fourtakas et al. 2019, Comput. Fluids 190:346, eq. 14):

    drho_i/dt += 2 delta h c0 sum_j (rho_j - rho_i - rho^H_ji) (x_j - x_i) . grad_i W_ij / r_ij^2  m_j / rho_j,
    rho^H_ji = rho0 g . (x_j - x_i) / c0^2

over fluid pairs only, so a column at rest is not diffused away from its hydrostatic density
gradient. Implemented by the fused rates kernel ``fluid_rates`` (lavastruct/sph/fluid.py:make_fluid_rates
with diffusion = DIFFUSION_FOURTAKAS; P.g_hydro holds g). Optional (``effects_disable``).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("density_diffusion.fourtakas2019", "Fourtakas et al. 2019, Comput. Fluids 190:346, eq. 14",
                ("x", "rho", "mass"), ("drho",), ("fluid_rates",), optional=True,
                active=lambda sc: sc.solver.density_diffusion == "fourtakas2019" and sc.solver.delta > 0)
