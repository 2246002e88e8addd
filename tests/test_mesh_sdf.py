"""The mesh signed distance of the particle build (build/solids.py mesh_sdf) against a sphere's analytic one:
exact (the same float as querying every point) within the padded bounding box of the mesh, a positive lower
bound of the distance beyond it; and the shipped scenes with meshes build the same particles either way."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from lavastruct.build import solids
from lavastruct.build.particles import build_particles
from lavastruct.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]


def test_sphere_distance_exact_near_and_a_positive_lower_bound_far(monkeypatch):
    """An icosphere of radius 0.1 m (4 subdivisions: its faces lie within 1.2e-3 m of the sphere, the chord
    sagitta r (1 - cos(a / 2)) of its ~0.06 rad edges) in a cube of side 1 m. Near the box (within 5% of its
    0.2 m side) every value equals the uncut query's and |x| - r to 1.5e-3 m; farther out, the value is
    positive, above the pad, and at most |x| - r (a lower bound; the box's distance)."""
    r = 0.1
    m = trimesh.creation.icosphere(subdivisions=4, radius=r)
    v, f = np.asarray(m.vertices), np.asarray(m.faces, np.int32)
    pts = np.random.default_rng(5).uniform(-0.5, 0.5, (20000, 3))
    pts[:2000] *= 0.25  # some inside and near the surface
    d = solids.mesh_sdf(v, f, pts)
    exact = np.linalg.norm(pts, axis=1) - r
    lo, hi = v.min(0), v.max(0)
    pad = solids.MESH_SDF_PAD * (hi - lo).max()
    near = solids.box_sdf(pts, lo, hi) <= pad
    assert near.sum() > 1000 and (~near).sum() > 10000 and (exact[near] < 0).sum() > 500
    monkeypatch.setattr(solids, "MESH_SDF_PAD", 1e3)  # every point queried: the old behaviour
    full = solids.mesh_sdf(v, f, pts)
    assert np.array_equal(d[near], full[near])
    assert np.abs(d[near] - exact[near]).max() < 1.5e-3
    far = ~near
    assert np.all(d[far] > pad) and np.all(d[far] <= exact[far] + 1e-12)
    assert np.all(np.sign(d) == np.sign(full))


@pytest.mark.parametrize("scene,ov", [("crucible_incline.toml", ["solver.dp=0.02"]), ("lava_drop.toml",
                                                                                     ["solver.dp=0.02"])])
def test_scenes_with_meshes_build_the_same_particles(scene, ov, monkeypatch):
    """The lattice points outside the padded boxes are only ever read by sign, so the build is bit-identical
    with and without the cut (measured on every shipped scene at its default dp: identical)."""
    sc = load_scene(ROOT / "scenarios" / scene, overrides=ov)
    cut = build_particles(sc)
    monkeypatch.setattr(solids, "MESH_SDF_PAD", 1e3)
    full = build_particles(load_scene(ROOT / "scenarios" / scene, overrides=ov))
    names = [k for k, a in vars(full).items() if isinstance(a, np.ndarray)]
    assert "x" in names and len(full.x) > 1000
    for k in names:
        assert np.array_equal(getattr(cut, k), getattr(full, k)), k
