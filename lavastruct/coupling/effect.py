"""Declaration of the effect ``coupling.newton``: two-way rigid-body coupling, staggered. Body
particles are moving boundaries of the fluid; the fluid force on each body is the sum over its
particles (Bouscasse et al. 2013, Comput. Fluids 82:78),

    F_b = sum_{i in b} sum_f -m_i m_f (p_i/rho_i^2 + p_f/rho_f^2) grad_i W_if   (+ the Morris viscous term)

(lavastruct/coupling/kernels.py:body_loads), and Newton (SolverXPBD, Macklin et al. 2016) advances the
bodies with it. Kernels: lavastruct/coupling/kernels.py (body_place, body_half_pose, body_loads,
body_viscous_implicit, body_reduce, body_apply, body_record, wall_record, body_copy_state,
body_keep_if_frozen, body_status); step hooks: lavastruct/coupling/newton_coupling.py:NewtonCoupling
(imported, and Newton with it, only when a scene has ``[[body]]`` tables: this module imports neither
Newton nor Warp).
"""

from __future__ import annotations

from ..effects import Effect, FieldSpec, _schemes, boundary_pass, implicit_walls


def _coupling_kernels(scene) -> tuple[str, ...]:
    out = ("body_place", "body_half_pose") + (("boundary_state",) if boundary_pass(scene) else ()) + ("body_loads",)
    if "semi_implicit" in _schemes(scene) and "viscosity.morris1997" not in scene.effects_disable:
        out += ("body_viscous_implicit",) + (("wall_mirror_apply",) if implicit_walls(scene) else ())
    out += ("body_reduce", "body_apply", "body_record")
    if any(b.mode != "free" for b in scene.body):  # a tile (build/bodies.py: kind "tile" unless free)
        out += ("wall_record",)
    return out + ("body_copy_state", "newton:*", "body_keep_if_frozen", "body_status")


EFFECT = Effect("coupling.newton", "two-way rigid-body coupling, staggered (body particles as moving boundaries, "
                "Bouscasse et al. 2013, Comput. Fluids 82:78 for the force sum; Newton SolverXPBD, "
                "Macklin et al. 2016)",
                ("x", "v", "rho", "p", "mass", "mu"), ("x", "v", "v_wall"),
                lambda sc: _coupling_kernels(sc),
                (FieldSpec("body_force", "vec3", "N", "(Nbb,)", "fluid force on each body particle, world frame"),),
                runtime="lavastruct.coupling.newton_coupling:NewtonCoupling",
                active=lambda sc: bool(getattr(sc, "body", None)))
