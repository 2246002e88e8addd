"""Time integration of T with GPUSPH's predictor-corrector (Zago et al. 2018; the source's
scheme, steps 2 and 4, applied to the energy equation): T* = T^n + dT/dt^n dt/2,
T^(n+1) = T^n + dT/dt^(n*) dt. Particles of fixed-temperature solids keep their T."""

from __future__ import annotations

import warp as wp

from ..effects import Effect, FieldSpec

#: Effect ``heat.temperature``: the temperature field and its time integration (the kernels only when a heat
#: transfer term is on; a VFT / Arrhenius scene without one has a constant T). Step hooks: extension.py.
EFFECT = Effect("heat.temperature", "GPUSPH predictor-corrector applied to T (Zago et al. 2018)", ("dTdt",), ("T",),
                lambda sc: ("heat_predict", "heat_correct") if sc.heat.conduction != "none" or sc.heat.cooling != "none"
                else (),
                (FieldSpec("T", "float32", "K", "(N,)", "temperature (fluid and boundary particles)", advanced=True),
                 FieldSpec("T_half", "float32", "K", "(N,)", "temperature at the half step n*"),
                 FieldSpec("dTdt", "float32", "K/s", "(N,)", "temperature rate")),
                runtime="lavastruct.lava.extension:HeatExtension",
                active=lambda sc: (sc.heat.conduction != "none" or sc.heat.cooling != "none"
                                   or sc.material.viscosity.law in ("vft", "arrhenius")))


@wp.kernel
def heat_predict(dt: wp.array(dtype=float), T: wp.array(dtype=float), dTdt: wp.array(dtype=float),
                 T_half: wp.array(dtype=float)):
    i = wp.tid()
    T_half[i] = T[i] + dTdt[i] * (0.5 * dt[0])


@wp.kernel
def heat_correct(dt: wp.array(dtype=float), T: wp.array(dtype=float), dTdt: wp.array(dtype=float),
                 T_out: wp.array(dtype=float)):
    """T_out = T + dT/dt^(n*) dt, state_in -> state_out (every particle; dT/dt = 0 where T is fixed)."""
    i = wp.tid()
    T_out[i] = T[i] + dTdt[i] * dt[0]
