"""Laminar viscosity of Morris, Fox & Zhu (1997, J. Comput. Phys. 136:214, eq. 8):

    a_i = - sum_j K_ij (v_i - v_j),   K_ij = -2 mu_ij m_j F_ij r_ij^2 / (rho_i rho_j (r_ij^2 + eta^2))

(grad_i W_ij = F_ij r_ij, F < 0; mu_ij the arithmetic or harmonic mean of mu_i, mu_j times the lattice
renormalisation). The pair coefficient is lavastruct/sph/kernels.py:morris_coefficient with
kernels.py:pair_viscosity; the explicit term is in the fused rates kernel ``fluid_rates``
(lavastruct/sph/fluid.py:make_fluid_rates with viscosity = True, explicit scheme); the semi-implicit
scheme solves the same operator implicitly (effect ``viscosity.implicit_zago2018``). Optional
(``effects_disable``; disabling it disables the implicit solve too).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("viscosity.morris1997", "Morris, Fox & Zhu 1997, J. Comput. Phys. 136:214, eq. 8",
                ("x", "v", "rho", "mu", "mass"), ("a",), ("fluid_rates",), optional=True)
