"""Initial guesses of the implicit viscous solves, extrapolated in time (issue 12: fewer Krylov iterations).

The semi-implicit step (solve/integrators.py) solves for u* at t^n + dt/2 (predictor) and for u^(n+1) at
t^n + dt (corrector). With ``solver.linear.warm_start`` they used to start from u^n and from u*; the
velocity is smooth in time, so the straight line through the two latest known velocities is a closer
start (linear extrapolation in time, the first-order member of the extrapolated initial guesses used for
time-dependent implicit solves, e.g. Fischer 1998, Comput. Methods Appl. Mech. Eng. 163:193, sec. 2):

  predictor   u*_0      = u^n + c (u^n - u^(n-1)),   c = (dt/2) / (t^n - t^(n-1))   (c = 0 when t^n = t^(n-1))
  corrector   u^(n+1)_0 = u* + (u* - u^n)                                           (c = 1: u* is at dt/2)

u^(n-1), t^(n-1) are the state_in velocity and time of the solver's previous step, kept by the solver (one
vec3 per particle; state_out stays an output only, tests/test_two_states.py) and in checkpoints (resume
stays bit-identical).
The guess changes only where the solve starts: every solve still converges to the same tolerance.
Measured on the CPU (Krylov iterations per step, 40 steps after 5, ``benchmarks/run.py SCENE --variant
warm=semi_implicit --set solver.linear.extrapolate=false --variant extrapolated=semi_implicit``):
crucible_incline at the cap, dp 0.02, 37.6 -> 25.5; lava_column 88.1 -> 65.7; dam_break_viscous at dp
0.02, 12.3 -> 9.35.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def guess_extrapolate_time(u: wp.array(dtype=wp.vec3), u_prev: wp.array(dtype=wp.vec3),
                           t: wp.array(dtype=wp.float64), t_prev: wp.array(dtype=wp.float64),
                           dt: wp.array(dtype=float), theta: float, out: wp.array(dtype=wp.vec3)):
    """out = u + c (u - u_prev), c = theta dt / (t - t_prev) [-] (0 unless t > t_prev); u, u_prev [m/s] at
    t, t_prev [s]; the guess of a solve at t + theta dt."""
    i = wp.tid()
    gap = t[0] - t_prev[0]
    c = float(0.0)
    if gap > wp.float64(0.0):
        c = float(wp.float64(theta * dt[0]) / gap)
    out[i] = u[i] + (u[i] - u_prev[i]) * c


@wp.kernel
def guess_extrapolate_half(u_half: wp.array(dtype=wp.vec3), u: wp.array(dtype=wp.vec3),
                           out: wp.array(dtype=wp.vec3)):
    """out = 2 u_half - u [m/s]: the line through u (t^n) and u_half (t^n + dt/2), at t^n + dt."""
    i = wp.tid()
    out[i] = u_half[i] + (u_half[i] - u[i])
