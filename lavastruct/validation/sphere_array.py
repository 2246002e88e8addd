"""A sphere in a fully periodic cube: a simple cubic array (Hasimoto 1959, J. Fluid Mech. 5:317),
fixed with the fluid driven through it (benchmarks/sphere_drag_periodic.py) or free and settling
(tests/test_coupling.py). In both the drag is D = 6 pi mu a K U with K = ``hasimoto_K(phi)`` and
U the superficial velocity of the fluid relative to the sphere.
"""

from __future__ import annotations

import numpy as np

from .analytic import hasimoto_K


def periodic_sphere_scene(dp: float, a: float, L: float, nu: float, rho_s: float, mode: str, gravity,
                          c0: float, external_force=(0.0, 0.0, 0.0), solver=None, rho_f: float = 1000.0) -> dict:
    """Scene dict: the sphere (geometry/sphere_unit.stl scaled to radius a [m], density rho_s
    [kg/m^3], mode "fixed" or "free", constant external_force [N]) at the centre of a periodic
    cube of side L [m] filled with fluid at rest (no hydrostatic start: no axis is walled),
    semi-implicit, constant nu [m^2/s]; ``solver`` adds solver keys."""
    return {"name": "sphere_array", "gravity": list(gravity),
            "domain": {"lo": [0, 0, 0], "hi": [L, L, L], "periodic": ["x", "y", "z"]},
            "solver": {"dp": dp, "t_end": 10.0, "c0": c0, "scheme": "semi_implicit", **(solver or {})},
            "material": {"density": rho_f, "viscosity": {"law": "constant", "nu": nu}},
            "fluid": [{"type": "box", "lo": [0, 0, 0], "hi": [L, L, L], "hydrostatic": False}],
            "body": [{"name": "sphere", "type": "mesh", "file": "sphere_unit.stl", "scale": a,
                      "position": [L / 2] * 3, "density": rho_s, "mode": mode,
                      "external_force": list(external_force)}],
            "coupling": {"static_shapes": False, "substeps": 1}}


def drag_factor(a: float, L: float) -> float:
    """K of the array, phi = 4/3 pi a^3 / L^3."""
    return hasimoto_K(4 / 3 * np.pi * a**3 / L**3)


def superficial_velocity(sim, L: float, axis: int, v_body: float = 0.0) -> float:
    """U = (fluid volume / L^3) (mean fluid velocity - body velocity) along ``axis`` [m/s]
    (a host sync: reads the fluid velocities)."""
    nf, dp = sim.model.n_fluid, sim.model.dp
    return nf * dp**3 / L**3 * (float(sim.state.v.numpy()[:nf, axis].mean()) - v_body)
