"""The hand's collision shapes as one Warp struct, and the link-culled loops over them that every kernel uses.

Shapes are sorted by link: the shapes of link l are shape_*[link_shape_start[l]:link_shape_start[l + 1]].
A query point first skips whole links whose posed bounding sphere (link_spheres_kernel, once per launch) is out of
reach, then single shapes whose bound sphere is, and only then evaluates a signed distance. accumulate_hand_shapes gives three kinds of value:

    SHAPES_BARRIER  weight * barrier(sdf, reach)        summed (collision barriers: differentiable)
    SHAPES_DEPTH    max(-sdf, 0)                        maxed  (final-check penetration depths)
    SHAPES_LINEAR   weight * relu(reach - sdf)          summed (GenDexGrasp's linear penetration energy)

shapes_with_gradient is the SHAPES_BARRIER / SHAPES_LINEAR loop that also writes its gradient (analytic SDF
gradients, hand_shape_distance_normal), so the search's barriers and E_pen skip the taped loop's replay in the
backward pass (kernels.energies.launch_object_hand_barrier / launch_self_collision_barrier,
kernels.contact_map.launch_object_hand_penetration).
"""

import warp as wp

from .barriers import barrier, barrier_slope
from .geometry import SHAPE_MESH, primitive_sdf_normal, shape_sdf

SHAPES_BARRIER = wp.constant(0)
SHAPES_DEPTH = wp.constant(1)
SHAPES_LINEAR = wp.constant(2)


@wp.struct
class HandShapes:
    """Collision shapes of a hand (HandModel.shapes). S shapes, L links; frames relative to their link."""

    shape_link: wp.array(dtype=int)  # [S] link of each shape
    shape_type: wp.array(dtype=int)  # [S] geometry.SHAPE_* (box, sphere, capsule, cylinder, mesh)
    shape_rot: wp.array(dtype=wp.mat33)  # [S] link frame -> shape frame
    shape_pos: wp.array(dtype=wp.vec3)  # [S] m
    shape_size: wp.array(dtype=wp.vec3)  # [S] box half extents; sphere (r, 0, 0); capsule / cylinder (r, half length, 0)
    shape_mesh: wp.array(dtype=wp.uint64)  # [S] wp.Mesh id of mesh shapes (0 otherwise), vertices in the shape frame
    shape_bound_radius: wp.array(dtype=float)  # [S] m, sphere about the shape centre holding the shape
    link_shape_start: wp.array(dtype=int)  # [L + 1] CSR offsets of each link's shapes
    link_bound_centre: wp.array(dtype=wp.vec3)  # [L] m, link frame: centre of a sphere holding the link's shapes
    link_bound_radius: wp.array(dtype=float)  # [L] m (-1 for links without shapes)
    link_pair_mask: wp.array2d(dtype=int)  # [L, L] 1 where link a's points are checked against link b's shapes
    # signed-distance grids of mesh shapes (shape frame; hand_model.mesh_shape_grids), read in place of the mesh's
    # BVH by the search's barriers; the final check's depths query the mesh wherever the grid cannot prove p outside
    shape_grid_start: wp.array(dtype=int)  # [S] offset of the shape's nodes in grid_values (-1: no grid)
    shape_grid_dims: wp.array(dtype=wp.vec3i)  # [S] nodes along x, y, z
    shape_grid_origin: wp.array(dtype=wp.vec3)  # [S] m, shape frame, node (0, 0, 0)
    shape_grid_inv_h: wp.array(dtype=float)  # [S] 1 / spacing, 1/m
    shape_grid_proof: wp.array(dtype=int)  # [S] 1: closed mesh: its grid may prove points outside (check depths),
    # and its side comes from ray parity (mesh_closest_point)
    grid_values: wp.array(dtype=wp.vec4)  # every grid's nodes (d m, outward normal), x-major


@wp.func
def mesh_closest_point(mesh: wp.uint64, p: wp.vec3, max_dist: float, closed: int) -> wp.vec4:
    """Closest point on a shape mesh to p (xyz, shape frame) and the side of p (w: +1 outside, -1 inside,
    0 when nothing lies within max_dist). The side of a closed mesh (closed != 0) comes from ray parity, of any
    other mesh from the winding number: the same side on closed meshes (0 of 960k points differ on the SVH,
    Panda and gym Shadow meshes, inside, outside and within 0.5 mm of the surface; bench/mesh_sides.py), for less
    work. Its custom adjoint is zero: the closest point is a constant."""
    if closed != 0:
        q = wp.mesh_query_point_sign_parity(mesh, p, max_dist)
        if q.result:
            c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
            return wp.vec4(c[0], c[1], c[2], q.sign)
        return wp.vec4(0.0)
    q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        return wp.vec4(c[0], c[1], c[2], q.sign)
    return wp.vec4(0.0)


@wp.func_grad(mesh_closest_point)
def adj_mesh_closest_point(mesh: wp.uint64, p: wp.vec3, max_dist: float, closed: int, adj_ret: wp.vec4):
    # Stop the gradient: d = sign |p - c| with c fixed has the exact SDF gradient sign (p - c) / |p - c|.
    pass


@wp.func
def grid_closest_point(values: wp.array(dtype=wp.vec4), start: int, dims: wp.vec3i, origin: wp.vec3, inv_h: float,
                       p: wp.vec3) -> wp.vec4:
    """Closest point (xyz, shape frame) and side (w: +1 outside, -1 inside) of p from a shape's distance grid:
    trilinear d and n, closest point p - d n; w = 0 when p lies outside the grid. Zero adjoint, as the mesh
    query's: with the point held constant, d = side |p - c| has the gradient n."""
    u = (p - origin) * inv_h
    if not (u[0] >= 0.0 and u[1] >= 0.0 and u[2] >= 0.0 and u[0] <= float(dims[0] - 1)
            and u[1] <= float(dims[1] - 1) and u[2] <= float(dims[2] - 1)):
        return wp.vec4(0.0)
    i = wp.min(int(wp.floor(u[0])), dims[0] - 2)
    j = wp.min(int(wp.floor(u[1])), dims[1] - 2)
    k = wp.min(int(wp.floor(u[2])), dims[2] - 2)
    fx = u[0] - float(i)
    fy = u[1] - float(j)
    fz = u[2] - float(k)
    sy = dims[2]
    sx = dims[1] * dims[2]
    n0 = start + i * sx + j * sy + k
    c00 = values[n0] * (1.0 - fx) + values[n0 + sx] * fx
    c10 = values[n0 + sy] * (1.0 - fx) + values[n0 + sx + sy] * fx
    c01 = values[n0 + 1] * (1.0 - fx) + values[n0 + sx + 1] * fx
    c11 = values[n0 + sy + 1] * (1.0 - fx) + values[n0 + sx + sy + 1] * fx
    v = (c00 * (1.0 - fy) + c10 * fy) * (1.0 - fz) + (c01 * (1.0 - fy) + c11 * fy) * fz
    n = wp.vec3(v[1], v[2], v[3])
    ln = wp.length(n)
    if ln < 1.0e-12:
        return wp.vec4(0.0)
    n = n / ln
    c = p - v[0] * n
    return wp.vec4(c[0], c[1], c[2], wp.where(v[0] < 0.0, -1.0, 1.0))


@wp.func_grad(grid_closest_point)
def adj_grid_closest_point(values: wp.array(dtype=wp.vec4), start: int, dims: wp.vec3i, origin: wp.vec3,
                           inv_h: float, p: wp.vec3, adj_ret: wp.vec4):
    pass


@wp.func
def hand_shape_distance(shapes: HandShapes, s: int, p: wp.vec3, max_dist: float, use_grid: bool) -> float:
    """Signed distance (m) of p (shape frame) to hand shape s; meshes use a constant closest point (from the shape's
    grid where use_grid, it has one and p lies in it, else the mesh's BVH) and give max_dist when nothing lies
    within it."""
    kind = shapes.shape_type[s]
    mesh = shapes.shape_mesh[s]
    if kind == SHAPE_MESH:
        c = wp.vec4(0.0)
        start = shapes.shape_grid_start[s]
        if use_grid and start >= 0:
            c = grid_closest_point(shapes.grid_values, start, shapes.shape_grid_dims[s], shapes.shape_grid_origin[s],
                                   shapes.shape_grid_inv_h[s], p)
        if c[3] == 0.0:
            c = mesh_closest_point(mesh, p, max_dist, shapes.shape_grid_proof[s])
        if c[3] == 0.0:
            return max_dist
        return c[3] * wp.length(p - wp.vec3(c[0], c[1], c[2]))
    return shape_sdf(kind, shapes.shape_size[s], mesh, p, max_dist)


@wp.func
def hand_shape_distance_normal(shapes: HandShapes, s: int, p: wp.vec3, max_dist: float) -> wp.vec4:
    """(signed distance, its gradient) of p (shape frame) to hand shape s, as hand_shape_distance(..., use_grid=True)
    gives the distance; a mesh's gradient is side (p - c) / |p - c| with its closest point c held constant, the
    gradient the taped barrier gets from the zero adjoints of mesh_closest_point and grid_closest_point."""
    if shapes.shape_type[s] != SHAPE_MESH:
        return primitive_sdf_normal(shapes.shape_type[s], shapes.shape_size[s], p)
    c = wp.vec4(0.0)
    start = shapes.shape_grid_start[s]
    if start >= 0:
        c = grid_closest_point(shapes.grid_values, start, shapes.shape_grid_dims[s], shapes.shape_grid_origin[s],
                               shapes.shape_grid_inv_h[s], p)
    if c[3] == 0.0:
        c = mesh_closest_point(shapes.shape_mesh[s], p, max_dist, shapes.shape_grid_proof[s])
    if c[3] == 0.0:
        return wp.vec4(max_dist, 0.0, 0.0, 0.0)
    v = p - wp.vec3(c[0], c[1], c[2])
    lv = wp.length(v)
    n = wp.vec3(0.0)
    if lv > 0.0:
        n = (c[3] / lv) * v
    return wp.vec4(c[3] * lv, n[0], n[1], n[2])


@wp.func
def near_sphere(x: wp.vec3, sphere: wp.vec4, margin: float) -> bool:
    """Whether x lies within margin of a posed link's bounding sphere (link_spheres_kernel: centre xyz, radius w;
    -1e30 for a link without shapes)."""
    return wp.length(x - wp.vec3(sphere[0], sphere[1], sphere[2])) <= sphere[3] + margin


@wp.func
def posed_shape_barrier(x: wp.vec3, link_R: wp.mat33, link_t: wp.vec3, shapes: HandShapes, s: int,
                        d_hat: float) -> float:
    """barrier(sdf) of a world point x against shape s of a posed link; 0 without an SDF query when the
    shape's bound sphere is farther than d_hat."""
    shape_t = shapes.shape_pos[s]
    bound = shapes.shape_bound_radius[s]
    if wp.length(x - (link_t + link_R * shape_t)) > bound + d_hat:
        return 0.0
    p = wp.transpose(shapes.shape_rot[s]) * (wp.transpose(link_R) * (x - link_t) - shape_t)
    # 2 * bound + d_hat reaches the surface from any point of the bound sphere, inside or out.
    return barrier(hand_shape_distance(shapes, s, p, 2.0 * bound + d_hat, True), d_hat)


@wp.func
def grid_proves_outside(shapes: HandShapes, s: int, p: wp.vec3) -> bool:
    """Whether mesh shape s's grid shows p (shape frame) outside the mesh for certain. A closed mesh's signed distance
    f is 1-Lipschitz and the grid's trilinear value is a weighted mean of f at 8 nodes within h sqrt(3) of p (nodes past
    the query's reach store a lower bound), so grid value > h sqrt(3) means f(p) > 0. False without a grid or
    outside it."""
    start = shapes.shape_grid_start[s]
    if shapes.shape_type[s] != SHAPE_MESH or start < 0 or shapes.shape_grid_proof[s] == 0:
        return False
    c = grid_closest_point(shapes.grid_values, start, shapes.shape_grid_dims[s], shapes.shape_grid_origin[s],
                           shapes.shape_grid_inv_h[s], p)
    if c[3] <= 0.0:  # outside the grid (0) or inside the mesh (-1)
        return False
    return wp.length(p - wp.vec3(c[0], c[1], c[2])) > 1.7320508 / shapes.shape_grid_inv_h[s] + 1.0e-6


@wp.func
def posed_shape_depth(x: wp.vec3, link_R: wp.mat33, link_t: wp.vec3, shapes: HandShapes, s: int) -> float:
    """Depth (m, >= 0) of world point x inside shape s of a posed link (0 outside its bound sphere); exact: the
    checks read it. A mesh shape's grid only skips points it proves outside (grid_proves_outside), the rest query
    the mesh."""
    centre = link_t + link_R * shapes.shape_pos[s]
    bound = shapes.shape_bound_radius[s]
    if wp.length(x - centre) < bound:
        local = wp.transpose(link_R * shapes.shape_rot[s]) * (x - centre)
        if grid_proves_outside(shapes, s, local):
            return 0.0
        return wp.max(0.0, -hand_shape_distance(shapes, s, local, bound, False))
    return 0.0


@wp.func
def posed_shape_linear(x: wp.vec3, link_R: wp.mat33, link_t: wp.vec3, shapes: HandShapes, s: int,
                       margin: float) -> float:
    """relu(margin - sdf) (m) of world point x against shape s of a posed link (0 beyond its bound sphere)."""
    shape_t = shapes.shape_pos[s]
    bound = shapes.shape_bound_radius[s]
    if wp.length(x - (link_t + link_R * shape_t)) <= bound + margin:
        p = wp.transpose(shapes.shape_rot[s]) * (wp.transpose(link_R) * (x - link_t) - shape_t)
        d = hand_shape_distance(shapes, s, p, 2.0 * bound + margin, True)
        if d < margin:
            return margin - d
    return 0.0


@wp.func
def accumulate_hand_shapes(
    x: wp.vec3,
    b: int,
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    shapes: HandShapes,
    pair_row: int,
    mode: int,
    reach: float,
    weight: float,
    # outputs
    out: wp.array(dtype=float),
):
    """World point x against every shape of posed hand b: adds (SHAPES_BARRIER, SHAPES_LINEAR) or maxes
    (SHAPES_DEPTH) into out[b] (module docstring). link_rot, link_pos [B, L]; link_spheres [B, L] the posed links'
    bounding spheres (link_spheres_kernel, off the tape); reach is the barrier's d_hat, the linear term's margin, or
    ignored for depths. pair_row >= 0 restricts the links to
    shapes.link_pair_mask[pair_row, :] != 0
    (self-collision of a point on link pair_row); -1 takes every link."""
    row = wp.max(pair_row, 0)  # a valid row to read when every link is allowed
    margin = wp.where(mode == SHAPES_DEPTH, 0.0, reach)
    for link in range(shapes.link_bound_radius.shape[0]):
        allowed = pair_row < 0 or shapes.link_pair_mask[row, link] != 0
        if allowed and near_sphere(x, link_spheres[b, link], margin):
            for s in range(shapes.link_shape_start[link], shapes.link_shape_start[link + 1]):
                if mode == SHAPES_BARRIER:
                    e = posed_shape_barrier(x, link_rot[b, link], link_pos[b, link], shapes, s, reach)
                    if e > 0.0:
                        wp.atomic_add(out, b, weight * e)
                elif mode == SHAPES_DEPTH:
                    depth = posed_shape_depth(x, link_rot[b, link], link_pos[b, link], shapes, s)
                    if depth > 0.0:
                        wp.atomic_max(out, b, depth)
                else:
                    e = posed_shape_linear(x, link_rot[b, link], link_pos[b, link], shapes, s, reach)
                    if e > 0.0:
                        wp.atomic_add(out, b, weight * e)


@wp.func_replay(accumulate_hand_shapes)
def replay_accumulate_hand_shapes(
    x: wp.vec3,
    b: int,
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    shapes: HandShapes,
    pair_row: int,
    mode: int,
    reach: float,
    weight: float,
    out: wp.array(dtype=float),
):
    # The backward pass replays a kernel's forward calls; the loop's only effect is the atomic update of out,
    # which must not happen twice (the adjoint below recomputes what it needs itself).
    pass


@wp.kernel(enable_backward=False)
def mesh_grid_kernel(
    mesh: wp.uint64,
    origin: wp.vec3,
    h: float,
    ny: int,
    nz: int,
    max_dist: float,
    first: int,
    # outputs
    values_out: wp.array(dtype=wp.vec4),
):
    """Nodes first.. of one mesh shape's distance grid: vec4(signed distance m, outward unit normal) at origin + h (i, j,
    k), node = (i ny + j) nz + k, from the mesh's BVH (winding-number sign; the face normal on the surface);
    values_out[tid] holds node first + tid, so CPU threads can fill slabs of the grid side by side."""
    node = wp.tid() + first
    i = node // (ny * nz)
    j = (node // nz) % ny
    k = node % nz
    p = origin + h * wp.vec3(float(i), float(j), float(k))
    q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
    if not q.result:
        values_out[node - first] = wp.vec4(max_dist, 0.0, 0.0, 0.0)
        return
    v = p - wp.mesh_eval_position(mesh, q.face, q.u, q.v)
    d = wp.length(v)
    n = wp.mesh_eval_face_normal(mesh, q.face)
    if d > 1.0e-9:
        n = q.sign * v / d
    values_out[node - first] = wp.vec4(q.sign * d, n[0], n[1], n[2])


BOX_SLACK = wp.constant(1.0e-6)  # m added to a hand box's half extent: rounding can never cull a point inside


@wp.func
def in_box(x: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> bool:
    """Whether x lies inside the axis-aligned box [lo, hi]."""
    return x[0] >= lo[0] and x[1] >= lo[1] and x[2] >= lo[2] and x[0] <= hi[0] and x[1] <= hi[1] and x[2] <= hi[2]


@wp.kernel(enable_backward=False)
def hand_box_kernel(
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    shapes: HandShapes,
    margin: float,
    # outputs
    box_lo_out: wp.array(dtype=wp.vec3),
    box_hi_out: wp.array(dtype=wp.vec3),
):
    """Axis-aligned box (m, object frame) around the bounding spheres of every link of posed hand b, grown by margin
    (+ BOX_SLACK): no shape reaches a point outside it within margin. Launch dim B; link_rot, link_pos
    [B, L]; box_lo_out, box_hi_out [B]. Off the tape (a cull)."""
    b = wp.tid()
    lo = wp.vec3(1.0e30)
    hi = wp.vec3(-1.0e30)
    for link in range(shapes.link_bound_radius.shape[0]):
        r = shapes.link_bound_radius[link]
        if r >= 0.0:
            c = link_pos[b, link] + link_rot[b, link] * shapes.link_bound_centre[link]
            e = r + margin + BOX_SLACK
            lo = wp.min(lo, c - wp.vec3(e))
            hi = wp.max(hi, c + wp.vec3(e))
    box_lo_out[b] = lo
    box_hi_out[b] = hi


@wp.func
def shapes_with_gradient(
    x: wp.vec3,
    b: int,
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    shapes: HandShapes,
    pair_row: int,
    mode: int,
    reach: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
    d_rot_out: wp.array2d(dtype=wp.mat33),
    d_pos_out: wp.array2d(dtype=wp.vec3),
) -> wp.vec3:
    """accumulate_hand_shapes(..., mode, reach, ...) for SHAPES_BARRIER or SHAPES_LINEAR with its gradient in the same
    pass: adds the energy into energy_out[b] (same terms, same order) and dE/dR, dE/dt of each link into d_rot_out,
    d_pos_out [B, L]; returns dE/dx. link_spheres [B, L]: link_spheres_kernel's. With p = R^T (x - t) in link frame and
    g = dE/dp: dE/dt = -R g, dE/dR = (x - t) g^T, dE/dx = R g."""
    row = wp.max(pair_row, 0)
    d_x = wp.vec3(0.0)
    for link in range(shapes.link_bound_radius.shape[0]):
        allowed = pair_row < 0 or shapes.link_pair_mask[row, link] != 0
        if allowed and near_sphere(x, link_spheres[b, link], reach):
            R = link_rot[b, link]
            t = link_pos[b, link]
            g = wp.vec3(0.0)
            for s in range(shapes.link_shape_start[link], shapes.link_shape_start[link + 1]):
                shape_t = shapes.shape_pos[s]
                bound = shapes.shape_bound_radius[s]
                if wp.length(x - (t + R * shape_t)) <= bound + reach:
                    shape_R = shapes.shape_rot[s]
                    p = wp.transpose(shape_R) * (wp.transpose(R) * (x - t) - shape_t)
                    dn = hand_shape_distance_normal(shapes, s, p, 2.0 * bound + reach)
                    e = float(0.0)
                    slope = float(0.0)
                    if mode == SHAPES_BARRIER:
                        e = barrier(dn[0], reach)
                        slope = barrier_slope(dn[0], reach)
                    elif dn[0] < reach:
                        e = reach - dn[0]
                        slope = -1.0
                    if e > 0.0:
                        wp.atomic_add(energy_out, b, weight * e)
                        g += (weight * slope) * (shape_R * wp.vec3(dn[1], dn[2], dn[3]))
            if wp.length_sq(g) > 0.0:
                wp.atomic_add(d_pos_out, b, link, -(R * g))
                wp.atomic_add(d_rot_out, b, link, wp.outer(x - t, g))
                d_x += R * g
    return d_x


@wp.kernel(enable_backward=False)
def link_spheres_kernel(
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    shapes: HandShapes,
    # outputs
    spheres_out: wp.array2d(dtype=wp.vec4),
):
    """World bounding sphere (centre, radius; radius -1e30 for links without shapes) of every posed link [B, L], the
    link cull of accumulate_hand_shapes and shapes_with_gradient. Launch dim (B, L), off the tape."""
    b, link = wp.tid()
    c = link_pos[b, link] + link_rot[b, link] * shapes.link_bound_centre[link]
    r = shapes.link_bound_radius[link]
    spheres_out[b, link] = wp.vec4(c[0], c[1], c[2], wp.where(r < 0.0, -1.0e30, r))


def link_spheres(link_rot, link_pos, shapes, out=None):
    """The posed links' bounding spheres [B, L] (vec4) that every shape loop culls with; out: a buffer to fill."""
    out = wp.empty(link_rot.shape, dtype=wp.vec4, device=link_rot.device) if out is None else out
    wp.launch(link_spheres_kernel, dim=link_rot.shape, device=link_rot.device, inputs=[link_rot, link_pos, shapes],
              outputs=[out], record_tape=False)
    return out
