"""Dummy boundary particles (Adami, Hu & Adams 2012, J. Comput. Phys. 231:7057, eqs. 22-28): the
pressure of wall particle w is extrapolated from its fluid neighbours f (Shepard weights W_wf),

    p_w = (sum_f p_f W_wf + g . sum_f rho_f r_wf W_wf) / sum_f W_wf   (eq. 27, wall acceleration 0),
    rho_w = rho0 (p_w / B + 1)^(1/gamma)                             (eq. 28, inverse Tait)

Implemented by the boundary pass ``boundary_state`` (lavastruct/sph/fluid.py:make_boundary_state with
dummy_pressure = True; rule effects.py:boundary_pass), rho_w by lavastruct/sph/kernels.py:tait_density;
the wet mask (``mark_wet`` or the neighbour list) as for dynamic boundaries with ``solver.skip_dry_boundary``.
"""

from __future__ import annotations

from ...effects import Effect, _mark_wet

EFFECT = Effect("boundary.dummy_adami2012", "Adami, Hu & Adams 2012, J. Comput. Phys. 231:7057, eqs. 22-28",
                ("x", "v", "p", "rho", "v_wall"), ("p", "rho", "v"), lambda sc: ("boundary_state",) + _mark_wet(sc),
                active=lambda sc: sc.solver.boundary_model == "dummy")
