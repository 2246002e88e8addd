"""Crucible of the crucible_incline scene (GPUSPH lava test: lava released from a crucible onto an
inclined plane; the plane itself is the scene's `incline` boundary, no mesh).

The crucible is a cylindrical cup (solid of revolution of its wall profile, watertight by
construction) lying tilted with its mouth facing down-slope (+y), so that the lava filling it
pours out onto the plane. Writes, beside this script:
  crucible.stl       the cup (boundary mesh), wall 0.05 m thick so that it still holds 2 lattice
                     layers when the scene runs coarse (dp = 0.02 m)
  crucible_lava.stl  the cup's inner volume (fluid region mesh)
Dimensions [m]: inner radius R_I, inner depth DEPTH; the cup axis is tilted TILT degrees from
the vertical about the x axis, bottom up-slope; mouth centre at MOUTH.
Run: python3 geometry/make_crucible_incline.py
"""

from pathlib import Path

import numpy as np
import trimesh

R_I = 0.11       # inner radius
DEPTH = 0.28     # inner depth (bottom to mouth)
WALL = 0.05      # wall and bottom thickness
TILT = 95.0      # axis tilt from the vertical [deg]; > 90: the mouth points slightly down
MOUTH = np.array([0.40, 0.36, 0.36])  # centre of the mouth disc (x, y, z)
SECTIONS = 64


def cup_profile():
    """(r, z) of the cup wall, closed polygon touching the axis at both ends; bottom outside at
    z = -WALL, inside bottom at 0, mouth at z = DEPTH."""
    return np.array([[0.0, -WALL], [R_I + WALL, -WALL], [R_I + WALL, DEPTH], [R_I, DEPTH], [R_I, 0.0], [0.0, 0.0]])


def placed(mesh):
    """Axis from +z to the tilted direction (mouth toward +y), mouth centre to MOUTH."""
    m = mesh.copy()
    m.apply_translation([0.0, 0.0, -DEPTH])  # mouth centre at the origin
    rot = trimesh.transformations.rotation_matrix(np.radians(-TILT), [1.0, 0.0, 0.0])
    m.apply_transform(rot)
    m.apply_translation(MOUTH)
    return m


def main():
    here = Path(__file__).parent
    cup = trimesh.creation.revolve(cup_profile(), sections=SECTIONS)
    lava = trimesh.creation.cylinder(radius=R_I, height=DEPTH, sections=SECTIONS)
    lava.apply_translation([0.0, 0.0, DEPTH / 2])
    for name, mesh in (("crucible.stl", placed(cup)), ("crucible_lava.stl", placed(lava))):
        assert mesh.is_watertight, name
        mesh.export(here / name)
        lo, hi = mesh.bounds
        print(f"{name}: {len(mesh.faces)} faces, bounds {np.round(lo, 3)} .. {np.round(hi, 3)}, volume {mesh.volume:.5f} m^3")


if __name__ == "__main__":
    main()
