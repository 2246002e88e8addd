"""Dynamic boundary particles (Crespo, Gomez-Gesteira & Dalrymple 2007, CMC 5:173): wall particles
obey the fluid's continuity equation and equation of state, at their prescribed velocity v_wall,

    drho_w/dt = rho_w sum_f m_f / rho_f (v_wall_w - v_f) . grad_w W_wf,   p_w = p(rho_w),  rho_w >= rho0

(fluid neighbours only; walls push, never pull). Implemented by the fused rates kernel ``fluid_rates``
(lavastruct/sph/fluid.py:make_fluid_rates with dynamic_boundary = True) and
lavastruct/sph/fluid.py:advance_density (the clamp at rho0); with ``solver.skip_dry_boundary`` the
kernel ``mark_wet`` (sph/fluid.py), or the fluid pass of the neighbour list (sph/neighbours.py) where the
scene uses it, marks the wall particles that have fluid within the support, and the dry ones skip their
neighbour loop.
"""

from __future__ import annotations

from ...effects import Effect, _mark_wet

EFFECT = Effect("boundary.dynamic_crespo2007", "Crespo, Gomez-Gesteira & Dalrymple 2007, CMC 5:173",
                ("x", "v_wall", "rho"), ("rho", "p"), lambda sc: ("fluid_rates",) + _mark_wet(sc),
                active=lambda sc: sc.solver.boundary_model == "dynamic")
