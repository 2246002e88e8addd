"""Tait equation of state (Batchelor 1967; Monaghan 1994, J. Comput. Phys. 110:399, eq. 3.1):

    p = B ((rho / rho0)^gamma - 1),   B = rho0 c0^2 / gamma

Implemented by lavastruct/sph/kernels.py:tait_pressure, evaluated wherever a density is advanced
(lavastruct/sph/fluid.py:advance_density, in the kernels ``predictor``, ``corrector_explicit`` and
``corrector_semi_implicit``: the correctors of the scene's scheme(s) are the kernels declared); its
inverse rho(p) is kernels.py:tait_density (dummy boundary particles) and the sound speed
c = c0 (rho/rho0)^((gamma-1)/2) kernels.py:sound_speed (the time-step limit).
"""

from __future__ import annotations

from ...effects import Effect, _schemes


def _correctors(scene) -> tuple[str, ...]:
    """The corrector kernel of each scheme the scene runs (both for "auto")."""
    return tuple({"explicit": "corrector_explicit", "semi_implicit": "corrector_semi_implicit"}[k]
                 for k in _schemes(scene))


EFFECT = Effect("eos.tait", "Batchelor 1967; Monaghan 1994, J. Comput. Phys. 110:399, eq. 3.1",
                ("rho",), ("p",), lambda sc: ("predictor",) + _correctors(sc))
