"""Build-time geometry kernels (run once while building a model)."""

import warp as wp


@wp.kernel
def mesh_signed_distance(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), max_dist: float,
                         out: wp.array(dtype=float)):
    """Signed distance [m] from each point to a closed mesh, negative inside. The sign is the
    mesh's winding number (Barill et al. 2018, fast winding numbers; threshold 1/2): the sign of
    the closest face's normal was wrong at points equidistant from two faces and next to the
    sliver triangles of a revolved mesh (69 of the 112 mid-layer particles of a 3 dp thick
    tube bottom were taken as outside, and the fluid above fell through the holes at 0.87 g)."""
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, pts[i], max_dist)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        out[i] = q.sign * wp.length(pts[i] - cp)
    else:
        out[i] = max_dist
