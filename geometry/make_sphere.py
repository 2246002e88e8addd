"""Unit sphere (radius 1 m, centred at the origin) used by tests (scale it with `scale`)."""

from pathlib import Path

import trimesh

if __name__ == "__main__":
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    out = Path(__file__).with_name("sphere_unit.stl")
    mesh.export(out)
    print(out, len(mesh.faces), "faces, watertight:", mesh.is_watertight)
