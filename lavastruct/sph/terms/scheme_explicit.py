"""GPUSPH's explicit predictor-corrector (Zago et al. 2018, sec. 2; the source poster, "The Explicit
integration scheme"):

    1) a^n;  2) x* = x^n + u^n dt/2, u* = u^n + a^n dt/2, rho* = rho^n + drho^n dt/2;  3) a^(n*);
    4) x^(n+1) = x^n + (u^n + a^(n*) dt/2) dt, u^(n+1) = u^n + a^(n*) dt, rho^(n+1) = rho^n + drho^(n*) dt

    dt = min(C1 sqrt(h / |a|), C2 h / c, [C3 rho h^2 / mu], [C4 rho c_p h^2 / k], dt_max)

(the viscous limit with explicit viscosity, the thermal one with conduction).

Implemented by lavastruct/solve/integrators.py:ExplicitSolver.step over the kernels of
lavastruct/sph/fluid.py: reset_dt_terms and compute_dt (the time step), predictor, corrector_explicit,
wrap_and_check (periodic wrap, particles leaving the domain, NaN / overspeed counts).
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("scheme.explicit",
                "GPUSPH predictor-corrector, explicit (Zago et al. 2018, sec. 2; the source poster)",
                ("x", "v", "rho", "a", "drho"), ("x", "v", "rho", "p"),
                ("reset_dt_terms", "compute_dt", "predictor", "corrector_explicit", "wrap_and_check"),
                active=lambda sc: sc.solver.scheme in ("explicit", "auto"))
