"""Warp kernels of the fluid - rigid body coupling (no Newton import here).

Body particles are the last rows of the particle arrays, from ``start``; local row b
(0..Nbb-1) is global row start + b. Per body particle: body_of int32 (Nbb,), x_rel vec3 (Nbb,)
[m] position in the body frame relative to the COM, n_loc vec3 (Nbb,) outward normal in the
body frame, depth float32 (Nbb,) [m]. Per body (Nbody,): poses as wp.transform (Newton's body_q,
frame origin + quaternion), body_com vec3 [m] (body frame), body_qd spatial vector (linear COM
velocity [m/s], angular velocity [rad/s]), world frame.
"""

from __future__ import annotations

import warp as wp

from ..motion import BIT as _BIT
from ..sph.kernels import SphParams, morris_coefficient, pair_viscosity, pressure_pair_force, wendland_f
from ..sph.neighbours import Neighbours, active_fluid, make_neighbour_sum, minimum_image, particle_fields, wrap_periodic

# motion bits of /bodies/<name>/status: the one table is lavastruct/motion.py
SLID = wp.constant(_BIT["slid"])
LIFTED = wp.constant(_BIT["lifted"])
TOPPLED = wp.constant(_BIT["toppled"])
RELEASED = wp.constant(_BIT["released"])

BodyLoadFields = particle_fields("mass", "rho", "p", "v", "mu")
BodyViscousFields = particle_fields("mass", "rho", "v", "mu")


@wp.kernel
def body_half_pose(body_q: wp.array(dtype=wp.transform), body_qd: wp.array(dtype=wp.spatial_vector),
                   body_com: wp.array(dtype=wp.vec3), dt: wp.array(dtype=float), frac: float,
                   out: wp.array(dtype=wp.transform)):
    """Pose advanced by frac * dt with the current velocities (COM moves by v frac dt, the
    orientation by the rotation w frac dt): the body pose of the fluid's half step n*."""
    k = wp.tid()
    X = body_q[k]
    q = wp.transform_get_rotation(X)
    c = wp.transform_point(X, body_com[k])
    qd = body_qd[k]
    v = wp.vec3(qd[0], qd[1], qd[2])
    w = wp.vec3(qd[3], qd[4], qd[5])
    h = frac * dt[0]
    c2 = c + v * h
    q2 = q
    wn = wp.length(w)
    if wn > 0.0:
        q2 = wp.normalize(wp.mul(wp.quat_from_axis_angle(w / wn, wn * h), q))
    out[k] = wp.transform(c2 - wp.quat_rotate(q2, body_com[k]), q2)


@wp.kernel
def body_place(P: SphParams, pose: wp.array(dtype=wp.transform), body_qd: wp.array(dtype=wp.spatial_vector),
               body_com: wp.array(dtype=wp.vec3), body_of: wp.array(dtype=wp.int32), x_rel: wp.array(dtype=wp.vec3),
               n_loc: wp.array(dtype=wp.vec3), depth: wp.array(dtype=float), start: int,
               x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), v_wall: wp.array(dtype=wp.vec3),
               wall_nd: wp.array(dtype=wp.vec4)):
    """Body particles from the body pose: x = c + R x_rel (wrapped along periodic axes), rigid
    velocity v_wall = v_c + w x r (also written to v, the velocity the fluid sees before
    the no-slip pass), surface normal R n_loc and depth for the no-slip mirror."""
    b = wp.tid()
    k = body_of[b]
    X = pose[k]
    q = wp.transform_get_rotation(X)
    c = wp.transform_point(X, body_com[k])
    r = wp.quat_rotate(q, x_rel[b])
    xi = wrap_periodic(c + r, P)
    qd = body_qd[k]
    vel = wp.vec3(qd[0], qd[1], qd[2]) + wp.cross(wp.vec3(qd[3], qd[4], qd[5]), r)
    i = start + b
    x[i] = xi
    v[i] = vel
    v_wall[i] = vel
    nw = wp.quat_rotate(q, n_loc[b])
    wall_nd[i] = wp.vec4(nw[0], nw[1], nw[2], depth[b])


@wp.struct
class BodyParticle:
    """Body particle b as its fluid neighbours see it: mass [kg], pressure [Pa] (body_loads), density [kg/m^3]
    and velocity [m/s] (the pair terms of body_loads and body_viscous_implicit); viscosity: whether
    body_loads adds the viscous term."""

    mi: float
    pi: float
    rhoi: float
    vi: wp.vec3
    viscosity: int


@wp.func(inline=True)
def body_load_pair(P: SphParams, pf: BodyLoadFields, a: BodyParticle, acc: wp.vec3, j: int, rij: wp.vec3, r2: float):
    f = wendland_f(wp.sqrt(r2), P.h, P.alpha_f)
    mj = pf.mass[j]
    acc += pressure_pair_force(a.mi, mj, a.pi, a.rhoi, pf.p[j], pf.rho[j], f * rij)
    if a.viscosity != 0:
        kjb = morris_coefficient(pair_viscosity(pf.mu[j], pf.mu[j], P), a.mi, pf.rho[j], a.rhoi, f, r2, P.eta2)
        acc += mj * kjb * (pf.v[j] - a.vi)
    return acc


@wp.func(inline=True)
def body_viscous_pair(P: SphParams, pf: BodyViscousFields, a: BodyParticle, acc: wp.vec3, j: int, rij: wp.vec3,
                      r2: float):
    f = wendland_f(wp.sqrt(r2), P.h, P.alpha_f)
    kjb = morris_coefficient(pair_viscosity(pf.mu[j], pf.mu[j], P), a.mi, pf.rho[j], a.rhoi, f, r2, P.eta2)
    return acc + pf.mass[j] * kjb * (pf.v[j] - a.vi)


_body_load_sum = make_neighbour_sum(body_load_pair, active_fluid)
_body_viscous_sum = make_neighbour_sum(body_viscous_pair, active_fluid)


@wp.kernel
def body_loads(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
               rho: wp.array(dtype=float), p: wp.array(dtype=float), mass: wp.array(dtype=float),
               kind: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32), mu: wp.array(dtype=float),
               start: int, include_viscosity: int, force: wp.array(dtype=wp.vec3)):
    """Fluid force on body particle b: minus the force b exerts on its fluid neighbours j in
    ``fluid_rates`` (same pair terms, same kernel gradient):
      pressure  f_b = sum_j -m_b m_j (p_b/rho_b^2 + p_j/rho_j^2) grad_b W_bj   (Monaghan 1992)
      viscous   f_b += sum_j m_j K_jb (v_j - v_b)   (Morris 1997; K_jb with the fluid's mu_j for
                the pair, as fluid_rates does for wall neighbours; only if include_viscosity)."""
    tid = wp.tid()
    i = start + tid
    fields = BodyLoadFields(x=x, kind=kind, active=active, mass=mass, rho=rho, p=p, v=v, mu=mu)
    b = BodyParticle(mi=mass[i], pi=p[i], rhoi=rho[i], vi=v[i], viscosity=include_viscosity)
    force[tid] = _body_load_sum(nb, P, fields, i, x[i], P.support, b, wp.vec3(0.0, 0.0, 0.0))


@wp.kernel
def body_viscous_implicit(nb: Neighbours, P: SphParams, x: wp.array(dtype=wp.vec3), rho: wp.array(dtype=float),
                          mass: wp.array(dtype=float), kind: wp.array(dtype=wp.int32),
                          active: wp.array(dtype=wp.int32), mu: wp.array(dtype=float),
                          v_fluid: wp.array(dtype=wp.vec3), v_wall_stage: wp.array(dtype=wp.vec3),
                          implicit_walls: int, known: wp.array(dtype=wp.vec3), sb: wp.array(dtype=wp.vec3),
                          start: int, force: wp.array(dtype=wp.vec3)):
    """Semi-implicit scheme: the viscous force the fluid received from body particle b in the
    corrector's implicit solve, f_b += sum_j m_j K_jb (u_j^(n+1) - u_b), with K_jb at the n*
    positions/densities (x, rho = xh, rhoh), the fluid's new velocity u^(n+1) (v_fluid) and the
    wall velocity the solve used: the stage's (v_wall_stage = vh, lagged walls) or, with the
    solver's implicit mirrored walls, u_b = known_b - s_b(u^(n+1)) (known, sb: see
    sph/viscous_implicit.py wall_mirror_assemble). Exact up to the linear solver's residual."""
    tid = wp.tid()
    i = start + tid
    vi = v_wall_stage[i]
    if implicit_walls != 0:
        vi = known[i] - sb[i]
    fields = BodyViscousFields(x=x, kind=kind, active=active, mass=mass, rho=rho, v=v_fluid, mu=mu)
    b = BodyParticle(mi=mass[i], pi=0.0, rhoi=rho[i], vi=vi, viscosity=1)  # the pressure is not read
    force[tid] = force[tid] + _body_viscous_sum(nb, P, fields, i, x[i], P.support, b, wp.vec3(0.0, 0.0, 0.0))


@wp.kernel
def body_reduce(force: wp.array(dtype=wp.vec3), x: wp.array(dtype=wp.vec3), p: wp.array(dtype=float),
                body_of: wp.array(dtype=wp.int32), start: int, pose: wp.array(dtype=wp.transform),
                body_com: wp.array(dtype=wp.vec3), base_point: wp.array(dtype=wp.vec3), P: SphParams,
                F: wp.array(dtype=wp.vec3), T_com: wp.array(dtype=wp.vec3), T_base: wp.array(dtype=wp.vec3),
                p_max: wp.array(dtype=float)):
    """Per body: F = sum f_b, T_com = sum (x_b - c) x f_b about the COM c of the pose the loads
    were computed at, T_base = sum (x_b - base_point) x f_b; p_max = max p_b (running)."""
    b = wp.tid()
    k = body_of[b]
    c = wp.transform_point(pose[k], body_com[k])
    fb = force[b]
    xb = x[start + b]
    # periodic axes: use the minimum image of the arm (particles are wrapped, the COM is not)
    r = minimum_image(xb - c, P)
    rb = minimum_image(xb - base_point[k], P)
    wp.atomic_add(F, k, fb)
    wp.atomic_add(T_com, k, wp.cross(r, fb))
    wp.atomic_add(T_base, k, wp.cross(rb, fb))
    wp.atomic_max(p_max, k, p[start + b])


@wp.kernel
def body_apply(F: wp.array(dtype=wp.vec3), T: wp.array(dtype=wp.vec3), relax: float, dt: wp.array(dtype=float),
               dynamic: wp.array(dtype=wp.int32), f_ext: wp.array(dtype=wp.vec3), joint: wp.array(dtype=wp.int32),
               break_force: wp.array(dtype=float),
               F_app: wp.array(dtype=wp.vec3), T_app: wp.array(dtype=wp.vec3), impulse: wp.array(dtype=wp.vec3),
               released: wp.array(dtype=wp.int32), joint_enabled: wp.array(dtype=wp.bool),
               body_f0: wp.array(dtype=wp.spatial_vector), body_f1: wp.array(dtype=wp.spatial_vector)):
    """Wrench for Newton: applied = w F + (1 - w) applied_previous (w = relax), [f, tau] in the
    world frame at the COM (Newton's body_f, both states), plus the body's constant external
    force f_ext [N] (not relaxed, not in the fluid impulse); impulse += F dt every step; a
    jointed body is released (joint disabled) once |F| > break_force > 0."""
    k = wp.tid()
    f = F[k]
    t = T[k]
    fa = relax * f + (1.0 - relax) * F_app[k]
    ta = relax * t + (1.0 - relax) * T_app[k]
    F_app[k] = fa
    T_app[k] = ta
    impulse[k] = impulse[k] + f * dt[0]
    fe = fa + f_ext[k]
    w = wp.spatial_vector(fe[0], fe[1], fe[2], ta[0], ta[1], ta[2])
    if dynamic[k] == 0:
        w = wp.spatial_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    body_f0[k] = w
    body_f1[k] = w
    j = joint[k]
    if j >= 0 and break_force[k] > 0.0 and released[k] == 0:
        if wp.length(f) > break_force[k]:
            joint_enabled[j] = False
            released[k] = 1


@wp.kernel
def body_copy_state(src_q: wp.array(dtype=wp.transform), src_qd: wp.array(dtype=wp.spatial_vector),
                    dst_q: wp.array(dtype=wp.transform), dst_qd: wp.array(dtype=wp.spatial_vector)):
    k = wp.tid()
    dst_q[k] = src_q[k]
    dst_qd[k] = src_qd[k]


@wp.kernel
def body_keep_if_frozen(dt: wp.array(dtype=float), saved_q: wp.array(dtype=wp.transform),
                        saved_qd: wp.array(dtype=wp.spatial_vector), q: wp.array(dtype=wp.transform),
                        qd: wp.array(dtype=wp.spatial_vector)):
    """A frozen step (dt = 0: the time step collapsed below solver.dt_min, sph/fluid.py compute_dt)
    puts the bodies back where the step started: the rigid solver was stepped with the host's held
    dt all the same (lavastruct/stepper.py), and a frozen step must leave the last healthy state."""
    k = wp.tid()
    if dt[0] > 0.0:
        return
    q[k] = saved_q[k]
    qd[k] = saved_qd[k]


@wp.kernel
def body_status(body_q: wp.array(dtype=wp.transform), body_com: wp.array(dtype=wp.vec3),
                com0: wp.array(dtype=wp.vec3), quat0: wp.array(dtype=wp.quat), up: wp.vec3, slide: float,
                lift: float, cos_topple: float, released: wp.array(dtype=wp.int32),
                status: wp.array(dtype=wp.int32)):
    """status: sticky bit mask (bitwise or over steps) of the rule of ``lavastruct/motion.py``:
    SLID when the COM moved more than ``slide`` [m] normal to gravity, LIFTED when it rose more
    than ``lift`` [m] along up, TOPPLED when the body's initial up axis (R R0^-1 up) tilted past
    the topple angle (cos_topple = its cosine), RELEASED when its joint broke."""
    k = wp.tid()
    X = body_q[k]
    c = wp.transform_point(X, body_com[k])
    d = c - com0[k]
    dz = wp.dot(d, up)
    dh = d - dz * up
    q = wp.transform_get_rotation(X)
    u = wp.quat_rotate(wp.mul(q, wp.quat_inverse(quat0[k])), up)
    s = int(0)
    if wp.length(dh) > slide:
        s = s | SLID
    if dz > lift:
        s = s | LIFTED
    if wp.dot(u, up) < cos_topple:
        s = s | TOPPLED
    if released[k] != 0:
        s = s | RELEASED
    status[k] = status[k] | s


@wp.kernel
def body_record(F: wp.array(dtype=wp.vec3), T_com: wp.array(dtype=wp.vec3), T_base: wp.array(dtype=wp.vec3),
                dt: wp.array(dtype=float), t: wp.array(dtype=wp.float64),
                sum_F: wp.array(dtype=wp.vec3), sum_Tc: wp.array(dtype=wp.vec3), sum_Tb: wp.array(dtype=wp.vec3),
                sum_dt: wp.array(dtype=wp.float64), peak_F: wp.array(dtype=wp.vec3),
                peak_mag: wp.array(dtype=float), peak_t: wp.array(dtype=wp.float64)):
    """Per body, every step, since the last host sync (reset there): sum_F += F dt [N s],
    sum_Tc += T_com dt, sum_Tb += T_base dt [N m s], sum_dt += dt [s]; and the step with the
    largest |F| (peak_mag starts at -1 after a reset, so the first step is taken): peak_F [N],
    peak_t [s] = t^n + dt/2, the half-step time the corrector-stage load is evaluated at (t holds
    t^(n+1) once the step's dt is chosen). F, T: the unrelaxed fluid load (as ``impulse``)."""
    k = wp.tid()
    h = dt[0]
    f = F[k]
    sum_F[k] = sum_F[k] + f * h
    sum_Tc[k] = sum_Tc[k] + T_com[k] * h
    sum_Tb[k] = sum_Tb[k] + T_base[k] * h
    sum_dt[k] = sum_dt[k] + wp.float64(h)
    m = wp.length(f)
    if m > peak_mag[k]:
        peak_mag[k] = m
        peak_F[k] = f
        peak_t[k] = t[0] - wp.float64(0.5) * wp.float64(h)


@wp.kernel
def wall_record(F: wp.array(dtype=wp.vec3), is_tile: wp.array(dtype=wp.int32), n_body: int,
                dt: wp.array(dtype=float), t: wp.array(dtype=wp.float64), peak_F: wp.array(dtype=wp.vec3),
                peak_mag: wp.array(dtype=float), peak_t: wp.array(dtype=wp.float64)):
    """dim = 1: the wall resultant of this step, sum of F over the bodies with is_tile != 0 (kind
    "tile", mode != "free"), kept when its magnitude is the largest since the last sync (vector
    [N], time t^n + dt/2 [s]; peak_mag -1 after a reset). A loop: walls have few tiles."""
    s = wp.vec3(0.0, 0.0, 0.0)
    for k in range(n_body):
        if is_tile[k] != 0:
            s = s + F[k]
    m = wp.length(s)
    if m > peak_mag[0]:
        peak_mag[0] = m
        peak_F[0] = s
        peak_t[0] = t[0] - wp.float64(0.5) * wp.float64(dt[0])
