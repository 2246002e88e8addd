"""Periodic axes (``domain.periodic``): neighbours across a periodic face are found through images of
the query point, r_ij = x_i + s_k - x_j (the hash grid is not periodic), and positions are wrapped
into the domain once per step (one period at most):

    x_d <- x_d + L_d  if x_d < lo_d,   x_d - L_d  if x_d >= hi_d,   L_d = hi_d - lo_d, periodic axes d

Images: lavastruct/sph/neighbours.py:image_shift / periodic_image (every pair kernel's loop); the wrap:
neighbours.py:wrap_periodic in the kernel ``wrap_and_check`` (lavastruct/sph/fluid.py).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("periodic", "minimum-image neighbour search", ("x",), ("x",), ("wrap_and_check",),
                active=lambda sc: bool(sc.domain.periodic))
