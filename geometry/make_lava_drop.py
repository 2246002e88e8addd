"""Nozzle of the lava_drop scene: lava dropping from a funnel (the source's "Simulation of lava
dropping", which it says only the semi-implicit scheme can show at realistic viscosity).

The funnel is the solid of revolution of a closed wall profile (a ring, watertight by
construction): inner cone from the nozzle radius R0 at the outlet (z = 0) to R1 at the top
(z = HEIGHT), wall WALL thick (horizontally). The lava fills the cone up to FILL. Both are
placed with the outlet centre at OUTLET. Writes beside this script:
  funnel.stl        the funnel (boundary mesh)
  funnel_lava.stl   the lava in it (fluid region mesh)
Run: python3 geometry/make_lava_drop.py
"""

from pathlib import Path

import numpy as np
import trimesh

R0 = 0.03        # nozzle (outlet) radius [m]
R1 = 0.12        # top inner radius [m]
HEIGHT = 0.15    # funnel height [m]
WALL = 0.05      # horizontal wall thickness [m] (>= 2 lattice layers at the coarse dp = 0.015 m)
FILL = 0.13      # lava level above the outlet [m]
OUTLET = np.array([0.25, 0.25, 0.35])
SECTIONS = 64


def radius_at(z):
    return R0 + (R1 - R0) * z / HEIGHT


def main():
    here = Path(__file__).parent
    wall = np.array([[R0, 0.0], [R0 + WALL, 0.0], [R1 + WALL, HEIGHT], [R1, HEIGHT], [R0, 0.0]])
    funnel = trimesh.creation.revolve(wall, sections=SECTIONS)
    lava_profile = np.array([[0.0, 0.0], [R0, 0.0], [radius_at(FILL), FILL], [0.0, FILL]])
    lava = trimesh.creation.revolve(lava_profile, sections=SECTIONS)
    for name, mesh in (("funnel.stl", funnel), ("funnel_lava.stl", lava)):
        mesh = mesh.copy()
        mesh.apply_translation(OUTLET)
        if mesh.volume < 0:
            mesh.invert()
        assert mesh.is_watertight, name
        mesh.export(here / name)
        lo, hi = mesh.bounds
        print(f"{name}: {len(mesh.faces)} faces, bounds {np.round(lo, 3)} .. {np.round(hi, 3)}, volume {mesh.volume:.5f} m^3")


if __name__ == "__main__":
    main()
