"""Read a hand description (URDF through yourdfpy, MJCF through mujoco's compiler) into one neutral form.

The neutral form is plain numpy: links, joints in topological order and collision shapes. Everything after
this module (spec, sampling, Warp arrays) is format independent.

Joint convention (URDF's): the child link frame is  X_parent @ origin @ M(q) @ post,  where M(q) rotates by q
about `axis` (revolute / continuous) or translates by q * axis (prismatic); `axis` is in the joint frame.
`post` is identity for URDF; MJCF uses it for hinge anchors that are not at the body origin.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from .errors import HandDescriptionError

__all__ = ["JointDesc", "ShapeDesc", "HandDescription", "read_description", "read_urdf", "read_mjcf"]

JOINT_KINDS = ("fixed", "revolute", "continuous", "prismatic")
SHAPE_KINDS = ("box", "sphere", "capsule", "cylinder", "mesh")


@dataclass
class JointDesc:
    name: str
    kind: str  # one of JOINT_KINDS
    parent: int  # link index
    child: int  # link index
    origin: np.ndarray  # [4, 4] parent link frame -> joint frame
    axis: np.ndarray  # [3] unit, joint frame (zeros for fixed)
    lower: float  # rad or m; -inf for continuous
    upper: float
    mimic: tuple | None = None  # (leader joint name, multiplier, offset)
    post: np.ndarray = field(default_factory=lambda: np.eye(4))  # [4, 4] joint frame -> child link frame


@dataclass
class ShapeDesc:
    link: int
    kind: str  # one of SHAPE_KINDS
    xform: np.ndarray  # [4, 4] link frame -> shape frame
    size: np.ndarray  # [3]: box half extents; sphere (r, 0, 0); capsule / cylinder (r, half length along z, 0)
    vertices: np.ndarray | None = None  # mesh only: [V, 3] in the shape frame, scale applied (m)
    faces: np.ndarray | None = None  # mesh only: [F, 3]
    source: str = ""  # where it came from, for error messages


@dataclass
class HandDescription:
    name: str
    path: str  # absolute path of the URDF / MJCF file
    format: str  # "urdf" or "mjcf"
    link_names: list[str]  # topological order, root first
    joints: list[JointDesc]  # topological order; joints[i].child == i + 1
    shapes: list[ShapeDesc]
    notes: list[str] = field(default_factory=list)  # repairs or simplifications made while reading

    @property
    def link_parent(self) -> np.ndarray:
        parent = np.full(len(self.link_names), -1, dtype=np.int64)
        for j in self.joints:
            parent[j.child] = j.parent
        return parent


def read_description(path: str) -> HandDescription:
    """Read a URDF (.urdf) or MJCF (.xml / .mjcf) file."""
    path = os.path.abspath(os.fspath(path))
    if not os.path.isfile(path):
        raise HandDescriptionError(f"hand description file not found: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".urdf":
        return read_urdf(path)
    if ext in (".xml", ".mjcf"):
        root_tag = _root_tag(path)
        if root_tag == "robot":
            return read_urdf(path)
        return read_mjcf(path)
    raise HandDescriptionError(f"{path}: unknown hand description format '{ext}'; use a .urdf or an MJCF .xml file")


def _parse_xml(path: str):
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise HandDescriptionError(f"{path}: not valid XML ({e})") from e


def _root_tag(path: str) -> str:
    return _parse_xml(path).tag


def _floats(text, count: int):
    """`count` finite floats from a URDF attribute, or None when the text is not that."""
    try:
        v = np.array([float(x) for x in str(text).split()])
    except ValueError:
        return None
    return v if v.shape == (count,) and np.all(np.isfinite(v)) else None


# ----------------------------------------------------------------------------------------------------------- URDF


def _xyz_rpy(xyz, rpy) -> np.ndarray:
    from .rotations import axis_angle_to_matrix

    r, p, y = rpy
    R = (axis_angle_to_matrix([0, 0, 1.0], y) @ axis_angle_to_matrix([0, 1.0, 0], p) @ axis_angle_to_matrix([1.0, 0, 0], r))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = xyz
    return T


def _check_urdf_xml(path: str) -> None:
    """Checks yourdfpy does not make itself: joint types and axes, with the element named."""
    root = _parse_xml(path)
    if root.tag != "robot":
        raise HandDescriptionError(f"{path}: a URDF must have a <robot> root element, found <{root.tag}>")
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        if kind not in JOINT_KINDS:
            supported = ", ".join(JOINT_KINDS)
            raise HandDescriptionError(f"{path}: joint '{name}' has unsupported type '{kind}' (supported: {supported})")
        axis = j.find("axis")
        if kind != "fixed" and axis is not None:
            xyz = _floats(axis.get("xyz", "1 0 0"), 3)
            if xyz is None or np.linalg.norm(xyz) < 1e-9:
                raise HandDescriptionError(f"{path}: joint '{name}' has a zero-length or invalid axis {axis.get('xyz')}")
        origin = j.find("origin")
        if origin is not None:
            for key in ("xyz", "rpy"):
                if origin.get(key) is not None and _floats(origin.get(key), 3) is None:
                    raise HandDescriptionError(f"{path}: joint '{name}' has origin {key}=\"{origin.get(key)}\"; "
                                               "it must be 3 finite numbers (no NaN / inf)")
        limit = j.find("limit")
        if kind in ("revolute", "prismatic"):
            if limit is None or limit.get("lower") is None or limit.get("upper") is None:
                raise HandDescriptionError(f"{path}: {kind} joint '{name}' needs <limit lower=.. upper=..>")
            lo, hi = _floats(limit.get("lower"), 1), _floats(limit.get("upper"), 1)
            if lo is None or hi is None:
                raise HandDescriptionError(
                    f"{path}: joint '{name}' has limits lower='{limit.get('lower')}', upper='{limit.get('upper')}': "
                    "each must be a finite number (use type=\"continuous\" for an unlimited revolute joint)")
            lo, hi = float(lo[0]), float(hi[0])
            if lo > hi:
                raise HandDescriptionError(f"{path}: joint '{name}' has limits lower={lo} > upper={hi}")


def resolve_mesh_path(filename: str, base_dir: str, where: str) -> str:
    """Resolve a URDF/MJCF mesh reference (relative, file:// or package://) to an existing file."""
    name = filename
    if name.startswith("file://"):
        name = name[len("file://"):]
    candidates = []
    if name.startswith("package://"):
        rest = name[len("package://"):]
        pkg, _, sub = rest.partition("/")
        d = base_dir
        while True:
            candidates += [os.path.join(d, pkg, sub), os.path.join(d, sub)]
            parent = os.path.dirname(d)
            if parent == d:
                break
            d = parent
    elif os.path.isabs(name):
        candidates.append(name)
    else:
        candidates.append(os.path.join(base_dir, name))
    for c in candidates:
        if os.path.isfile(c):
            return c
    raise HandDescriptionError(f"{where}: mesh file '{filename}' not found (looked in {candidates[0]})")


def _load_mesh_file(path: str, scale, where: str):
    import trimesh

    try:
        m = trimesh.load(path, force="mesh", process=False)  # processing would drop NaN vertices silently
    except Exception as e:  # trimesh raises many types
        raise HandDescriptionError(f"{where}: cannot read mesh file '{path}': {e}") from e
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise HandDescriptionError(f"{where}: mesh file '{path}' holds no triangles")
    if not np.all(np.isfinite(np.asarray(m.vertices))):
        raise HandDescriptionError(f"{where}: mesh file '{path}' has NaN or infinite vertices")
    m.process()
    scale = np.asarray(scale, dtype=np.float64)
    if not np.all(np.isfinite(scale)) or np.any(np.abs(scale) < 1e-9):
        raise HandDescriptionError(f"{where}: mesh scale {scale.tolist()} must be finite and non-zero on every axis "
                                   f"(a zero scale flattens '{os.path.basename(path)}' to no volume)")
    v = np.asarray(m.vertices, dtype=np.float64) * scale
    if not np.all(np.isfinite(v)):
        raise HandDescriptionError(f"{where}: mesh file '{path}' has NaN or infinite vertices (after scale {scale})")
    return v, np.asarray(m.faces, dtype=np.int64)


def read_urdf(path: str) -> HandDescription:
    import yourdfpy

    _check_urdf_xml(path)
    base_dir = os.path.dirname(path)
    try:
        urdf = yourdfpy.URDF.load(path, build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as e:
        raise HandDescriptionError(f"{path}: yourdfpy could not parse the URDF: {e}") from e
    robot = urdf.robot
    link_names_in = [link.name for link in robot.links]
    if not link_names_in:
        raise HandDescriptionError(f"{path}: the URDF has no links")
    raw_joints = []
    for j in robot.joints:
        if j.parent not in link_names_in or j.child not in link_names_in:
            missing = j.parent if j.parent not in link_names_in else j.child
            raise HandDescriptionError(f"{path}: joint '{j.name}' refers to link '{missing}', which does not exist")
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)
        axis = np.array([1.0, 0, 0]) if j.axis is None else np.asarray(j.axis, dtype=np.float64)
        if j.type == "fixed":
            axis, lo, hi = np.zeros(3), 0.0, 0.0
        elif j.type == "continuous":
            lo, hi = -np.inf, np.inf
        else:
            lo, hi = float(j.limit.lower), float(j.limit.upper)
        if j.type != "fixed":
            axis = axis / np.linalg.norm(axis)
        mimic = None if j.mimic is None else (j.mimic.joint, float(j.mimic.multiplier or 1.0), float(j.mimic.offset or 0.0))
        raw_joints.append(JointDesc(j.name, j.type, link_names_in.index(j.parent), link_names_in.index(j.child),
                                    origin, axis, lo, hi, mimic))
    notes = _lock_zero_range_joints(path, raw_joints)
    link_order, joints = _topological(path, link_names_in, raw_joints)
    shapes = []
    for link in robot.links:
        li = link_order.index(link.name)
        for k, col in enumerate(link.collisions):
            where = f"{path}: link '{link.name}' collision {k}"
            xform = np.eye(4) if col.origin is None else np.asarray(col.origin, dtype=np.float64)
            g = col.geometry
            if g.box is not None:
                shapes.append(ShapeDesc(li, "box", xform, 0.5 * np.asarray(g.box.size, dtype=np.float64), source=where))
            elif g.sphere is not None:
                shapes.append(ShapeDesc(li, "sphere", xform, np.array([g.sphere.radius, 0, 0], dtype=np.float64), source=where))
            elif g.cylinder is not None:
                shapes.append(ShapeDesc(li, "cylinder", xform,
                                        np.array([g.cylinder.radius, 0.5 * g.cylinder.length, 0.0]), source=where))
            elif g.mesh is not None:
                mesh_path = resolve_mesh_path(g.mesh.filename, base_dir, where)
                scale = 1.0 if g.mesh.scale is None else g.mesh.scale
                v, f = _load_mesh_file(mesh_path, scale, where)
                shapes.append(ShapeDesc(li, "mesh", xform, np.zeros(3), v, f, source=where))
            else:
                raise HandDescriptionError(f"{where}: geometry has no box, sphere, cylinder or mesh")
    for s in shapes:
        if not np.all(np.isfinite(s.size)) or (s.kind != "mesh" and np.any(s.size[: {"box": 3, "sphere": 1}.get(s.kind, 2)] <= 0)):
            raise HandDescriptionError(f"{s.source}: {s.kind} has a non-positive or invalid size {s.size}")
    name = robot.name or os.path.splitext(os.path.basename(path))[0]
    return HandDescription(name, path, "urdf", link_order, joints, shapes, notes)


def _joint_motion(kind: str, axis: np.ndarray, q: float) -> np.ndarray:
    """M(q) of the module's joint convention: a rotation by q about axis, or a translation by q * axis."""
    M = np.eye(4)
    if kind == "prismatic":
        M[:3, 3] = q * axis
    else:
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        M[:3, :3] = np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * K @ K
    return M


def _lock_zero_range_joints(path: str, joints: list[JointDesc]) -> list[str]:
    """Repair: a revolute / prismatic joint with lower == upper cannot move, so it becomes a fixed joint at that
    value (its motion folded into the origin); a simulator refuses a joint of zero range. Returns the notes."""
    notes = []
    for j in joints:
        if j.kind in ("revolute", "prismatic") and j.lower == j.upper:
            followers = [f.name for f in joints if f.mimic is not None and f.mimic[0] == j.name]
            if followers:
                raise HandDescriptionError(
                    f"{path}: joint '{j.name}' has lower == upper = {j.lower}, so it cannot move, but "
                    f"{followers} mimic it; give it a range or make the joints fixed")
            j.origin = j.origin @ _joint_motion(j.kind, j.axis, j.lower)
            notes.append(f"joint '{j.name}' has lower == upper = {j.lower:g}: locked there as a fixed joint")
            j.kind, j.axis, j.lower, j.upper, j.mimic = "fixed", np.zeros(3), 0.0, 0.0, None
    return notes


def _topological(path: str, link_names: list[str], joints: list[JointDesc]):
    """Order links root first (depth first, children in file order); raise on cycles, forests, double parents."""
    parent_joint = {}
    for j in joints:
        if j.child in parent_joint:
            other = joints[parent_joint[j.child]].name
            raise HandDescriptionError(
                f"{path}: link '{link_names[j.child]}' is the child of two joints ('{other}' and '{j.name}'): "
                "kinematic loops are not supported")
        parent_joint[j.child] = joints.index(j)
    roots = [i for i in range(len(link_names)) if i not in parent_joint]
    if not roots:
        raise HandDescriptionError(f"{path}: the joints form a cycle (every link has a parent); a hand must be a tree")
    if len(roots) > 1:
        names = ", ".join(link_names[r] for r in roots)
        raise HandDescriptionError(f"{path}: the links are not connected into one tree; roots found: {names}")
    children = {i: [] for i in range(len(link_names))}
    for j in joints:
        children[j.parent].append(j)
    order, ordered_joints, stack = [roots[0]], [], list(reversed(children[roots[0]]))
    while stack:
        j = stack.pop()
        if j.child in order:
            raise HandDescriptionError(f"{path}: joint '{j.name}' closes a cycle at link '{link_names[j.child]}'")
        order.append(j.child)
        ordered_joints.append(j)
        stack.extend(reversed(children[j.child]))
    if len(order) != len(link_names):
        lost = [link_names[i] for i in range(len(link_names)) if i not in order]
        raise HandDescriptionError(f"{path}: links {lost} are not reachable from the root: the joints contain a cycle")
    remap = {old: new for new, old in enumerate(order)}
    for j in ordered_joints:
        j.parent, j.child = remap[j.parent], remap[j.child]
    names = {j.name for j in ordered_joints}
    by_name = {j.name: j for j in ordered_joints}
    for j in ordered_joints:
        if j.mimic is not None:
            leader = j.mimic[0]
            if leader not in names:
                raise HandDescriptionError(f"{path}: joint '{j.name}' mimics '{leader}', which does not exist")
            seen = {j.name}
            while by_name[leader].mimic is not None:
                if leader in seen:
                    raise HandDescriptionError(f"{path}: mimic joints form a loop through '{leader}'")
                seen.add(leader)
                leader = by_name[leader].mimic[0]
            if by_name[leader].kind == "fixed":
                raise HandDescriptionError(f"{path}: joint '{j.name}' mimics the fixed joint '{leader}'")
    return [link_names[i] for i in order], ordered_joints


# ----------------------------------------------------------------------------------------------------------- MJCF

_MJ_SUPPORTED_JOINTS = {2: "prismatic", 3: "revolute"}  # mjJNT_SLIDE, mjJNT_HINGE


def _quat_wxyz_to_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _pose(pos, quat=None) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = pos
    if quat is not None:
        T[:3, :3] = _quat_wxyz_to_matrix(quat)
    return T


def read_mjcf(path: str) -> HandDescription:
    """MJCF through mujoco's compiler: bodies, hinge / slide joints, collision geoms, joint equality couplings.

    A body with several joints becomes a chain of virtual links named '<body>/<joint>'. A free joint on a root
    body is dropped (the wrist pose replaces it); ball joints are refused.
    """
    import mujoco

    try:
        m = mujoco.MjModel.from_xml_path(path)
    except Exception as e:
        raise HandDescriptionError(f"{path}: mujoco could not compile the MJCF: {e}") from e
    notes = []
    body_name = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in range(m.nbody)]
    joint_name = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(m.njnt)]
    link_names = [body_name[0]]
    link_of_body = {0: 0}
    joints: list[JointDesc] = []
    for b in range(1, m.nbody):
        parent_link = link_of_body[int(m.body_parentid[b])]
        body_frame = _pose(m.body_pos[b], m.body_quat[b])
        jadr, jnum = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        chain = []
        for j in range(jadr, jadr + jnum):
            t = int(m.jnt_type[j])
            if t == mujoco.mjtJoint.mjJNT_FREE:
                notes.append(f"free joint '{joint_name[j]}' dropped: the wrist pose places the root")
                continue
            if t not in _MJ_SUPPORTED_JOINTS:
                raise HandDescriptionError(
                    f"{path}: joint '{joint_name[j]}' is a ball joint; supported: hinge, slide (and a root free joint)")
            chain.append(j)
        if not chain:
            link_names.append(body_name[b])
            link_of_body[b] = len(link_names) - 1
            joints.append(JointDesc(f"{body_name[b]}_fixed", "fixed", parent_link, link_of_body[b], body_frame,
                                    np.zeros(3), 0.0, 0.0))
            continue
        prev, origin = parent_link, body_frame
        for k, j in enumerate(chain):
            last = k == len(chain) - 1
            link_names.append(body_name[b] if last else f"{body_name[b]}/{joint_name[j]}")
            child = len(link_names) - 1
            kind = _MJ_SUPPORTED_JOINTS[int(m.jnt_type[j])]
            axis = np.asarray(m.jnt_axis[j], dtype=np.float64)
            axis = axis / np.linalg.norm(axis)
            limited = bool(m.jnt_limited[j]) if hasattr(m, "jnt_limited") else True
            lo, hi = (float(m.jnt_range[j][0]), float(m.jnt_range[j][1])) if limited else (-np.inf, np.inf)
            if kind == "revolute" and not limited:
                kind = "continuous"
            anchor = np.asarray(m.jnt_pos[j], dtype=np.float64)
            joints.append(JointDesc(joint_name[j], kind, prev, child, origin @ _pose(anchor), axis, lo, hi,
                                    post=_pose(-anchor)))
            prev, origin = child, np.eye(4)
        link_of_body[b] = len(link_names) - 1
    # joint couplings: equality constraints of type joint, q1 = c0 + c1 q2 (linear part only)
    for e in range(m.neq):
        if int(m.eq_type[e]) != mujoco.mjtEq.mjEQ_JOINT:
            continue
        j1, j2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        c = m.eq_data[e][:5]
        if j2 < 0:
            notes.append(f"equality on '{joint_name[j1]}' alone (joint locked) ignored")
            continue
        if np.any(np.abs(c[2:]) > 1e-12):
            notes.append(f"coupling {joint_name[j1]}<-{joint_name[j2]} has non-linear terms; only the linear part is used")
        for jd in joints:
            if jd.name == joint_name[j1]:
                jd.mimic = (joint_name[j2], float(c[1]), float(c[0]))
    shapes = []
    for g in range(m.ngeom):
        if int(m.geom_contype[g]) == 0 and int(m.geom_conaffinity[g]) == 0:
            continue
        b = int(m.geom_bodyid[g])
        if b == 0:
            continue  # world geoms (floors, tables) are not part of the hand
        where = f"{path}: geom {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or g} of body '{body_name[b]}'"
        xform = _pose(m.geom_pos[g], m.geom_quat[g])
        size = np.asarray(m.geom_size[g], dtype=np.float64)
        t = int(m.geom_type[g])
        li = link_of_body[b]
        # a body's geoms are in the body frame, i.e. the last link of its joint chain after `post`
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            shapes.append(ShapeDesc(li, "box", xform, size.copy(), source=where))
        elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
            shapes.append(ShapeDesc(li, "sphere", xform, np.array([size[0], 0, 0]), source=where))
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            shapes.append(ShapeDesc(li, "capsule", xform, np.array([size[0], size[1], 0]), source=where))
        elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            shapes.append(ShapeDesc(li, "cylinder", xform, np.array([size[0], size[1], 0]), source=where))
        elif t in (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            if t == mujoco.mjtGeom.mjGEOM_MESH:
                mid = int(m.geom_dataid[g])
                va, vn = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
                fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
                v = np.asarray(m.mesh_vert[va:va + vn], dtype=np.float64)
                f = np.asarray(m.mesh_face[fa:fa + fn], dtype=np.int64)
            else:
                import trimesh

                ico = trimesh.creation.icosphere(subdivisions=2)
                v, f = np.asarray(ico.vertices) * size, np.asarray(ico.faces)
                notes.append(f"{where}: ellipsoid tessellated into a mesh")
            shapes.append(ShapeDesc(li, "mesh", xform, np.zeros(3), v, f, source=where))
        else:
            notes.append(f"{where}: geom type {t} (plane / height field / SDF) skipped")
    name = os.path.splitext(os.path.basename(path))[0]
    return HandDescription(name, path, "mjcf", link_names, joints, shapes, notes)
