"""Continuity equation (Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543, eq. 2.5):

    drho_i/dt = rho_i sum_j m_j / rho_j (v_i - v_j) . grad_i W_ij

Implemented by the fused rates kernel ``fluid_rates`` (lavastruct/sph/fluid.py:make_fluid_rates, the
``dr += rhoi * mj / rhoj * dot(vci - vcj, grad)`` pair term; a boundary neighbour j enters with its
prescribed wall velocity v_wall). The density is advanced with the scheme's predictor-corrector
(lavastruct/sph/fluid.py:advance_density, called by predictor and the correctors).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("continuity", "Monaghan 1992, Annu. Rev. Astron. Astrophys. 30:543, eq. 2.5",
                ("x", "v", "rho", "mass"), ("drho",), ("fluid_rates",))
