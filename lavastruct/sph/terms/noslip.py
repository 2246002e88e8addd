"""No-slip walls: the velocity a wall particle w shows the viscous term, from its fluid neighbours f
(Shepard average v~ = sum_f v_f W_wf / sum_f W_wf), one of two rules (``solver.noslip``):

  adami2012  (Adami, Hu & Adams 2012, J. Comput. Phys. 231:7057, eq. 23):   v_w = 2 v_wall - v~
  morris1997 (Morris, Fox & Zhu 1997, J. Comput. Phys. 136:214, sec. 3, the velocity mirrored
              through the wall surface):   v_w = v_wall - (d_w / d~) (v~ - v_wall),
              d_w the depth of w below the surface, d~ the mean height of the fluid neighbours above it,
              ratio capped at 4 (lavastruct/sph/kernels.py:mirror_height, mirror_ratio)

Both are implemented by the boundary pass ``boundary_state`` (lavastruct/sph/fluid.py:make_boundary_state,
noslip = NOSLIP_ADAMI / NOSLIP_MORRIS); with implicit walls (effects.py:implicit_walls) the viscous
solve mirrors the wall velocity as a function of the unknowns (sph/viscous_implicit.py:wall_mirror_*).
One module, two closely related variants: ``EFFECTS``.
"""

from __future__ import annotations

from ...effects import Effect

EFFECTS = (
    Effect("noslip.adami2012", "Adami, Hu & Adams 2012, eq. 23", ("x", "v", "v_wall"), ("v",), ("boundary_state",),
           active=lambda sc: sc.solver.noslip == "adami2012"),
    Effect("noslip.morris1997", "Morris, Fox & Zhu 1997, sec. 3 (mirrored wall velocity)",
           ("x", "v", "v_wall"), ("v",), ("boundary_state",),
           active=lambda sc: sc.solver.noslip == "morris1997"),
)
