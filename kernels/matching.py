"""Per-step correspondence queries (off the tape): nearest object points of hand samples, contact selection.

Their outputs are constants of the energies that follow (point-to-plane, normal alignment, force closure,
hand -> object barrier), so these kernels are launched with record_tape=False and built without adjoints.
"""

import warp as wp

from .field import ObjectField, field_closest
from .geometry import SurfaceHit, object_closest


@wp.func
def store_match(
    hit: SurfaceHit,
    x: wp.vec3,
    max_dist: float,
    b: int,
    i: int,
    # outputs
    closest_out: wp.array2d(dtype=wp.vec3),
    normal_out: wp.array2d(dtype=wp.vec3),
    dist_out: wp.array2d(dtype=float),
):
    """Write one correspondence: the hit, or for no hit y = x, n^y = 0 (unmatched: the energies skip it) and
    d = max_dist. Every matching kernel (BVH or field) ends here."""
    if hit.found != 0:
        closest_out[b, i] = hit.point
        normal_out[b, i] = hit.normal
        dist_out[b, i] = hit.distance
    else:
        closest_out[b, i] = x
        normal_out[b, i] = wp.vec3(0.0)
        dist_out[b, i] = max_dist


@wp.kernel(enable_backward=False)
def match_points_kernel(
    mesh: wp.uint64,
    sign_method: int,
    max_dist: float,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    closest_out: wp.array2d(dtype=wp.vec3),
    normal_out: wp.array2d(dtype=wp.vec3),
    dist_out: wp.array2d(dtype=float),
):
    """Nearest object point y, its outward normal n^y and the signed distance d of hand points x.

    Launch dim (B, P); points, closest_out, normal_out, dist_out [B, P]. A point with nothing within max_dist
    gets y = x, n^y = 0 and d = max_dist: a zero normal marks it unmatched and the energies skip it. For the
    collision barrier use max_dist >= the object extent, or deeply penetrating points go unmatched.
    """
    b, i = wp.tid()
    x = points[b, i]
    store_match(object_closest(mesh, sign_method, x, max_dist), x, max_dist, b, i, closest_out, normal_out, dist_out)


@wp.kernel(enable_backward=False)
def select_contacts_kernel(
    points: wp.array2d(dtype=wp.vec3),
    dist: wp.array2d(dtype=float),
    fraction: float,
    # outputs
    contact_idx_out: wp.array2d(dtype=int),
):
    """K force-closure contacts per grasp (DiPGrasp): farthest point sampling among the hand points nearest
    the object.

    Launch dim B; points, dist [B, P] (from match_points_kernel); contact_idx_out [B, K] indices into P.
    Candidates are the m = max(K, ceil(fraction * P)) points of smallest |d| (ties at the m-th value are all
    kept). FPS starts at the point of smallest |d| (first index on ties) and then adds the candidate farthest
    from those chosen. Cost: the quantile by bisection on the value (at most 80 counting passes over P), then
    O(K^2 P) for FPS; no scratch memory. Contacts repeat when fewer than K candidates exist.
    """
    b = wp.tid()
    P = points.shape[1]
    K = contact_idx_out.shape[1]
    m = wp.min(wp.max(int(wp.ceil(fraction * float(P))), K), P)

    # Start point and the bracket [lo, hi] of the m-th smallest |d|: count(|d| <= lo) < m <= count(|d| <= hi).
    best = int(0)
    hi = float(0.0)
    for i in range(P):
        a = wp.abs(dist[b, i])
        hi = wp.max(hi, a)
        if a < wp.abs(dist[b, best]):
            best = i
    lo = float(-1.0)
    for _it in range(80):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break  # lo and hi are adjacent floats: hi is the m-th value exactly
        count = int(0)
        for i in range(P):
            if wp.abs(dist[b, i]) <= mid:
                count += 1
        if count >= m:
            hi = mid
        else:
            lo = mid

    contact_idx_out[b, 0] = best
    for k in range(1, K):
        far = best
        far_d2 = float(-1.0)
        for i in range(P):
            if wp.abs(dist[b, i]) <= hi:
                x = points[b, i]
                d2 = float(1.0e30)
                for j in range(k):
                    d2 = wp.min(d2, wp.length_sq(x - points[b, contact_idx_out[b, j]]))
                if d2 > far_d2:
                    far_d2 = d2
                    far = i
        contact_idx_out[b, k] = far


@wp.kernel(enable_backward=False)
def weight_matches_kernel(
    point_weight: wp.array(dtype=float),
    # outputs
    normal_out: wp.array2d(dtype=wp.vec3),
    dist_out: wp.array2d(dtype=float),
):
    """Unmatch the samples the contact energies ignore (point_weight [P] == 0: the backs of the fingers):
    a zero normal skips them in every contact term and a huge distance keeps them out of contact selection.
    Launch dim (B, P); normal_out, dist_out [B, P] from match_points_kernel, edited in place."""
    b, i = wp.tid()
    if point_weight[i] == 0.0:
        normal_out[b, i] = wp.vec3(0.0)
        dist_out[b, i] = 1.0e10


@wp.func
def outside_box(x: wp.vec3, lo: wp.vec3, hi: wp.vec3, margin: float) -> bool:
    return (x[0] < lo[0] - margin or x[1] < lo[1] - margin or x[2] < lo[2] - margin
            or x[0] > hi[0] + margin or x[1] > hi[1] + margin or x[2] > hi[2] + margin)


@wp.kernel(enable_backward=False)
def match_near_points_kernel(
    mesh: wp.uint64,
    sign_method: int,
    max_dist: float,
    box_lo: wp.vec3,
    box_hi: wp.vec3,
    margin: float,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    closest_out: wp.array2d(dtype=wp.vec3),
    normal_out: wp.array2d(dtype=wp.vec3),
    dist_out: wp.array2d(dtype=float),
):
    """match_points_kernel for the collision barrier: points farther than `margin` outside the object's
    bounding box [box_lo, box_hi] cannot be within the barrier's reach, so they skip the BVH query and come
    back unmatched (zero normal). Launch dim (B, Q)."""
    b, i = wp.tid()
    x = points[b, i]
    hit = SurfaceHit()
    hit.found = 0  # unmatched unless queried and hit
    if not outside_box(x, box_lo, box_hi, margin):
        hit = object_closest(mesh, sign_method, x, max_dist)
    store_match(hit, x, max_dist, b, i, closest_out, normal_out, dist_out)


@wp.kernel(enable_backward=False)
def match_points_field_kernel(
    field: ObjectField,
    max_dist: float,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    closest_out: wp.array2d(dtype=wp.vec3),
    normal_out: wp.array2d(dtype=wp.vec3),
    dist_out: wp.array2d(dtype=float),
):
    """match_points_kernel read from an object field (kernels.field) instead of the BVH; same outputs and the
    same convention for unmatched points. Launch dim (B, P)."""
    b, i = wp.tid()
    x = points[b, i]
    store_match(field_closest(field, x, max_dist), x, max_dist, b, i, closest_out, normal_out, dist_out)


@wp.kernel(enable_backward=False)
def match_near_points_field_kernel(
    field: ObjectField,
    max_dist: float,
    box_lo: wp.vec3,
    box_hi: wp.vec3,
    margin: float,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    closest_out: wp.array2d(dtype=wp.vec3),
    normal_out: wp.array2d(dtype=wp.vec3),
    dist_out: wp.array2d(dtype=float),
):
    """match_near_points_kernel read from an object field. Launch dim (B, Q)."""
    b, i = wp.tid()
    x = points[b, i]
    hit = SurfaceHit()
    hit.found = 0  # unmatched unless queried and hit
    if not outside_box(x, box_lo, box_hi, margin):
        hit = field_closest(field, x, max_dist)
    store_match(hit, x, max_dist, b, i, closest_out, normal_out, dist_out)


# ------------------------------------------------------------------------------------------------- launchers
def _box(obj):
    return wp.vec3(*obj.bbox_min.astype("float32")), wp.vec3(*obj.bbox_max.astype("float32"))


def _match_points(obj, field, max_dist, points, closest_out, normal_out, dist_out):
    if field is not None:
        kernel, head = match_points_field_kernel, [field, max_dist]
    else:
        kernel, head = match_points_kernel, [obj.mesh.id, obj.sign_method, max_dist]
    wp.launch(kernel, dim=points.shape, device=points.device, inputs=[*head, points],
              outputs=[closest_out, normal_out, dist_out], record_tape=False)


def match_surface(obj, max_dist, nearest_fraction, point_weight, points, closest_out, normal_out, dist_out,
                  contact_idx_out, field=None):
    """Surface correspondences of the contact energies (off the tape): nearest object points of hand surface
    points [B, P] (match_points_kernel), the backs of the fingers unmatched (point_weight [P] == 0), and the
    force-closure contacts [B, K] (select_contacts_kernel). field: an ObjectField of obj to read instead of
    its BVH (None: the BVH)."""
    B, P = points.shape
    _match_points(obj, field, max_dist, points, closest_out, normal_out, dist_out)
    wp.launch(weight_matches_kernel, dim=(B, P), device=points.device, inputs=[point_weight],
              outputs=[normal_out, dist_out], record_tape=False)
    wp.launch(select_contacts_kernel, dim=B, device=points.device, inputs=[points, dist_out, nearest_fraction],
              outputs=[contact_idx_out], record_tape=False)


def match_near(obj, max_dist, margin, points, closest_out, normal_out, dist_out, field=None):
    """match_near_points_kernel of points [B, Q] against obj, skipping points `margin` outside its box
    (field: read an ObjectField of obj instead of its BVH)."""
    lo, hi = _box(obj)
    if field is not None:
        kernel, head = match_near_points_field_kernel, [field, max_dist]
    else:
        kernel, head = match_near_points_kernel, [obj.mesh.id, obj.sign_method, max_dist]
    wp.launch(kernel, dim=points.shape, device=points.device, inputs=[*head, lo, hi, margin, points],
              outputs=[closest_out, normal_out, dist_out], record_tape=False)


def match_all(obj, max_dist, points, closest_out, normal_out, dist_out, field=None):
    """match_points_kernel of points [B, Q] against obj (every point queried; field: an ObjectField instead of
    the BVH)."""
    _match_points(obj, field, max_dist, points, closest_out, normal_out, dist_out)
