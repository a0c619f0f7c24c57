"""Pinhole depth camera: one ray per pixel against a wp.Mesh (scene synthesis, warpgrasp.scene.synthetic)."""

import warp as wp


@wp.kernel(enable_backward=False)
def ray_cast_kernel(
    mesh: wp.uint64,
    origin: wp.vec3,
    rot: wp.mat33,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    max_t: float,
    # outputs
    depth_out: wp.array2d(dtype=float),
    face_out: wp.array2d(dtype=int),
    normal_out: wp.array2d(dtype=wp.vec3),
):
    """One ray per pixel (v, u) through the pixel centre. Launch dim (H, W).

    mesh: wp.Mesh id of the scene (world frame, m); origin: camera position (world, m); rot: camera-to-world
    rotation (OpenCV camera: x right, y down, z forward); fx, fy, cx, cy: intrinsics (pixels); max_t: ray length (m).
    depth_out float [H, W]: camera z of the first hit (m; 0: no hit); face_out int [H, W]: hit triangle (-1: none);
    normal_out vec3 [H, W]: unit face normal of the hit turned toward the camera (0: no hit).
    """
    v, u = wp.tid()
    d_cam = wp.vec3((float(u) + 0.5 - cx) / fx, (float(v) + 0.5 - cy) / fy, 1.0)
    d_len = wp.length(d_cam)
    d = rot * (d_cam / d_len)
    q = wp.mesh_query_ray(mesh, origin, d, max_t)
    if q.result:
        depth_out[v, u] = q.t / d_len
        face_out[v, u] = q.face
        n = wp.normalize(q.normal)
        if wp.dot(n, d) > 0.0:
            n = -n
        normal_out[v, u] = n
    else:
        depth_out[v, u] = 0.0
        face_out[v, u] = -1
        normal_out[v, u] = wp.vec3(0.0)


def ray_cast(mesh: wp.Mesh, origin: wp.vec3, rot: wp.mat33, fx: float, fy: float, cx: float, cy: float,
             max_t: float, depth_out: wp.array2d, face_out: wp.array2d, normal_out: wp.array2d) -> None:
    """Launch `ray_cast_kernel` over the image (H, W = depth_out.shape) on depth_out's device (arguments above)."""
    wp.launch(ray_cast_kernel, dim=depth_out.shape, device=depth_out.device,
              inputs=[mesh.id, origin, rot, float(fx), float(fy), float(cx), float(cy), float(max_t)],
              outputs=[depth_out, face_out, normal_out])
