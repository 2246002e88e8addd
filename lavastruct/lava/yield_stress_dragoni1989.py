"""Temperature-dependent yield strength of lava after Dragoni (1989, "A dynamical model of lava
flows cooling by radiation", Bull. Volcanol. 51:88-95), the form commonly used for cooling
Bingham lava flows:

    tau_y(T) = b (exp(c (T_L - T)) - 1)   for T < T_L,     tau_y(T) = 0   for T >= T_L

b [Pa], c [1/K], T_L [K] the liquidus: no yield strength above the liquidus, growing
exponentially with undercooling below it; continuous at T_L (tau_y -> b c (T_L - T) -> 0).
Typical basalt values b = 0.01 Pa, c = 0.08 1/K (the scene defaults). Neither the equation number
in the paper nor these constants were checked against a copy of it (none was at hand): the
formula above is what is implemented and tested.

Numerics (float32): exp(x) - 1 is evaluated as Kahan's expm1, (u - 1) x / log(u) with
u = exp(x), accurate to a few ulp also for small x = c (T_L - T) (plain exp(x) - 1 loses
~1e-7 / x relative near the liquidus). The exponent is bounded at EXP_BOUND = 60 (tau_y <= b e^60,
1.1e24 Pa at b = 0.01 Pa: float32 never overflows, and the Papanastasiou term tau_y m is
capped by mu_cap anyway); with c = 0.08 1/K the bound acts 750 K below the liquidus.

Composed with ``yield_papanastasiou1987.rheology_papanastasiou1987``: per particle from the
temperature field when heat is simulated; once on the host (``dragoni1989_yield_stress_host``) at
the fluid's initial temperature in an isothermal scene, which then allocates no temperature.
"""

from __future__ import annotations

import math

import warp as wp

from ..effects import Effect, lava_effects

#: Effect ``rheology.yield_dragoni1989``: no kernel of its own (a term of rheology_papanastasiou1987).
EFFECT = Effect("rheology.yield_dragoni1989",
                "Dragoni 1989, Bull. Volcanol. 51:88 (yield stress b (exp(c (T_L - T)) - 1), "
                "evaluated inside rheology_papanastasiou1987: per particle from T where heat.temperature is active, "
                "else once on the host at the initial temperature)",
                lambda sc: ("T",) if "heat.temperature" in lava_effects(sc) else (), ("mu",), (),
                active=lambda sc: (sc.material.viscosity.yield_law != "none"
                                   and sc.material.viscosity.yield_stress_law == "dragoni1989"))


EXP_BOUND = 60.0  # bound on c (T_L - T) (float32 range)


@wp.func
def dragoni1989_yield_stress(T: float, b: float, c: float, T_L: float):
    """tau_y = b (exp(c (T_L - T)) - 1) [Pa] below the liquidus T_L, 0 at and above it; T [K]."""
    d = T_L - T
    if d <= 0.0:
        return 0.0
    x = wp.min(c * d, EXP_BOUND)
    if x <= 0.0:
        return 0.0
    u = wp.exp(x)
    if u == 1.0:
        return b * x  # exp(x) - 1 = x to float32 precision
    return b * ((u - 1.0) * x / wp.log(u))  # Kahan's expm1


def dragoni1989_yield_stress_host(T: float, b: float, c: float, T_L: float) -> float:
    """The same law on the host, float64 [Pa] (isothermal scenes: evaluated once at T0)."""
    d = T_L - T
    if d <= 0.0:
        return 0.0
    return float(b * math.expm1(min(c * d, EXP_BOUND)))
