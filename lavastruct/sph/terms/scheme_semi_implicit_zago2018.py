"""GPUSPH's semi-implicit predictor-corrector (Zago et al. 2018, J. Comput. Phys. 375:854; the source
poster, "The Semi-implicit integration scheme"): viscosity implicit, positions trapezoidal,

    1) inviscid a_bar^n;  2) x* = x^n + u^n dt/2, (I - dt/2 V) u* = u^n + a_bar^n dt/2;  3) a_bar^(n*);
    4) (I - dt V*) u^(n+1) = u^n + a_bar^(n*) dt,  x^(n+1) = x^n + (u^n + u^(n+1)) dt/2

(densities as in the explicit scheme; dt without the viscous limit). Implemented by
lavastruct/solve/integrators.py:SemiImplicitSolver.step over the kernels of lavastruct/sph/fluid.py:
reset_dt_terms, compute_dt, predictor, explicit_rhs (the right-hand side u^n + a_bar dt),
corrector_semi_implicit, wrap_and_check; the solves are ``viscosity.implicit_zago2018``.
"""

from __future__ import annotations

from ...effects import Effect

EFFECT = Effect("scheme.semi_implicit", "GPUSPH predictor-corrector, semi-implicit viscosity, trapezoidal positions "
                "(Zago et al. 2018, J. Comput. Phys. 375:854)", ("x", "v", "rho", "a", "drho"), ("x", "v", "rho", "p"),
                ("reset_dt_terms", "compute_dt", "predictor", "explicit_rhs", "corrector_semi_implicit",
                 "wrap_and_check"),
                active=lambda sc: sc.solver.scheme in ("semi_implicit", "auto"))
