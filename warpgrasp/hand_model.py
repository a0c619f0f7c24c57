"""Build a HandModel: description + spec -> surface / collision samples -> Warp arrays on a device."""

from __future__ import annotations

import os
import warnings

import numpy as np
import warp as wp

from .devices import resolve_device
from .errors import HandDescriptionError, HandSpecError
from .hand_description import HandDescription, read_description
from .hand_geometry import link_fk_numpy, shape_mesh, shape_sdf_numpy
from .hand_grids import mesh_shape_grids, no_grids, shape_meshes
from .hand_spec import SPEC_KEYS, build_spec, find_spec_file, read_spec, warn_inferred
from .sampling import sample_surface_fps
from .kernels.contact_map import group_starts
from .kernels.hand_shapes import HandShapes
from .types import HandModel

__all__ = ["load_hand", "list_hands", "hands_dir", "resolve_device", "self_collision_mask", "hand_shapes",
           "finger_membership"]

SHAPE_TYPE = {"box": 0, "sphere": 1, "capsule": 2, "cylinder": 3, "mesh": 4}
JOINT_TYPE = {"fixed": 0, "revolute": 1, "continuous": 1, "prismatic": 2}


def hands_dir() -> str:
    """Folder of the shipped hands (package data when installed, ../hands in a source checkout)."""
    here = os.path.dirname(os.path.abspath(__file__))
    for cand in (os.path.join(here, "hands"), os.path.join(os.path.dirname(here), "hands")):
        if os.path.isdir(cand):
            return cand
    raise HandDescriptionError(f"shipped hands folder not found next to {here}; reinstall warpgrasp")


def list_hands() -> list[str]:
    """Names of the shipped hands, sorted."""
    root = hands_dir()
    return sorted(d for d in os.listdir(root) if os.path.isfile(os.path.join(root, d, "spec.yaml")))


def _find_description(name_or_path: str):
    """(description path, spec path or None) for a shipped hand name, a folder, a spec.yaml or a URDF / MJCF."""
    p = os.fspath(name_or_path)
    if os.sep not in p and not os.path.exists(p) and not p.endswith((".urdf", ".xml", ".yaml", ".mjcf")):
        folder = os.path.join(hands_dir(), p)
        if not os.path.isdir(folder):
            raise HandDescriptionError(f"unknown hand '{p}'; shipped hands: {', '.join(list_hands())}; "
                                       "or pass the path of a URDF / MJCF file")
        p = folder
    if os.path.isdir(p):
        spec_path = os.path.join(p, "spec.yaml")
        if os.path.isfile(spec_path):
            return None, spec_path
        found = [f for f in sorted(os.listdir(p)) if f.endswith((".urdf", ".xml"))]
        if not found:
            raise HandDescriptionError(f"folder {p} holds no spec.yaml, .urdf or .xml")
        return os.path.join(p, found[0]), None
    if p.endswith(".yaml"):
        if not os.path.isfile(p):
            raise HandSpecError(f"hand spec file not found: {p}")
        return None, p
    if not os.path.isfile(p):
        raise HandDescriptionError(f"hand description file not found: {p}")
    return p, find_spec_file(p)


def load_hand(name_or_path, spec=None, device=None, mesh_grids: bool = True) -> HandModel:
    """Load a shipped hand by name ("barrett"), or a URDF / MJCF file, or a folder / spec.yaml.

    spec: optional path of a spec.yaml or a dict with spec keys, overriding the one found beside the file.
    Without any spec the fields are inferred and a warning says which (see README, "Hand spec").
    device: Warp device; None picks Warp's default.
    mesh_grids: the search's barriers read mesh shapes from signed-distance grids (warpgrasp.hand_grids; built
    here on first use, 0.3-1.5 s per mesh on one CPU core, then read from the disk cache); False queries the
    meshes' BVHs everywhere.
    """
    device = resolve_device(device)
    desc_path, spec_path = _find_description(name_or_path)
    raw = {}
    if spec_path is not None:
        raw = read_spec(spec_path)
    if isinstance(spec, (str, os.PathLike)):
        spec_path, raw = os.fspath(spec), read_spec(os.fspath(spec))
    elif isinstance(spec, dict):
        unknown = set(spec) - SPEC_KEYS
        if unknown:  # the same rule as a spec.yaml's
            raise HandSpecError(f"spec: unknown keys {sorted(unknown)}; allowed: {sorted(SPEC_KEYS)}")
        raw = {**raw, **spec}
    elif spec is not None:
        raise HandSpecError(f"spec must be a path or a dict, got {type(spec).__name__}")
    if desc_path is None:
        if "description" not in raw:
            raise HandSpecError(f"{spec_path}: no 'description' key naming the URDF / MJCF file")
        desc_path = os.path.join(os.path.dirname(os.path.abspath(spec_path)), raw["description"])
    desc = read_description(desc_path)
    return _build(desc, raw, spec_path or desc.path, device, mesh_grids)


def _build(desc: HandDescription, raw: dict, source: str, device: str, mesh_grids: bool = True) -> HandModel:
    dof_joints = [j for j in desc.joints if j.kind != "fixed" and j.mimic is None]
    if not dof_joints:
        raise HandDescriptionError(f"{desc.path}: the hand has no movable joints (all {len(desc.joints)} joints are "
                                   "fixed); a hand needs at least one revolute, continuous or prismatic joint")
    for note in desc.notes:  # simplifications made while reading (dropped free joint, tessellated geoms, ...)
        warnings.warn(f"hand '{desc.name}': {note}", stacklevel=3)
    dof_names = tuple(j.name for j in dof_joints)
    lower = np.array([j.lower for j in dof_joints], dtype=np.float64)
    upper = np.array([j.upper for j in dof_joints], dtype=np.float64)
    spec = build_spec(raw, desc, list(dof_names), lower, upper, source)
    warn_inferred(spec)
    link_index = {n: i for i, n in enumerate(desc.link_names)}
    by_name = {j.name: j for j in desc.joints}

    # joints: leader dof index and composed mimic scale / offset
    j_dof, j_scale, j_offset = [], [], []
    for j in desc.joints:
        if j.kind == "fixed":
            j_dof.append(-1), j_scale.append(0.0), j_offset.append(0.0)
            continue
        scale, offset, leader = 1.0, 0.0, j.name
        while by_name[leader].mimic is not None:
            lname, m, o = by_name[leader].mimic
            scale, offset, leader = scale * m, scale * o + offset, lname
        j_dof.append(dof_names.index(leader)), j_scale.append(scale), j_offset.append(offset)

    rng = np.random.default_rng(12345)  # samples are part of the model: fixed seed, same hand every load
    contact_ids = sorted(link_index[n] for n in spec.contact_links)
    links_with_shapes = sorted({s.link for s in desc.shapes})
    surface = _sample_links(desc, contact_ids, spec.surface_samples_per_link, rng)
    collision = _sample_links(desc, links_with_shapes, spec.collision_samples_per_link, rng)
    if len(surface[0]) == 0:
        raise HandSpecError(f"{source}: none of the contact_links {list(spec.contact_links)} has collision geometry, "
                            "so there are no surface points to plan with")

    desc.shapes.sort(key=lambda sh: sh.link)  # stable: per-link shape ranges for link-level culling
    meshes = shape_meshes(desc.shapes, device)
    keep = [m for m in meshes if m is not None]
    shape_mesh_ids = [0 if m is None else m.id for m in meshes]
    grids = mesh_shape_grids(desc.shapes, meshes, device) if mesh_grids else no_grids(len(desc.shapes), device)

    def arr(values, dtype):
        a = np.asarray(values)
        if dtype is wp.mat33:
            a = a.reshape(-1, 3, 3)
        elif dtype is wp.vec3:
            a = a.reshape(-1, 3)
        return wp.array(a.astype(np.uint64 if dtype is wp.uint64 else (np.int32 if dtype is int else np.float32)),
                        dtype=dtype, device=device)

    inner = _inner_facing(desc, dof_names, np.array([spec.closed_pose[n] for n in dof_names]), surface)
    bound = [np.linalg.norm(shape_mesh(s)[0] - s.xform[:3, 3], axis=1).max() for s in desc.shapes]
    link_start, link_centre, link_radius = _link_bounds(desc)
    check = _sample_links(desc, links_with_shapes, spec.check_samples_per_link, rng)
    open_q = np.array([spec.open_pose[n] for n in dof_names])
    closed_q = np.array([spec.closed_pose[n] for n in dof_names])
    mask = self_collision_mask(desc, spec.collision_exceptions)
    mask = _drop_open_pose_overlaps(desc, dof_names, open_q, check, (link_centre, link_radius), mask, spec.name)
    link_finger = finger_membership(desc, link_index[spec.palm_link])
    shape_arrays = dict(
        shape_link=arr([s.link for s in desc.shapes], int),
        shape_type=arr([SHAPE_TYPE[s.kind] for s in desc.shapes], int),
        shape_rot=arr([s.xform[:3, :3] for s in desc.shapes], wp.mat33),
        shape_pos=arr([s.xform[:3, 3] for s in desc.shapes], wp.vec3),
        shape_size=arr([s.size for s in desc.shapes], wp.vec3),
        shape_mesh=arr(shape_mesh_ids, wp.uint64),
        shape_bound_radius=arr(bound, float),
        link_shape_start=arr(link_start, int), link_bound_centre=arr(link_centre, wp.vec3),
        link_bound_radius=arr(link_radius, float))
    return HandModel(
        name=spec.name, description_path=desc.path, spec=spec, device=device, description=desc,
        link_names=tuple(desc.link_names), link_parent=desc.link_parent,
        joint_names=tuple(j.name for j in desc.joints), dof_names=dof_names, dof_lower=lower, dof_upper=upper,
        open_q=open_q, closed_q=closed_q, palm_link=link_index[spec.palm_link],
        approach_axis=np.asarray(spec.approach_axis, dtype=np.float64),
        joint_parent=arr([j.parent for j in desc.joints], int),
        joint_type=arr([JOINT_TYPE[j.kind] for j in desc.joints], int),
        joint_dof=arr(j_dof, int), joint_scale=arr(j_scale, float), joint_offset=arr(j_offset, float),
        joint_axis=arr([j.axis for j in desc.joints], wp.vec3),
        joint_origin_rot=arr([j.origin[:3, :3] for j in desc.joints], wp.mat33),
        joint_origin_pos=arr([j.origin[:3, 3] for j in desc.joints], wp.vec3),
        joint_post_rot=arr([j.post[:3, :3] for j in desc.joints], wp.mat33),
        joint_post_pos=arr([j.post[:3, 3] for j in desc.joints], wp.vec3),
        surface_link=arr(surface[0], int), surface_local=arr(surface[1], wp.vec3),
        surface_normal_local=arr(surface[2], wp.vec3), surface_inner=arr(inner, float),
        surface_groups=arr(group_starts(surface[0]), int),
        collision_link=arr(collision[0], int), collision_local=arr(collision[1], wp.vec3),
        collision_normal_local=arr(collision[2], wp.vec3),
        **shape_arrays,
        check_link=arr(check[0], int), check_local=arr(check[1], wp.vec3), check_normal_local=arr(check[2], wp.vec3),
        self_collision_mask=mask, shapes=hand_shapes(shape_arrays, wp.array(mask, dtype=int, device=device), grids),
        link_finger=link_finger, finger_count=int(link_finger.max() + 1),
        _keep_alive=tuple(keep),
    )


def hand_shapes(shape_arrays: dict, link_pair_mask: wp.array, grids: dict | None = None) -> HandShapes:
    """The HandShapes struct the collision kernels take, from the shape / link arrays, a pair mask [L, L] and the
    mesh shapes' distance grids (warpgrasp.hand_grids; None: none, every mesh query goes to the BVH)."""
    shapes = HandShapes()
    for name, value in shape_arrays.items():
        setattr(shapes, name, value)
    shapes.link_pair_mask = link_pair_mask
    if grids is None:
        grids = no_grids(shape_arrays["shape_type"].shape[0], link_pair_mask.device)
    for name, value in grids.items():
        setattr(shapes, name, value)
    return shapes


def finger_membership(desc: HandDescription, palm: int) -> np.ndarray:
    """int [L]: the finger of each link, from the kinematic tree alone; -1 for no finger.

    A fingertip is a leaf link below the palm with a moving joint between it and the palm's rigid body (links welded
    to the palm by fixed joints are the palm). Each fingertip is one finger; a link belongs to it when that tip is
    the only one below the link. The palm's body, links above the palm and links shared by several tips (a moving
    palm piece carrying two fingers, as the Schunk SVH's) belong to no finger. A parallel jaw has two fingers.
    """
    L = len(desc.link_names)
    parent = np.asarray(desc.link_parent)
    moving = np.zeros(L, dtype=bool)  # the joint placing link l moves
    body = np.arange(L)
    for j in desc.joints:  # topological: a parent's body is resolved before its children
        if j.kind == "fixed":
            body[j.child] = body[j.parent]
        else:
            moving[j.child] = True
    palm_body = body[palm]

    def below_palm(link):  # (link lies below the palm's body, a moving joint lies on the way)
        moved = False
        while link >= 0 and body[link] != palm_body:
            moved |= moving[link]
            link = parent[link]
        return link >= 0, moved

    has_child = np.zeros(L, dtype=bool)
    has_child[parent[parent >= 0]] = True
    tips = [leaf for leaf in range(L) if not has_child[leaf] and all(below_palm(leaf))]
    finger = np.full(L, -1, dtype=np.int64)
    shared = np.zeros(L, dtype=bool)
    for f, tip in enumerate(tips):
        link = tip
        while link >= 0 and body[link] != palm_body:
            if finger[link] >= 0:
                shared[link] = True
            finger[link] = f
            link = parent[link]
    finger[shared] = -1
    return finger


def self_collision_mask(desc: HandDescription, exceptions=()) -> np.ndarray:
    """int [L, L]: 1 where link a's collision samples are checked against link b's shapes.

    Exempt: links welded by fixed joints (one rigid body), bodies joined by a moving joint, their direct
    siblings at the same parent body (finger bases sharing a palm), and the spec's collision_exceptions.
    """
    L = len(desc.link_names)
    body = np.arange(L)
    for j in desc.joints:  # joints are topological: parents are resolved first
        if j.kind == "fixed":
            body[j.child] = body[j.parent]
    parent_body = np.full(L, -1)
    for j in desc.joints:
        if j.kind != "fixed":
            parent_body[j.child] = body[j.parent]
    for li in range(L):
        if parent_body[li] < 0 and body[li] != li:
            parent_body[li] = parent_body[body[li]]
    has_geom = np.zeros(L, dtype=bool)
    has_geom[[s.link for s in desc.shapes]] = True
    mask = np.zeros((L, L), dtype=np.int32)
    for a in range(L):
        for b in range(L):
            ba, bb = body[a], body[b]
            if not (has_geom[a] and has_geom[b]) or ba == bb:
                continue
            pa, pb = parent_body[ba], parent_body[bb]
            if pa == bb or pb == ba or (pa == pb and pa >= 0):
                continue
            mask[a, b] = 1
    index = {n: i for i, n in enumerate(desc.link_names)}
    for la, lb in exceptions:
        mask[index[la], index[lb]] = mask[index[lb], index[la]] = 0
    return mask


OPEN_POSE_OVERLAP = 0.0005  # m: link pairs whose shapes overlap deeper than this at the open pose are not checked


def _drop_open_pose_overlaps(desc: HandDescription, dof_names, open_q, check, bounds, mask, name) -> np.ndarray:
    """The mask without the link pairs that already overlap at the open pose (> OPEN_POSE_OVERLAP): a description
    whose geometry overlaps by design (gymnasium-robotics' Shadow MJCF: 11 mm between neighbouring links that no
    joint joins) would otherwise fail every self-penetration check, as MuJoCo's own contact exclusion by default
    pose does. bounds: the links' bounding spheres (centre [L, 3] in the link frame, radius [L]) skip pairs that
    cannot touch. Warns with the pairs; the spec's collision_exceptions silence it."""
    R, t = link_fk_numpy(desc, dof_names, open_q)
    centre = np.einsum("lij,lj->li", R, bounds[0]) + t
    link, pts = check[0], check[1]
    world = np.einsum("pij,pj->pi", R[link], pts) + t[link]
    mask = mask.copy()
    dropped = []
    for a, b in zip(*np.nonzero(np.triu(mask | mask.T))):
        if np.linalg.norm(centre[a] - centre[b]) > bounds[1][a] + bounds[1][b]:
            continue
        depth = 0.0
        for x, y in ((a, b), (b, a)):
            sel = world[link == x]
            if len(sel) == 0:
                continue
            local = (sel - t[y]) @ R[y]  # world -> link y frame
            for shape in (s for s in desc.shapes if s.link == y):
                depth = max(depth, float(-shape_sdf_numpy(shape, local).min()))
        if depth > OPEN_POSE_OVERLAP:
            mask[a, b] = mask[b, a] = 0
            dropped.append(f"{desc.link_names[a]} / {desc.link_names[b]} ({1e3 * depth:.1f} mm)")
    if dropped:
        warnings.warn(f"hand '{name}': {len(dropped)} link pair(s) overlap at the open pose and are left out of the "
                      f"self-collision checks: {', '.join(dropped[:4])}{' ...' if len(dropped) > 4 else ''} "
                      "(list them in the spec's collision_exceptions to silence this)", stacklevel=3)
    return mask


def _link_bounds(desc: HandDescription):
    """Per link: first shape index (CSR over shapes sorted by link, [L + 1]) and a bounding sphere of its
    shapes (centre [L, 3] in the link frame, radius [L]; radius -1 for links without shapes)."""
    L = len(desc.link_names)
    start = np.zeros(L + 1, dtype=np.int64)
    centre, radius = np.zeros((L, 3)), np.full(L, -1.0)
    for s in desc.shapes:
        start[s.link + 1] += 1
    start = np.cumsum(start)
    for li in range(L):
        shapes = desc.shapes[start[li]:start[li + 1]]
        if shapes:
            v = np.concatenate([shape_mesh(sh)[0] for sh in shapes])
            c = 0.5 * (v.min(0) + v.max(0))
            centre[li], radius[li] = c, np.linalg.norm(v - c, axis=1).max()
    return start, centre, radius


def _inner_facing(desc: HandDescription, dof_names, closed_q, surface) -> np.ndarray:
    """1.0 for surface samples on the grasping side of the hand, else 0.0.

    At the closed pose the grasping side faces the middle of the closed hand (the centroid of the contact
    samples): a sample is inner when its normal points toward that centroid. Point-to-plane matching uses only
    inner samples, so the backs of the fingers are not pulled onto the object.
    """
    R, t = link_fk_numpy(desc, dof_names, closed_q)
    link, pts, nrm = surface
    world = np.einsum("pij,pj->pi", R[link], pts) + t[link]
    world_n = np.einsum("pij,pj->pi", R[link], nrm)
    centre = world.mean(axis=0)
    return (np.sum(world_n * (centre - world), axis=1) > 0).astype(np.float64)


def _sample_links(desc: HandDescription, link_ids, per_link: int, rng):
    """Surface samples on each link's shapes: (link [P], points [P, 3], normals [P, 3]), link frame.

    Points buried inside another shape of the same link are dropped before FPS, so samples lie on the link's
    outer surface and their normals point outward.
    """
    links, pts, nrms = [], [], []
    for li in link_ids:
        shapes = [s for s in desc.shapes if s.link == li]
        if not shapes:
            continue
        meshes = [shape_mesh(s) for s in shapes]
        verts = np.concatenate([m[0] for m in meshes])
        offsets = np.cumsum([0] + [len(m[0]) for m in meshes[:-1]])
        faces = np.concatenate([m[1] + o for m, o in zip(meshes, offsets)])
        primitives = [s for s in shapes if s.kind != "mesh"]

        def keep(p, n, primitives=primitives):
            # a point nudged outward that lands inside another shape is buried (overlapping or touching shapes)
            if len(primitives) < 2:
                return np.ones(len(p), dtype=bool)
            out = p + 5e-4 * n
            return np.all(np.stack([shape_sdf_numpy(s, out) >= 0.0 for s in primitives]), axis=0)

        p, n = sample_surface_fps(verts, faces, per_link, rng, keep=keep)
        links.append(np.full(len(p), li))
        pts.append(p)
        nrms.append(n)
    if not links:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(links), np.concatenate(pts), np.concatenate(nrms)
