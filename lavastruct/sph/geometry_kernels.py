"""Build-time geometry kernels (run once while building a model)."""

import warp as wp


@wp.kernel
def mesh_signed_distance(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), max_dist: float,
                         out: wp.array(dtype=float)):
    """Signed distance [m] from each point to a closed mesh, negative inside (winding sign)."""
    i = wp.tid()
    q = wp.mesh_query_point_sign_normal(mesh, pts[i], max_dist)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        out[i] = q.sign * wp.length(pts[i] - cp)
    else:
        out[i] = max_dist
