"""Signed-distance queries: object BVH (mesh or surfel cloud) and hand collision primitives."""

import warp as wp

SIGN_NORMAL = wp.constant(0)
SIGN_WINDING = wp.constant(1)
SIGN_CLOUD = wp.constant(2)

SHAPE_BOX = wp.constant(0)
SHAPE_SPHERE = wp.constant(1)
SHAPE_CAPSULE = wp.constant(2)
SHAPE_CYLINDER = wp.constant(3)
SHAPE_MESH = wp.constant(4)


@wp.struct
class SurfaceHit:
    found: int  # 0 when nothing lies within max_dist
    point: wp.vec3  # closest surface point, m
    normal: wp.vec3  # outward unit normal there
    distance: float  # signed distance of the query, m, negative inside


@wp.func
def object_closest(mesh: wp.uint64, sign_method: int, x: wp.vec3, max_dist: float) -> SurfaceHit:
    """Closest point on the object surface to x, with outward normal and signed distance.

    Sign: SIGN_NORMAL (watertight mesh, angle-weighted normals), SIGN_WINDING (open mesh, winding number),
    SIGN_CLOUD (surfels: the side of the nearest point's normal).
    """
    hit = SurfaceHit()
    hit.found = 0
    hit.distance = max_dist
    face = int(0)
    u = float(0.0)
    v = float(0.0)
    sign = float(1.0)
    ok = bool(False)
    if sign_method == SIGN_NORMAL:
        q = wp.mesh_query_point_sign_normal(mesh, x, max_dist)
        ok = q.result
        face = q.face
        u = q.u
        v = q.v
        sign = q.sign
    elif sign_method == SIGN_WINDING:
        q = wp.mesh_query_point_sign_winding_number(mesh, x, max_dist)
        ok = q.result
        face = q.face
        u = q.u
        v = q.v
        sign = q.sign
    else:
        q = wp.mesh_query_point_no_sign(mesh, x, max_dist)
        ok = q.result
        face = q.face
        u = q.u
        v = q.v
    if ok:
        c = wp.mesh_eval_position(mesh, face, u, v)
        fn = wp.mesh_eval_face_normal(mesh, face)
        d = x - c
        dist = wp.length(d)
        if sign_method == SIGN_CLOUD:
            sign = wp.where(wp.dot(d, fn) < 0.0, -1.0, 1.0)
        n = fn
        if dist > 1.0e-7:
            n = d / dist * sign
        hit.found = 1
        hit.point = c
        hit.normal = n
        hit.distance = dist * sign
    return hit


@wp.func
def box_sdf(p: wp.vec3, h: wp.vec3) -> float:
    q = wp.vec3(wp.abs(p[0]) - h[0], wp.abs(p[1]) - h[1], wp.abs(p[2]) - h[2])
    outside = wp.length(wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0)))
    inside = wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
    return outside + inside


@wp.func
def capsule_sdf(p: wp.vec3, r: float, h: float) -> float:
    z = wp.clamp(p[2], -h, h)
    return wp.length(p - wp.vec3(0.0, 0.0, z)) - r


@wp.func
def cylinder_sdf(p: wp.vec3, r: float, h: float) -> float:
    dx = wp.sqrt(p[0] * p[0] + p[1] * p[1]) - r
    dz = wp.abs(p[2]) - h
    outside = wp.length(wp.vec2(wp.max(dx, 0.0), wp.max(dz, 0.0)))
    return wp.min(wp.max(dx, dz), 0.0) + outside


@wp.func
def side(x: float) -> float:
    """-1 for x < 0, else +1."""
    return wp.where(x < 0.0, -1.0, 1.0)


@wp.func
def primitive_sdf_normal(kind: int, size: wp.vec3, p: wp.vec3) -> wp.vec4:
    """(signed distance, its gradient) of p (shape frame) to a box, sphere, capsule or cylinder: the analytic
    gradients of box_sdf, capsule_sdf, cylinder_sdf and the sphere's |p| - r (zero where a distance vanishes)."""
    if kind == SHAPE_BOX:
        q = wp.vec3(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
        m = wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0))
        outside = wp.length(m)
        inside = wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
        n = wp.vec3(0.0)
        if outside > 0.0:
            n = wp.cw_mul(wp.vec3(side(p[0]), side(p[1]), side(p[2])), m) / outside
        elif q[0] >= q[1] and q[0] >= q[2]:
            n = wp.vec3(side(p[0]), 0.0, 0.0)
        elif q[1] >= q[2]:
            n = wp.vec3(0.0, side(p[1]), 0.0)
        else:
            n = wp.vec3(0.0, 0.0, side(p[2]))
        return wp.vec4(outside + inside, n[0], n[1], n[2])
    v = p
    if kind == SHAPE_CAPSULE:
        v = p - wp.vec3(0.0, 0.0, wp.clamp(p[2], -size[1], size[1]))
    if kind == SHAPE_SPHERE or kind == SHAPE_CAPSULE:
        lv = wp.length(v)
        n = wp.vec3(0.0)
        if lv > 0.0:
            n = v / lv
        return wp.vec4(lv - size[0], n[0], n[1], n[2])
    # cylinder
    rho = wp.sqrt(p[0] * p[0] + p[1] * p[1])
    u = wp.vec3(0.0)
    if rho > 0.0:
        u = wp.vec3(p[0] / rho, p[1] / rho, 0.0)
    axis = wp.vec3(0.0, 0.0, side(p[2]))
    dx = rho - size[0]
    dz = wp.abs(p[2]) - size[1]
    a = wp.max(dx, 0.0)
    c = wp.max(dz, 0.0)
    outside = wp.sqrt(a * a + c * c)
    n = wp.vec3(0.0)
    if outside > 0.0:
        n = (a / outside) * u + (c / outside) * axis
    elif dx > dz:
        n = u
    else:
        n = axis
    return wp.vec4(wp.min(wp.max(dx, dz), 0.0) + outside, n[0], n[1], n[2])


@wp.func
def shape_sdf(kind: int, size: wp.vec3, mesh: wp.uint64, p: wp.vec3, max_dist: float) -> float:
    """Signed distance of p (shape frame) to one hand collision shape; meshes beyond max_dist give max_dist."""
    if kind == SHAPE_BOX:
        return box_sdf(p, size)
    if kind == SHAPE_SPHERE:
        return wp.length(p) - size[0]
    if kind == SHAPE_CAPSULE:
        return capsule_sdf(p, size[0], size[1])
    if kind == SHAPE_CYLINDER:
        return cylinder_sdf(p, size[0], size[1])
    q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        return wp.length(p - c) * q.sign
    return max_dist


@wp.kernel
def object_closest_kernel(
    mesh: wp.uint64,
    sign_method: int,
    max_dist: float,
    points: wp.array(dtype=wp.vec3),
    # outputs
    closest_out: wp.array(dtype=wp.vec3),
    normal_out: wp.array(dtype=wp.vec3),
    distance_out: wp.array(dtype=float),
):
    """Closest object points of query points [N] (for tests, viewers and culling)."""
    i = wp.tid()
    hit = object_closest(mesh, sign_method, points[i], max_dist)
    closest_out[i] = hit.point
    normal_out[i] = hit.normal
    distance_out[i] = hit.distance
