"""Gravity, a uniform body acceleration g (scene ``gravity``, m/s^2):

    a_i += g

Implemented by the fused rates kernel ``fluid_rates`` (lavastruct/sph/fluid.py:make_fluid_rates,
``acc += P.gravity``); active when g is not zero.
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("gravity", "body acceleration", (), ("a",), ("fluid_rates",),
                active=lambda sc: any(abs(g) > 0 for g in sc.gravity))
