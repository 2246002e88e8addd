"""The implicit viscous solve of the semi-implicit scheme (Zago et al. 2018, J. Comput. Phys. 375:854):
each velocity component solves

    (I - theta dt V) u = b,   (V u)_i = - sum_j K_ij (u_i - u_j)

with V the Morris operator (K_ij of ``viscosity.morris1997``), theta = 1/2 in the predictor and 1 in
the corrector. Scaled by the particle mass the system is symmetric positive definite: preconditioned
CG, or BiCGSTAB when the mirrored wall velocities are functions of the unknowns (``implicit_walls``).
Implemented by lavastruct/solve/linear.py:ViscousSolver over the kernels of lavastruct/sph/viscous_implicit.py:
assemble_viscous (rows, wall terms, Jacobi preconditioner), apply_assembled (apply_assembled_blocks on CUDA) or
apply_matrix_free (the product), cg_* / bicg_* (the iterations), cg_record, and wall_mirror_assemble /
wall_mirror_apply for implicit walls; the initial guesses extrapolated in time (solver.linear.extrapolate) by
lavastruct/solve/initial_guess.py: guess_extrapolate_time (predictor), guess_extrapolate_half (corrector); the
two-level preconditioner (solver.linear.preconditioner = "two_level", lavastruct/solve/coarse.py) by
lavastruct/sph/two_level.py: coarse_restrict / coarse_product / coarse_prolong in the iterations,
coarse_mirror_index / coarse_assemble at its refreshes.
"""

from __future__ import annotations

from ...effects import Effect, FieldSpec, implicit_walls


def _implicit_kernels(scene) -> tuple[str, ...]:
    lin = scene.solver.linear
    # apply_assembled*: apply_assembled_blocks on CUDA (the reductions summed over blocks)
    out = ("assemble_viscous", "apply_assembled*" if lin.operator == "assembled" else "apply_matrix_free")
    if lin.warm_start and lin.extrapolate:
        out += ("guess_extrapolate_time", "guess_extrapolate_half")
    if lin.preconditioner == "two_level":
        out += ("coarse_*",)
    if implicit_walls(scene):
        return out + ("wall_mirror_assemble", "wall_mirror_apply", "bicg_*", "cg_record")
    return out + ("cg_*",)


EFFECT = Effect("viscosity.implicit_zago2018", "Zago et al. 2018, J. Comput. Phys. 375:854 (semi-implicit scheme)",
                ("x", "v", "rho", "mu", "mass"), ("v",), lambda sc: _implicit_kernels(sc),
                (FieldSpec("cg_r", "vec3", "kg m/s", "(N,)", "CG residual"),
                 FieldSpec("cg_z", "vec3", "m/s", "(N,)", "preconditioned residual"),
                 FieldSpec("cg_p", "vec3", "m/s", "(N,)", "search direction"),
                 FieldSpec("cg_Ap", "vec3", "kg m/s", "(N,)", "operator times search direction"),
                 FieldSpec("cg_b", "vec3", "kg m/s", "(N,)", "right-hand side")),
                active=lambda sc: sc.solver.scheme in ("semi_implicit", "auto"))
