"""Solids of a scene as signed-distance functions (numpy, negative inside the solid).

Primitives (box, tank, plane, incline) have exact distance functions; meshes (loaded with
trimesh) use Warp's BVH point query with winding-number sign, evaluated once at build
time. Boundary particles are the lattice points inside a solid within ``layers * dp`` of
its surface; every other lattice point outside the solids may be fluid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError


def box_sdf(pts: np.ndarray, lo, hi) -> np.ndarray:
    """Signed distance to an axis-aligned box (negative inside)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    e = 0.5 * (hi - lo)
    q = np.abs(pts - c) - e
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


@dataclass
class Solid:
    kind: str
    velocity: np.ndarray
    params: dict

    def sdf(self, pts: np.ndarray) -> np.ndarray:
        p = self.params
        if self.kind == "box":
            return box_sdf(pts, p["lo"], p["hi"])
        if self.kind == "tank":
            lo, hi, t = np.array(p["lo"], float), np.array(p["hi"], float), p["thickness"]
            big = 1e6
            outer_lo, outer_hi = lo - t, hi + t
            cav_lo, cav_hi = lo.copy(), hi.copy()
            for face in p["open_faces"]:
                k = "xyz".index(face[1])
                if face[0] == "-":
                    outer_lo[k] = lo[k]
                    cav_lo[k] = lo[k] - big
                else:
                    outer_hi[k] = hi[k]
                    cav_hi[k] = hi[k] + big
            return np.maximum(box_sdf(pts, outer_lo, outer_hi), -box_sdf(pts, cav_lo, cav_hi))
        if self.kind in ("plane", "incline"):
            n = p["normal"]
            return (pts - p["point"]) @ n
        if self.kind == "mesh":
            return mesh_sdf(p["vertices"], p["faces"], pts)
        raise ValueError(self.kind)


def load_mesh(path: str, scale: float, translate, key: str):
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as e:  # trimesh raises many types for bad files
        raise SceneError(f"{key}: cannot read mesh {path!r}: {e}")
    if len(mesh.faces) == 0:
        raise SceneError(f"{key}: mesh {path!r} has no triangles")
    if not mesh.is_watertight:
        raise SceneError(f"{key}: mesh {path!r} is not closed (watertight); its inside is undefined")
    v = np.asarray(mesh.vertices, float) * scale + np.asarray(translate, float)
    return v, np.asarray(mesh.faces, np.int32)


#: mesh_sdf queries the mesh only within this fraction of its bounding box's largest side around the box
MESH_SDF_PAD = 0.05


def mesh_sdf(vertices: np.ndarray, faces: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Signed distance to a closed triangle mesh, negative inside (a Warp BVH query with the winding number, on
    CUDA where present). Exact within MESH_SDF_PAD x the largest side of the mesh's bounding box around that box;
    farther out, the distance to the box, a lower bound of the distance to the mesh, positive and above the pad,
    so the sign is exact everywhere. Every caller reads only signs there (build/particles.py: which lattice point
    is fluid, boundary within layers x dp inside, wall normals from differences dp / 10 apart at boundary
    particles; build/bodies.py: the same inside a body; scene/loader.py: probes inside a solid). Queries of a
    small mesh in a large lattice drop by the ratio of volumes: the crucible at dp 0.004 built in 72 s on a
    2-core CPU, 65 s of them in this function, before."""
    import warp as wp

    from ..sph.geometry_kernels import mesh_signed_distance

    pts = np.asarray(pts, float)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    pad = MESH_SDF_PAD * float((hi - lo).max())
    out = box_sdf(pts, lo, hi)
    near = np.nonzero(out <= pad)[0]
    if near.size == 0:
        return out
    dev = wp.get_preferred_device()  # CUDA where present (the GPU bundle carries no CPU compiler)
    mesh = wp.Mesh(points=wp.array(vertices.astype(np.float32), dtype=wp.vec3, device=dev),
                   indices=wp.array(faces.astype(np.int32).ravel(), dtype=wp.int32, device=dev),
                   support_winding_number=True)
    p = wp.array(pts[near].astype(np.float32), dtype=wp.vec3, device=dev)
    d = wp.zeros(near.size, dtype=float, device=dev)
    wp.launch(mesh_signed_distance, dim=near.size, inputs=[mesh.id, p, 1.0e6], outputs=[d], device=dev)
    out[near] = d.numpy().astype(float)
    return out


def solid_from_config(b, key: str, dp: float, layers: int) -> Solid:
    vel = np.asarray(b.velocity, float)
    if b.type == "box":
        return Solid("box", vel, dict(lo=b.lo, hi=b.hi))
    if b.type == "tank":
        return Solid("tank", vel, dict(lo=b.lo, hi=b.hi, thickness=layers * dp, open_faces=list(b.open_faces)))
    if b.type == "plane":
        n = np.asarray(b.normal, float)
        return Solid("plane", vel, dict(point=np.asarray(b.point, float), normal=n / np.linalg.norm(n)))
    if b.type == "incline":
        th = math.radians(b.angle)
        n = (np.array([math.sin(th), 0.0, math.cos(th)]) if b.axis == "y"
             else np.array([0.0, math.sin(th), math.cos(th)]))
        return Solid("incline", vel, dict(point=np.asarray(b.point, float), normal=n))
    if b.type == "mesh":
        v, f = load_mesh(b.file, b.scale, b.translate, key + ".file")
        return Solid("mesh", vel, dict(vertices=v, faces=f))
    raise SceneError(f"{key}.type: unknown boundary type {b.type!r}")
