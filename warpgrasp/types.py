"""Every warpgrasp data structure, with shapes, dtypes, units and frames.

HandModel and ObjectModel are static (built once, immutable, on one Warp device). Grasps is the batch that
changes. The grasp vector layout is defined once here and in README ("Grasp vector layout"):

    pose[b] = [ t (3, m) | r6 (6) | q (dof, rad or m) ]      D = 9 + dof

t is the wrist (hand root link) origin in the object frame, r6 the first two columns of the wrist rotation
matrix (see rotations.py), q the independent joints in `HandModel.dof_names` order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .kernels.hand_shapes import HandShapes

__all__ = ["HandModel", "ObjectModel", "SceneObstacles", "POSE_JOINT_START"]

POSE_JOINT_START = 9


@dataclass(frozen=True, eq=False)
class HandModel:
    """A robot hand on one device. Build with `warpgrasp.load_hand`. L links, J = L - 1 joints, S shapes."""

    name: str
    description_path: str  # absolute path of the URDF / MJCF it was read from
    spec: object  # HandSpec: palm, approach axis, open / closed poses, contact links, barrier thresholds
    device: str  # Warp device name, e.g. "cpu", "cuda:0"
    description: object  # HandDescription (numpy), kept for export, viewing and simulation

    link_names: tuple  # [L] topological order, root (the wrist) first
    link_parent: np.ndarray  # int [L], -1 for the root
    joint_names: tuple  # [J] joint j places link j + 1 (fixed joints included)
    dof_names: tuple  # [dof] independent joints, the order of pose[:, 9:]
    dof_lower: np.ndarray  # float64 [dof], rad or m (-inf for continuous joints)
    dof_upper: np.ndarray  # float64 [dof]
    open_q: np.ndarray  # float64 [dof], spec's open pose
    closed_q: np.ndarray  # float64 [dof], spec's closed pose
    palm_link: int  # link index of spec.palm_link
    approach_axis: np.ndarray  # float64 [3], unit, palm frame

    # Model arrays for the kinematics kernels (device arrays, shape [J] unless noted)
    joint_parent: wp.array  # int: parent link index
    joint_type: wp.array  # int: 0 fixed, 1 revolute / continuous, 2 prismatic
    joint_dof: wp.array  # int: index into q of the leader joint (-1 for fixed)
    joint_scale: wp.array  # float: q_joint = scale * q[dof] + offset (mimic rules; 1, 0 otherwise)
    joint_offset: wp.array  # float
    joint_axis: wp.array  # vec3: unit axis in the joint frame
    joint_origin_rot: wp.array  # mat33: parent link frame -> joint frame
    joint_origin_pos: wp.array  # vec3, m
    joint_post_rot: wp.array  # mat33: joint frame -> child link frame (identity for URDF)
    joint_post_pos: wp.array  # vec3, m

    # Surface samples of the contact links (points + outward normals, area weighted then FPS) [P]
    surface_link: wp.array  # int: link of each sample
    surface_local: wp.array  # vec3, m, link frame
    surface_normal_local: wp.array  # vec3, unit, link frame
    surface_inner: wp.array  # float: 1 on the grasping side (faces the closed hand's middle), else 0
    surface_groups: wp.array  # int [G + 1]: the samples as runs of one link, <= 32 each (contact map arg-min)

    # Collision samples on every link with geometry, for hand -> object penetration queries [Q]
    collision_link: wp.array  # int
    collision_local: wp.array  # vec3, m, link frame
    collision_normal_local: wp.array  # vec3, unit, link frame

    # Collision shapes, for object -> hand signed distance queries [S]
    shape_link: wp.array  # int
    shape_type: wp.array  # int: 0 box, 1 sphere, 2 capsule, 3 cylinder, 4 mesh
    shape_rot: wp.array  # mat33: link frame -> shape frame
    shape_pos: wp.array  # vec3, m
    shape_size: wp.array  # vec3: box half extents; sphere (r,0,0); capsule / cylinder (r, half length, 0)
    shape_mesh: wp.array  # uint64: wp.Mesh id for mesh shapes (0 otherwise), vertices in the shape frame
    shape_bound_radius: wp.array  # float, m: radius of a sphere around the shape centre holding the shape
    link_shape_start: wp.array  # int [L + 1]: shapes of link l are shape_link[start[l]:start[l + 1]]
    link_bound_centre: wp.array  # vec3 [L], m, link frame: centre of a sphere holding all the link's shapes
    link_bound_radius: wp.array  # float [L], m (-1 for links without shapes)

    # Dense collision samples for the final penetration check (more than the search uses) [C]
    check_link: wp.array  # int
    check_local: wp.array  # vec3, m, link frame
    check_normal_local: wp.array  # vec3, unit, link frame

    # Hand-only constants, computed once by load_hand
    self_collision_mask: np.ndarray  # int [L, L]: 1 where link a's samples are checked against link b's shapes
    shapes: HandShapes  # the shape_* / link_* arrays above plus the mask, as the one struct the kernels take
    link_finger: np.ndarray  # int [L]: finger of each link (0 .. finger_count - 1), -1 for the palm and the links
    # above it or shared by several fingers (hand_model.finger_membership: one finger per fingertip branch)
    finger_count: int  # fingers of the hand: tips below the palm with a moving joint between them and the palm

    _keep_alive: tuple = field(default=(), repr=False)  # wp.Mesh objects behind shape_mesh ids

    @property
    def dof(self) -> int:
        return len(self.dof_names)

    @property
    def pose_size(self) -> int:
        """D = 9 + dof, the length of one grasp vector."""
        return POSE_JOINT_START + self.dof

    @property
    def link_count(self) -> int:
        return len(self.link_names)

    @property
    def surface_count(self) -> int:
        return self.surface_link.shape[0]

    @property
    def collision_count(self) -> int:
        return self.collision_link.shape[0]

    @property
    def check_count(self) -> int:
        return self.check_link.shape[0]

    def numpy_samples(self, which: str = "surface"):
        """(link [P], points [P, 3], normals [P, 3]) of the surface or collision samples, as numpy."""
        if which == "surface":
            arrs = (self.surface_link, self.surface_local, self.surface_normal_local)
        elif which == "collision":
            arrs = (self.collision_link, self.collision_local, self.collision_normal_local)
        elif which == "check":
            arrs = (self.check_link, self.check_local, self.check_normal_local)
        else:
            raise ValueError(f"which must be 'surface', 'collision' or 'check', got {which!r}")
        return tuple(a.numpy() for a in arrs)

    def __repr__(self) -> str:
        return (f"HandModel(name={self.name!r}, dof={self.dof}, links={self.link_count}, "
                f"surface_samples={self.surface_count}, device={self.device!r})")


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """An object to grasp on one device, in its own frame (m). Build with `warpgrasp.load_object` or
    `ObjectModel.from_points`. N surface samples."""

    name: str
    device: str
    mesh: wp.Mesh  # BVH for closest-point and inside/outside queries
    vertices: np.ndarray  # float64 [V, 3], m (scale applied)
    faces: np.ndarray  # int64 [F, 3]
    sign_method: int  # how inside is decided: 0 normal (watertight), 1 winding number (open mesh, closed cloud),
    # 2 nearest cloud normal (one-sided views)
    surface_points: wp.array  # vec3 [N], m: FPS samples of the surface
    surface_normals: wp.array  # vec3 [N], unit, outward
    bbox_min: np.ndarray  # float64 [3], m
    bbox_max: np.ndarray  # float64 [3], m
    volume: float  # m^3 (0 for clouds and open meshes that could not be closed)
    mass: float  # kg, density * volume (or density * bbox volume * 0.5 when volume is unknown)
    center_of_mass: np.ndarray  # float64 [3], m
    inertia: np.ndarray  # float64 [3, 3], kg m^2 about the centre of mass
    scale: float = 1.0
    source: str = ""  # file path or "trimesh" / "points"
    is_cloud: bool = False  # True when built from a point cloud (mesh = surfels, see from_points)
    watertight: bool = True
    notes: tuple = ()  # repairs made while loading
    surface_face: np.ndarray | None = None  # int [N] face id of each surface sample (mesh objects)

    SIGN_NORMAL = 0
    SIGN_WINDING = 1
    SIGN_CLOUD = 2

    @property
    def surface_count(self) -> int:
        return self.surface_points.shape[0]

    @property
    def extent(self) -> float:
        """Longest side of the bounding box, m."""
        return float(np.max(self.bbox_max - self.bbox_min))

    def numpy_surface(self):
        """(points [N, 3], normals [N, 3]) as numpy."""
        return self.surface_points.numpy(), self.surface_normals.numpy()

    # ObjectModel.from_points(points, normals=None, ...) is warpgrasp.object_model.object_from_points, bound
    # there when the package loads, so that this module imports nothing above it.

    def __repr__(self) -> str:
        kind = "cloud" if self.is_cloud else ("mesh" if self.watertight else "open mesh")
        return (f"ObjectModel(name={self.name!r}, {kind}, faces={len(self.faces)}, samples={self.surface_count}, "
                f"extent={self.extent:.3f} m, mass={self.mass:.3f} kg, device={self.device!r})")


class SceneObstacles:
    """What the hand must avoid besides the object: an obstacle surfel cloud (ObjectModel or None) and a support
    plane (a, b, c, d), unit normal toward the free side, or None. shell_depth (m): how far behind a visible
    obstacle surface space counts as occupied (partial views)."""

    def __init__(self, cloud: ObjectModel | None, plane: np.ndarray | None, shell_depth: float = 0.035):
        self.cloud = cloud
        self.plane = None if plane is None else np.asarray(plane, dtype=np.float64)
        self.shell_depth = float(shell_depth)

    def __repr__(self):
        n = 0 if self.cloud is None else len(self.cloud.vertices) // 7
        return f"SceneObstacles(points={n}, plane={None if self.plane is None else np.round(self.plane, 4).tolist()})"
