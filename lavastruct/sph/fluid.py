"""Warp kernels of the WCSPH fluid: boundary treatment, rates (continuity, pressure, gravity,
explicit viscosity), the predictor-corrector updates of GPUSPH, the time step, and the
per-step health check.

Arrays (N = fluid + boundary particles, fluid first):
  x, v [m, m/s] vec3 (N,); rho [kg/m^3], p [Pa], mass [kg], mu [Pa s] float32 (N,);
  kind, active int32 (N,); v_wall [m/s] vec3 (N,); a [m/s^2] vec3 (N,);
  drho [kg/m^3/s] float32 (N,); dt_terms float32 (4,): min over fluid of h/|a| [s^2],
  h/c [s], h^2/nu [s], thermal [s]; health int32 (8,): NaN count, overspeed count,
  particles lost through the domain faces, collapsed time steps, the largest NaN and overspeed
  counts of a step since the last host read (compute_dt), steps whose held dt exceeded their limit
  (compute_dt), unused; dt_log float32 (6,): dt, its acceleration, sound, viscous and thermal
  limits [s], the smallest limit / held-dt ratio since the last host read [-]; vmax float32 (1,) [m/s].
"""

from __future__ import annotations

import functools

import warp as wp

from .kernels import (BOUNDARY, DIFFUSION_FOURTAKAS, DIFFUSION_NONE, FLUID, SphParams, mirror_height,
                      mirror_ratio, morris_coefficient, pair_viscosity, sound_speed, tait_density, tait_pressure,
                      wendland_f, wendland_w)
from .neighbours import (Neighbours, ShepardSums, active_fluid, grid_row, make_neighbour_sum, neighbour_pair,
                         pair_within, particle_fields, solid, wrap_periodic)
from .rows import Rows, row_of

BoundaryStateFields = particle_fields("rho", "p", "v")
MarkWetFields = particle_fields()
FluidRatesFields = particle_fields("mass", "rho", "p", "v", "v_wall", "mu")

BIG = wp.constant(1.0e30)


NOSLIP_NONE = wp.constant(0)
NOSLIP_ADAMI = wp.constant(1)
NOSLIP_MORRIS = wp.constant(2)


@functools.cache
def make_boundary_state(dummy_pressure: bool, noslip: int, bodies: bool):
    """The boundary pass specialised for one scene: dummy-particle pressure on static walls
    (dummy_pressure), the no-slip rule (NOSLIP_*) and whether rigid-body particles exist (bodies: rows
    from body_start take the dummy pressure whatever the wall model). An absent term is absent from
    the compiled kernel (wp.static); one module per specialisation, kernel key "boundary_state"."""
    pressure = bool(dummy_pressure or bodies)

    @wp.func(inline=True)
    def boundary_state_pair(P: SphParams, pf: BoundaryStateFields, nd: wp.vec4, s: ShepardSums, j: int,
                            rij: wp.vec3, r2: float):
        w = wendland_w(wp.sqrt(r2), P.h, P.alpha_d)
        s.sw += w
        if wp.static(pressure):
            s.sf += pf.p[j] * w
            s.srw += pf.rho[j] * w * rij
        if wp.static(noslip != NOSLIP_NONE):
            s.sv += pf.v[j] * w
        if wp.static(noslip == NOSLIP_MORRIS):
            s.sdw += w * mirror_height(wp.vec3(nd[0], nd[1], nd[2]), nd[3], rij)
        return s

    boundary_sums = make_neighbour_sum(boundary_state_pair, active_fluid, neighbour_pair)

    @wp.kernel(module="unique", name="boundary_state")
    def boundary_state(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                       rho: wp.array(dtype=float), p: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                       active: wp.array(dtype=wp.int32), v_wall: wp.array(dtype=wp.vec3),
                       wall_nd: wp.array(dtype=wp.vec4), body_start: int, wet: wp.array(dtype=wp.int32),
                       rows: Rows):
        """What the fluid sees at boundary particle i, from its fluid neighbours f (Shepard weights W_if).

        Pressure (dummy particles, Adami, Hu & Adams 2012, eqs. 27-28, wall acceleration a_w = 0):
          p_i = (sum_f p_f W + g . sum_f rho_f r_if W) / sum_f W, rho_i from the inverse Tait law.
          Particles of rigid bodies (rows from body_start) always take this pressure: a dynamic
          boundary particle's density is integrated along its path, so on a moving body it keeps the
          pressure of where it has been (a box of density ratio 0.5 released at draft 0.2 H stood
          still at 0.377 H instead of settling to 0.5 H, tests/test_coupling.py set-up). The
          body-acceleration term -a_w . sum_f rho_f r_if W of eq. 27 is left out: used with the
          previous step's a_w it feeds the body's acceleration back into its own load with gain
          ~ rho_f h / (rho_s L) (L the body thickness), unstable for light bodies (rho_s / rho_f <
          h / L, 0.16 for the 8 dp box of tests/test_coupling.py).
        Velocity for the viscous term (no-slip):
          adami2012 (eq. 23):  v_i = 2 v_wall - v~,   v~ = sum_f v_f W / sum_f W;
          morris1997 (sec. 3, mirror through the surface): v_i = v_wall - (d_i / d~) (v~ - v_wall),
            d_i the depth of i below the surface, d~ = sum_f W d_f / sum_f W the mean distance of
            those fluid particles above it (d_f = n_i . (x_f - x_i) - d_i), ratio capped at 4
            (kernels.mirror_height, kernels.mirror_ratio).
        Writes only boundary entries and reads only fluid ones, so it runs in place. A dry particle
        (wet[i] = 0, mark_wet: no fluid within the support) takes the no-neighbour values directly. A row
        launch (sph/rows.py) over the grid's order."""
        i = grid_row(nb, rows, wp.tid())
        if i < 0:
            return
        if kind[i] != BOUNDARY:
            return
        dummy = wp.static(bool(dummy_pressure))
        if wp.static(bool(bodies and not dummy_pressure)):
            dummy = i >= body_start
        if wet[i] == 0:
            if dummy:
                p[i] = 0.0
                rho[i] = P.rho0
            v[i] = v_wall[i]
            return
        nd = wall_nd[i]
        fields = BoundaryStateFields(x=x, kind=kind, active=active, rho=rho, p=p, v=v)
        s = boundary_sums(nb, P, fields, i, x[i], P.support, nd, ShepardSums())
        sw = s.sw
        vw = v_wall[i]
        if sw > 0.0:
            if dummy:
                pw = (s.sf + wp.dot(P.gravity, s.srw)) / sw
                p[i] = pw
                rho[i] = tait_density(pw, P)
            vt = s.sv / sw
            if wp.static(noslip == NOSLIP_ADAMI):
                v[i] = 2.0 * vw - vt
            elif wp.static(noslip == NOSLIP_MORRIS):
                v[i] = vw - mirror_ratio(nd[3], sw, s.sdw) * (vt - vw)
            else:
                v[i] = vw
        else:
            if dummy:
                p[i] = 0.0
                rho[i] = P.rho0
            v[i] = vw

    return boundary_state


@wp.func(inline=True)
def mark_wet_pair(P: SphParams, pf: MarkWetFields, wet: wp.array(dtype=wp.int32), acc: int, j: int, rij: wp.vec3,
                  r2: float):
    """Pair term of mark_wet: boundary particle j is wet."""
    wet[j] = 1
    return acc


_mark_wet = make_neighbour_sum(mark_wet_pair, solid, pair_within)


@wp.kernel
def mark_wet(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), kind: wp.array(dtype=wp.int32),
             active: wp.array(dtype=wp.int32), reach: float, wet: wp.array(dtype=wp.int32), rows: Rows):
    """wet[j] = 1 for every non-fluid particle j within ``reach`` of an active fluid particle (wet must
    be zeroed before; fluid rows are left as they are). reach = support (1 + 1e-4): a particle left dry
    has no fluid within the support however the pair distance rounds, so skipping its neighbour loops
    (boundary_state, fluid_rates) changes no result. One loop over the fluid particles: the cost
    follows the wetted boundary, not the whole boundary (issue 12). A row launch (sph/rows.py) over the grid's
    order: wet[j] = 1 is the same store from every thread that makes it."""
    i = grid_row(nb, rows, wp.tid())
    if i < 0:
        return
    if kind[i] != FLUID or active[i] == 0:
        return
    _mark_wet(nb, P, MarkWetFields(x=x, kind=kind, active=active), i, x[i], reach, wet, int(0))


@wp.struct
class FluidRatesArgs:
    """Particle i in fluid_rates' pair term: its kind, velocity, the velocity it shows in the continuity term,
    density, p_i / rho_i^2 and viscosity."""

    ki: int
    vi: wp.vec3
    vci: wp.vec3
    rhoi: float
    pterm_i: float
    mui: float


@wp.struct
class FluidRatesSums:
    """The pair sums of fluid_rates: acceleration [m/s^2] (gravity added after) and density rate [kg/m^3/s]."""

    acc: wp.vec3
    dr: float
    pad: wp.vec2  # unused: keeps the struct above 16 bytes (neighbours.make_neighbour_sum)


@functools.cache
def make_fluid_rates(viscosity: bool, diffusion: int, want_dt: bool, dynamic_boundary: bool):
    """The fused rates kernel specialised for one scene and stage: explicit Morris viscosity
    (viscosity), density diffusion DIFFUSION_* (diffusion; P.diffusion is not read), the dt terms
    (want_dt: stage 0 only) and the density rate of dynamic boundary particles (dynamic_boundary).
    An absent term is absent from the compiled kernel (wp.static); one module per specialisation,
    kernel key "fluid_rates" (the name lavastruct/effects.py declares)."""

    @wp.func(inline=True)
    def fluid_rates_accept(pf: FluidRatesFields, a: FluidRatesArgs, j: int):
        if pf.active[j] == 0:
            return False
        if wp.static(bool(dynamic_boundary)):
            if a.ki != FLUID and pf.kind[j] != FLUID:
                return False
        return True

    @wp.func(inline=True)
    def fluid_rates_pair(P: SphParams, pf: FluidRatesFields, a: FluidRatesArgs, s: FluidRatesSums, j: int, rij: wp.vec3,
                         r2: float):
        kj = pf.kind[j]
        r = wp.sqrt(r2)
        f = wendland_f(r, P.h, P.alpha_f)
        grad = f * rij
        mj = pf.mass[j]
        rhoj = pf.rho[j]
        inv_rhoj = 1.0 / rhoj  # the pair's one division by rho_j (volume m_j / rho_j and p_j / rho_j^2)
        vol_j = mj * inv_rhoj
        vcj = pf.v[j]
        if kj != FLUID:
            vcj = pf.v_wall[j]
        s.dr += a.rhoi * vol_j * wp.dot(a.vci - vcj, grad)
        if a.ki == FLUID:
            if wp.static(diffusion != DIFFUSION_NONE):
                if kj == FLUID:
                    d = rhoj - a.rhoi
                    if wp.static(diffusion == DIFFUSION_FOURTAKAS):
                        d -= P.rho0 * wp.dot(P.g_hydro, -rij) / (P.c0 * P.c0)
                    s.dr += 2.0 * P.delta * P.h * P.c0 * d * (-f) * vol_j
            s.acc -= mj * (a.pterm_i + pf.p[j] * inv_rhoj * inv_rhoj) * grad
            if wp.static(bool(viscosity)):
                muj = a.mui
                if kj == FLUID:
                    muj = pf.mu[j]
                kij = morris_coefficient(pair_viscosity(a.mui, muj, P), mj, a.rhoi, rhoj, f, r2, P.eta2)
                s.acc -= kij * (a.vi - pf.v[j])
        return s

    rates_sums = make_neighbour_sum(fluid_rates_pair, fluid_rates_accept)

    @wp.kernel(module="unique", name="fluid_rates")
    def fluid_rates(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                    rho: wp.array(dtype=float), p: wp.array(dtype=float), mass: wp.array(dtype=float),
                    kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), mu: wp.array(dtype=float),
                    v_wall: wp.array(dtype=wp.vec3), body_start: int, wet: wp.array(dtype=wp.int32),
                    a: wp.array(dtype=wp.vec3), drho: wp.array(dtype=float), dt_terms: wp.array(dtype=float),
                    rows: Rows):
        """Density rate and acceleration of every fluid particle (and the density rate of dynamic
        boundary particles of static walls, Crespo et al. 2007; rows from body_start are rigid-body
        particles, whose pressure boundary_state sets every stage, so they are skipped).

        drho_i = rho_i sum_j m_j/rho_j (v_i - v_j) . grad W_ij                    (continuity)
               + 2 delta h c0 sum_j (rho_j - rho_i - rho^H_ji) (x_j - x_i) . grad W_ij / r^2 m_j/rho_j
                 (fluid pairs only; Molteni & Colagrossi 2009 eq. 9, rho^H_ji = rho0 g.(x_j - x_i)/c0^2
                  removes the hydrostatic part, Fourtakas et al. 2019 eq. 14)
        a_i = g - sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij - [sum_j K_ij (v_i - v_j)]  (Morris 1997)
        A dry boundary particle (wet[i] = 0: no fluid within the support, mark_wet) has no pair term:
        drho = 0 without its neighbour loop. A row launch (sph/rows.py) over the grid's order; dt_terms is
        private to the part (solve/threads.py Private, minima)."""
        i = grid_row(nb, rows, wp.tid())
        if i < 0:
            return
        ki = kind[i]
        skip = active[i] == 0
        if ki != FLUID:
            if wp.static(bool(dynamic_boundary)):
                skip = skip or i >= body_start or wet[i] == 0
            else:
                skip = True
        if skip:
            a[i] = wp.vec3(0.0, 0.0, 0.0)
            drho[i] = 0.0
            return
        vi = v[i]
        vci = vi
        if wp.static(bool(dynamic_boundary)):
            if ki != FLUID:
                vci = v_wall[i]
        rhoi = rho[i]
        pi = p[i]
        mui = mu[i]
        fields = FluidRatesFields(x=x, kind=kind, active=active, mass=mass, rho=rho, p=p, v=v, v_wall=v_wall, mu=mu)
        args = FluidRatesArgs(ki=ki, vi=vi, vci=vci, rhoi=rhoi, pterm_i=pi / (rhoi * rhoi), mui=mui)
        s = rates_sums(nb, P, fields, i, x[i], P.support, args, FluidRatesSums())
        drho[i] = s.dr
        acc = s.acc
        if ki == FLUID:
            acc += P.gravity
            a[i] = acc
            if wp.static(bool(want_dt)):
                amag = wp.length(acc)
                if amag > 0.0:
                    wp.atomic_min(dt_terms, 0, P.h / amag)
                wp.atomic_min(dt_terms, 1, P.h / sound_speed(rhoi, P))
                if mui > 0.0:
                    wp.atomic_min(dt_terms, 2, rhoi * P.h * P.h / mui)
        else:
            a[i] = wp.vec3(0.0, 0.0, 0.0)

    return fluid_rates


@wp.func
def advance_density(i: int, h: float, rho: wp.array(dtype=float), drho: wp.array(dtype=float),
                    kind: wp.array(dtype=wp.int32), P: SphParams, rho_out: wp.array(dtype=float),
                    p_out: wp.array(dtype=float)):
    """rho_out = rho + drho h and p_out = p(rho_out); wall particles never drop below rho0
    (walls push, never pull: no tensile sticking of dynamic boundaries)."""
    r = rho[i] + drho[i] * h
    if kind[i] != FLUID:
        r = wp.max(r, P.rho0)
    rho_out[i] = r
    p_out[i] = tait_pressure(r, P)


@wp.kernel
def predictor(P: SphParams, dt: wp.array(dtype=float), x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
              rho: wp.array(dtype=float), a: wp.array(dtype=wp.vec3), drho: wp.array(dtype=float),
              kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), dynamic_boundary: int,
              xh: wp.array(dtype=wp.vec3), vh: wp.array(dtype=wp.vec3), rhoh: wp.array(dtype=float),
              ph: wp.array(dtype=float), rows: Rows):
    """GPUSPH step 2: x* = x + u dt/2, u* = u + a dt/2 (the right-hand side of the implicit
    system in the semi-implicit scheme), rho* = rho + drho dt/2, p* = p(rho*)."""
    i = row_of(rows, wp.tid())  # a row launch (sph/rows.py)
    if i < 0:
        return
    hdt = 0.5 * dt[0]
    store_stage(i, kind[i] == FLUID and active[i] != 0, x[i] + v[i] * hdt, v[i] + a[i] * hdt, hdt, P, x, v, rho,
                drho, kind, dynamic_boundary, xh, vh, rhoh, ph)


@wp.func
def store_stage(i: int, moving: bool, xn: wp.vec3, vn: wp.vec3, h: float, P: SphParams, x: wp.array(dtype=wp.vec3),
                v: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float), drho: wp.array(dtype=float),
                kind: wp.array(dtype=wp.int32), dynamic_boundary: int, x_out: wp.array(dtype=wp.vec3),
                v_out: wp.array(dtype=wp.vec3), rho_out: wp.array(dtype=float), p_out: wp.array(dtype=float)):
    """Row i of an advanced stage (the predictor's n*, a State's n+1): (xn, vn) for a moving particle (active
    fluid), else x, v copied; rho + drho h and its pressure where the density is advanced (fluid, dynamic
    boundaries; returns 1), else rho copied and p_out left to the caller (returns 0)."""
    if moving:
        x_out[i] = xn
        v_out[i] = vn
    else:
        x_out[i] = x[i]
        v_out[i] = v[i]
    advanced = int(0)
    if kind[i] == FLUID or dynamic_boundary != 0:
        advance_density(i, h, rho, drho, kind, P, rho_out, p_out)
        advanced = 1
    else:
        rho_out[i] = rho[i]
    return advanced


@wp.func
def store_state_out(i: int, moving: bool, xn: wp.vec3, vn: wp.vec3, h: float, P: SphParams,
                    x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float),
                    p: wp.array(dtype=float), active: wp.array(dtype=wp.int32), drho: wp.array(dtype=float),
                    kind: wp.array(dtype=wp.int32), dynamic_boundary: int, x_out: wp.array(dtype=wp.vec3),
                    v_out: wp.array(dtype=wp.vec3), rho_out: wp.array(dtype=float), p_out: wp.array(dtype=float),
                    active_out: wp.array(dtype=wp.int32)):
    """Row i of state_out, every array: (xn, vn) for a moving particle (active fluid), else x, v copied; the
    active flag copied; rho + drho h and its pressure where the density is advanced (fluid, dynamic
    boundaries), else rho, p copied (store_stage, plus the pressure and the active flag)."""
    if store_stage(i, moving, xn, vn, h, P, x, v, rho, drho, kind, dynamic_boundary, x_out, v_out, rho_out,
                   p_out) == 0:
        p_out[i] = p[i]
    active_out[i] = active[i]


@wp.kernel
def corrector_explicit(P: SphParams, dt: wp.array(dtype=float), x: wp.array(dtype=wp.vec3),
                       v: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float), p: wp.array(dtype=float),
                       active: wp.array(dtype=wp.int32), a: wp.array(dtype=wp.vec3), drho: wp.array(dtype=float),
                       kind: wp.array(dtype=wp.int32), dynamic_boundary: int, x_out: wp.array(dtype=wp.vec3),
                       v_out: wp.array(dtype=wp.vec3), rho_out: wp.array(dtype=float), p_out: wp.array(dtype=float),
                       active_out: wp.array(dtype=wp.int32), rows: Rows):
    """GPUSPH explicit step 4, state_in -> state_out: x = x + (u + a* dt/2) dt, u = u + a* dt, rho = rho +
    drho* dt; every element of the out arrays is written (particles the step does not move are copied)."""
    i = row_of(rows, wp.tid())  # a row launch (sph/rows.py)
    if i < 0:
        return
    h = dt[0]
    vi = v[i]
    ai = a[i]
    store_state_out(i, kind[i] == FLUID and active[i] != 0, x[i] + (vi + ai * (0.5 * h)) * h, vi + ai * h, h, P,
                    x, v, rho, p, active, drho, kind, dynamic_boundary, x_out, v_out, rho_out, p_out, active_out)


@wp.kernel
def corrector_semi_implicit(P: SphParams, dt: wp.array(dtype=float), x: wp.array(dtype=wp.vec3),
                            v: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float), p: wp.array(dtype=float),
                            active: wp.array(dtype=wp.int32), v_new: wp.array(dtype=wp.vec3),
                            drho: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), dynamic_boundary: int,
                            x_out: wp.array(dtype=wp.vec3), v_out: wp.array(dtype=wp.vec3),
                            rho_out: wp.array(dtype=float), p_out: wp.array(dtype=float),
                            active_out: wp.array(dtype=wp.int32), rows: Rows):
    """Semi-implicit step 4b, state_in -> state_out: trapezoidal positions x = x + (u^n + u^(n+1)) dt/2,
    u = u^(n+1), rho = rho + drho* dt; every element of the out arrays is written."""
    i = row_of(rows, wp.tid())  # a row launch (sph/rows.py)
    if i < 0:
        return
    h = dt[0]
    vn = v_new[i]
    store_state_out(i, kind[i] == FLUID and active[i] != 0, x[i] + (v[i] + vn) * (0.5 * h), vn, h, P,
                    x, v, rho, p, active, drho, kind, dynamic_boundary, x_out, v_out, rho_out, p_out, active_out)


@wp.kernel
def explicit_rhs(dt: wp.array(dtype=float), scale: float, v: wp.array(dtype=wp.vec3), a: wp.array(dtype=wp.vec3),
                 kind: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.vec3), rows: Rows):
    """out = u + a (scale dt) for fluid particles (the right-hand side of a viscous solve)."""
    i = row_of(rows, wp.tid())  # a row launch (sph/rows.py)
    if i < 0:
        return
    if kind[i] == FLUID:
        out[i] = v[i] + a[i] * (scale * dt[0])
    else:
        out[i] = v[i]


@wp.kernel
def wrap_and_check(P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                   rho: wp.array(dtype=float), kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                   v_limit: float, health: wp.array(dtype=wp.int32), vmax: wp.array(dtype=float)):
    """Wrap positions along periodic axes; deactivate particles that left the domain through
    a non-periodic face; count NaNs and speeds above v_limit (device-side, read at sync)."""
    i = wp.tid()
    if kind[i] != FLUID or active[i] == 0:
        return
    xi = x[i]
    vi = v[i]
    s = wp.dot(vi, vi) + rho[i] + wp.dot(xi, xi)
    if wp.isnan(s) or wp.isinf(s):
        wp.atomic_add(health, 0, 1)
        return
    sp = wp.length(vi)
    wp.atomic_max(vmax, 0, sp)
    if sp > v_limit:
        wp.atomic_add(health, 1, 1)
    out = int(0)
    for d in range(3):
        if P.periodic[d] == 0 and (xi[d] < P.lo[d] or xi[d] > P.hi[d]):
            out = 1
    x[i] = wrap_periodic(xi, P)
    if out != 0:
        active[i] = 0
        v[i] = wp.vec3(0.0, 0.0, 0.0)
        wp.atomic_add(health, 2, 1)


@wp.kernel
def compute_dt(dt_terms: wp.array(dtype=float), C1: float, C2: float, C3: float, C4: float, use_viscous: int,
               use_thermal: int, dt_max: float, dt_min: float, dt_hold: wp.array(dtype=float),
               t: wp.array(dtype=wp.float64), step: wp.array(dtype=wp.int32), dt: wp.array(dtype=float),
               t_out: wp.array(dtype=wp.float64), step_out: wp.array(dtype=wp.int32), dt_log: wp.array(dtype=float),
               health: wp.array(dtype=wp.int32)):
    """dt = min(C1 sqrt(h/|a|), C2 h/c, [C3 rho h^2/mu], [C4 rho c_p h^2/k], dt_max) (GPUSPH);
    t_out = t + dt, step_out = step + 1 (state_in -> state_out; t_out may be t itself). dt_log keeps
    [dt, accel, sound, viscous, thermal] limits.
    A dt below dt_min is a blow-up: health[3] counts it and the step is frozen (dt = 0, t and the
    step counter stay), so the state the host reads at the next sync is the last healthy one.
    health[0], health[1] hold the NaN / overspeed counts of one step (wrap_and_check): the previous
    step's go into their maxima health[4], health[5] and are reset here (counts of particles, not of
    particle-steps).
    dt_hold (1,) [s]: when > 0 the step takes this dt instead of the limit (a dt held over a chunk of
    steps between host syncs, so that a coupled step, whose rigid solver takes dt on the host, can be
    captured; lavastruct/stepper.py). A held dt above the step's own limit is counted in health[6]
    and the smallest limit / held ratio is kept in dt_log[5]; the host lowers the next chunk's dt."""
    health[4] = wp.max(health[4], health[0])
    health[5] = wp.max(health[5], health[1])
    health[0] = 0
    health[1] = 0
    d_acc = C1 * wp.sqrt(dt_terms[0])
    d_snd = C2 * dt_terms[1]
    d_vis = C3 * dt_terms[2]
    d_th = C4 * dt_terms[3]
    d = wp.min(wp.min(d_acc, d_snd), dt_max)
    if use_viscous != 0:
        d = wp.min(d, d_vis)
    if use_thermal != 0:
        d = wp.min(d, d_th)
    dt_log[0] = d
    dt_log[1] = d_acc
    dt_log[2] = d_snd
    dt_log[3] = d_vis
    dt_log[4] = d_th
    if not (d >= dt_min):  # NaN too
        wp.atomic_add(health, 3, 1)
        dt[0] = 0.0
        t_out[0] = t[0]
        step_out[0] = step[0]
        return
    held = dt_hold[0]
    if held > 0.0:
        if d < held:
            health[6] = health[6] + 1
            dt_log[5] = wp.min(dt_log[5], d / held)
        d = held
    dt[0] = d
    t_out[0] = t[0] + wp.float64(d)
    step_out[0] = step[0] + 1


@wp.kernel
def reset_dt_terms(dt_terms: wp.array(dtype=float)):
    i = wp.tid()
    dt_terms[i] = BIG
