"""Meshes of the rigid bodies of the shipped scenes (run: python3 geometry/make_bodies.py).

tile_brick.stl  a 0.1 m brick with 5 mm chamfered edges (convex hull of the chamfer corners),
                origin at its centre: the wall tiles of scenarios/wall_impact.toml
boulder.stl     a lava-rock boulder, about 0.12 m: an icosphere (2 subdivisions) with a fixed
                radial perturbation (seeded), scaled 1 : 0.8 : 0.7, origin at its centre:
                scenarios/floating_block.toml
Both are closed (watertight) and well under 1 MB.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def chamfered_box(size, c):
    e = np.asarray(size, float) / 2
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                s = np.array([sx, sy, sz])
                for k in range(3):  # each corner cut back by c along the two other axes
                    p = s * e
                    for j in range(3):
                        if j != k:
                            p[j] -= s[j] * c
                    pts.append(p)
    return trimesh.convex.convex_hull(np.array(pts))


def boulder(radius=0.06, seed=7):
    m = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    rng = np.random.default_rng(seed)
    r = 1.0 + 0.08 * rng.standard_normal(len(m.vertices))
    v = m.vertices * r[:, None] * np.array([1.0, 0.8, 0.7])
    out = trimesh.convex.convex_hull(v)  # convex: closed, and stable to sample
    out.vertices -= out.center_mass
    return out


def main():
    tile = chamfered_box([0.1, 0.1, 0.1], 0.005)
    rock = boulder()
    for name, m in (("tile_brick.stl", tile), ("boulder.stl", rock)):
        assert m.is_watertight and m.volume > 0
        m.export(HERE / name)
        print(f"{name}: {len(m.faces)} faces, volume {m.volume:.6g} m^3, extents {np.round(m.extents, 4)}")


if __name__ == "__main__":
    main()
