"""Mask-conditioned planning in a segmented scene cloud: grasp one instance, avoid every other point and the table.

The target instance's points become the object (`ObjectModel.from_points`: surfels, normals given or estimated).
Every other point off the table plane becomes one obstacle surfel cloud (voxel-thinned, cropped to the hand's
reach around the target), and the support plane a half-space. The search is the engine of warpgrasp.search
with the planner's terms and three more (search.SCENE_TERMS), the obstacles an argument of the same engine:

    collision_scene  hand collision samples vs the obstacle cloud   (kernels.energies.hand_object_barrier_kernel,
                     nearest obstacle points from kernels.matching.match_near_points_kernel, re-queried each step)
    object_scene     obstacle points vs the hand's shapes            (kernels.energies.launch_object_hand_barrier)
    table            hand collision samples vs the half-space        (kernels.scene.half_space_barrier_kernel)

each weighted by PlanOptions.weight_collision with the hand's object barrier threshold. Seeds sit on the target
only, on points whose normal does not face the table, and must start clear of the target, the obstacles and the
table. The final check (`scene_check`) adds the obstacle penetration (kernels.checks, hand samples into the
obstacle cloud and obstacle points into the hand), the depth below the table and a clearance from obstacles to the
planner's `final_check` on the target. Grasps are in the cloud's frame.

Partial clouds: space up to `SHELL_DEPTH` behind a visible obstacle surface counts as occupied (the side that the
nearest surfel's normal points away from); deeper points are not counted.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import warp as wp

from ..checks import empty_grasps, final_check, is_valid
from ..depenetrate import depenetrate
from ..devices import check_same_device
from ..errors import ObjectError, OptionsError
from ..grasps import Grasps
from ..kernels import checks as check_kernels
from ..kernels import scene as scene_kernels
from ..kinematics import forward_kinematics, hand_samples, to_pose_array, transform_samples
from ..object_model import estimate_normals, object_from_points
from ..option_base import is_number, whole_number
from ..options import PlanOptions
from ..planner import plan_metadata
from ..pregrasp import pregrasp_poses
from ..squeeze_force import squeeze_targets
from ..search import PLAN_TERMS, SCENE_TERMS, chunk_size, chunks, descend, evaluate
from ..seeds import seed_options, seed_poses
from ..squeeze import squeeze_refine
from ..types import HandModel, ObjectModel, SceneObstacles

__all__ = ["plan_in_scene", "scene_check", "fit_table_plane", "SceneObstacles", "build_obstacles", "SCENE_TERMS"]

SHELL_DEPTH = 0.035  # m: occupied depth behind visible obstacle surfaces, in the search and the check. With 2 cm
# a jaw finger passed 23 mm into a neighbour seen only from the front; with 5 cm the shell also filled the gaps
# between objects seen obliquely and no grasp was left (test scene: 3 objects 4 cm apart)
OBSTACLE_VOXEL = 0.003  # m: obstacle cloud thinned to one point per voxel
ON_TABLE_TOLERANCE = 0.004  # m: points this close to the table plane are the table (at least 3 sigma of its fit)
DEFAULT_CLEARANCE = 0.002  # m: valid grasps keep every hand surface sample this far from obstacles


# ------------------------------------------------------------------------------------------------ scene pieces
def fit_table_plane(points: np.ndarray, up_hint=None, iterations: int = 3):
    """Plane (a, b, c, d), unit normal, a x + b y + c z + d = 0, fitted to points [N, 3] by least squares with
    outlier trimming; the normal points toward up_hint (a point above the table, e.g. the target centroid)."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 3:
        raise ObjectError(f"cannot fit a table plane to {len(p)} points (need >= 3)")
    keep = np.ones(len(p), dtype=bool)
    for _ in range(iterations):
        c = p[keep].mean(0)
        _, _, vt = np.linalg.svd(p[keep] - c, full_matrices=False)
        n = vt[2]
        r = np.abs((p - c) @ n)
        thr = max(3.0 * np.median(r[keep]) * 1.4826, 1e-4)
        keep = r <= thr
        if keep.sum() < 3:
            break
    if up_hint is not None and (np.asarray(up_hint) - c) @ n < 0:
        n = -n
    return np.concatenate([n, [-n @ c]])


def _plane_of(table_plane):
    tp = np.asarray(table_plane, dtype=np.float64).ravel()
    if tp.shape != (4,) or not np.all(np.isfinite(tp)) or np.linalg.norm(tp[:3]) < 1e-9:
        raise OptionsError(f"table_plane must be 4 finite numbers (a, b, c, d) with a nonzero normal, got {table_plane}")
    return tp / np.linalg.norm(tp[:3])


def _up_guess(normals):
    """Without a table: the principal direction of the normals, signed toward the camera side."""
    m = normals.mean(0)
    return m / max(np.linalg.norm(m), 1e-12)


def _voxel_thin(points, normals, voxel):
    keys = np.floor(points / voxel).astype(np.int64)
    _, idx = np.unique(keys, axis=0, return_index=True)
    idx.sort()
    return points[idx], normals[idx]


def complete_by_symmetry(points, normals, up):
    """Add the visible points rotated 180 degrees about a vertical axis (along `up`) through the centre of their
    footprint (the box of their projection on the table, in the footprint's principal axes), with normals rotated
    alike; then thin to one point per voxel of the visible spacing. Exact for cylinders and boxes standing on the
    table, close for most household objects; it gives a one-view cloud a back side to grasp."""
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    a = np.cross(up, [1.0, 0, 0] if abs(up[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(up, a)
    xy = np.stack([points @ a, points @ b], axis=1)
    mean = xy.mean(0)
    _, vecs = np.linalg.eigh(np.cov((xy - mean).T))
    local = (xy - mean) @ vecs
    centre_xy = mean + vecs @ (0.5 * (local.min(0) + local.max(0)))
    centre = centre_xy[0] * a + centre_xy[1] * b
    h_p = points - np.outer(points @ up, up)
    h_n = normals - np.outer(normals @ up, up)
    mir_p = points - 2.0 * (h_p - centre)
    mir_n = normals - 2.0 * h_n
    from scipy.spatial import cKDTree

    spacing = float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))
    far = cKDTree(points).query(mir_p)[0] > 1.5 * spacing  # keep the visible points where both exist
    return np.concatenate([points, mir_p[far]]), np.concatenate([normals, mir_n[far]])


def hand_reach(hand: HandModel) -> float:
    """Radius (m) around the palm seed that an open hand can occupy: collision samples at the open pose from the
    root origin, plus the largest palm offset."""
    pose = np.concatenate([np.zeros(3), [1, 0, 0, 0, 1, 0], hand.open_q])[None]
    pts, _ = hand_samples(hand, pose, "collision")
    return float(np.linalg.norm(pts[0], axis=1).max() + hand.spec.palm_offset[1])


def build_obstacles(hand, points, normals, labels, target, plane, viewpoint=None, on_table=ON_TABLE_TOLERANCE,
                    crop_box=None, device=None):
    """SceneObstacles from every non-target point off the table plane (within crop_box (lo, hi) when given)."""
    sel = labels != target
    pts = points[sel]
    nrm = None if normals is None else normals[sel]
    lab = labels[sel]
    if plane is not None:
        off = pts @ plane[:3] + plane[3] > on_table
        pts, lab = pts[off], lab[off]
        nrm = None if nrm is None else nrm[off]
    if crop_box is not None:
        inside = np.all((pts >= crop_box[0]) & (pts <= crop_box[1]), axis=1)
        pts, lab = pts[inside], lab[inside]
        nrm = None if nrm is None else nrm[inside]
    if len(pts) < 4:
        return SceneObstacles(None, plane, SHELL_DEPTH)
    if nrm is None:  # per instance, so each one's normals point away from its own centroid (or to the camera)
        nrm = np.zeros_like(pts)
        for k in np.unique(lab):
            m = lab == k
            if m.sum() >= 4:
                nrm[m] = estimate_normals(pts[m], viewpoint=viewpoint)
            else:
                nrm[m] = plane[:3] if plane is not None else np.array([0.0, 0.0, 1.0])
    pts, nrm = _voxel_thin(pts, nrm, OBSTACLE_VOXEL)
    if len(pts) < 4:
        return SceneObstacles(None, plane, SHELL_DEPTH)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cloud = object_from_points(pts, nrm, name="obstacles", device=device, num_samples=min(len(pts), 4096),
                                   closed=False)  # one-sided views: the winding number is meaningless there
    return SceneObstacles(cloud, plane, SHELL_DEPTH)


# ---------------------------------------------------------------------------------------------------- search
def optimize_in_scene(hand, obj, scene: SceneObstacles, pose, opt: PlanOptions, steps=None):
    """The planner's batched local search with the scene terms; returns the optimised poses."""
    steps = opt.total_steps if steps is None else int(steps)
    return descend(hand, obj, pose, opt, steps, opt.inner_steps, PLAN_TERMS + SCENE_TERMS, obstacles=scene,
                   cuda_graph=opt.cuda_graph)


def finish_in_scene(hand, obj, scene: SceneObstacles, pose, opt: PlanOptions, clearance=DEFAULT_CLEARANCE):
    """The planner's finishing steps on the target (warpgrasp.depenetrate, then warpgrasp.squeeze: fingers closed
    onto the surface, where the search leaves them hovering beyond the 1 mm contact distance). Neither step sees the
    obstacles or the table, so a grasp keeps its finished pose only where that pose passes the scene check or its
    search pose did not: finishing never turns a valid scene grasp into an invalid one."""
    if len(pose) == 0:
        return pose
    finished = squeeze_refine(hand, obj, depenetrate(hand, obj, pose, opt), opt)
    was_valid = _scene_valid(scene_check(hand, obj, scene, pose, opt), opt, clearance)
    now_valid = _scene_valid(scene_check(hand, obj, scene, finished, opt), opt, clearance)
    keep_search = was_valid & ~now_valid
    return np.where(keep_search[:, None], pose, finished)


def evaluate_scene_energy(hand, obj, scene, pose, opt):
    """(total [B], terms {name: [B]}) with the scene terms."""
    return evaluate(hand, obj, pose, opt, PLAN_TERMS + SCENE_TERMS, obstacles=scene)


# ----------------------------------------------------------------------------------------------------- check
def scene_check(hand: HandModel, obj: ObjectModel, scene: SceneObstacles, pose, options=None) -> dict:
    """planner.final_check on the target plus, per grasp [B]: obstacle_penetration_mm (hand check samples into the
    obstacle cloud, up to SHELL_DEPTH deep, and obstacle points into the hand's shapes), table_penetration_mm
    (deepest check sample below the plane), obstacle_distance_mm (closest hand surface sample to an obstacle
    point's surfel, capped at 50 mm)."""
    opt = options or PlanOptions()
    pose = np.asarray(pose, dtype=np.float64)
    out = final_check(hand, obj, pose, opt)
    d = hand.device
    B = len(pose)
    obs_pen, table_pen, obs_dist = np.zeros(B), np.zeros(B), np.full(B, 50.0)
    cap = 0.05
    for a, b in chunks(B, chunk_size(hand, opt)):
        n = b - a
        link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose[a:b]))
        dense, _ = transform_samples(hand, link_rot, link_pos, "check")
        surf, _ = transform_samples(hand, link_rot, link_pos, "surface")
        if scene.cloud is not None:
            c = scene.cloud
            depth_h, depth_o = wp.zeros(n, dtype=float, device=d), wp.zeros(n, dtype=float, device=d)
            check_kernels.penetration_depths(hand, c, link_rot, link_pos, dense, c.surface_points, scene.shell_depth,
                                             depth_h, depth_o)
            dist = wp.full(n, cap, dtype=float, device=d)
            scene_kernels.min_distance(c.mesh.id, cap, surf, dist)
            dist_np = dist.numpy()
            obs_pen[a:b] = 1e3 * np.maximum(depth_h.numpy(), depth_o.numpy())
            obs_dist[a:b] = 1e3 * np.where(obs_pen[a:b] > 0, 0.0, dist_np)
        if scene.plane is not None:
            depth_t = wp.zeros(n, dtype=float, device=d)
            scene_kernels.below_plane_depth(scene.plane, dense, depth_t)
            table_pen[a:b] = 1e3 * depth_t.numpy()
    out.update(obstacle_penetration_mm=obs_pen, table_penetration_mm=table_pen, obstacle_distance_mm=obs_dist)
    return out


def _scene_valid(chk, opt, clearance):
    """checks.is_valid on the target plus the scene's own limits: obstacles, table, clearance."""
    return (is_valid(chk, opt)
            & (chk["obstacle_penetration_mm"] <= opt.max_penetration_mm)
            & (chk["table_penetration_mm"] <= opt.max_penetration_mm)
            & (chk["obstacle_distance_mm"] >= 1e3 * clearance))


# ----------------------------------------------------------------------------------------------------- seeds
def _scene_seeds(hand, obj, scene, count, rng, opt):
    """Seeds on the target (planner.seeds), from points whose normal does not face the table, re-drawn farther
    out while they collide with the target, an obstacle or the table (seed_retries rounds), then dropped; a seed
    whose wrist lies below the table is dropped too."""
    pts, nrm = obj.numpy_surface()
    if scene.plane is not None:
        up = scene.plane[:3]
        ok_pts = (nrm @ up > -0.3) & (pts @ up + scene.plane[3] > 0)
        if ok_pts.sum() >= 1:
            pts, nrm = pts[ok_pts], nrm[ok_pts]
    poses = seed_poses(hand, pts, nrm, count, rng, **seed_options(hand, opt))
    ok = np.zeros(count, dtype=bool)
    for round_ in range(opt.seed_retries + 1):
        todo = np.flatnonzero(~ok)
        if len(todo) == 0:
            break
        if round_ > 0:
            poses[todo] = seed_poses(hand, pts, nrm, len(todo), rng, offset_scale=1.25 ** round_,
                                     start=int(rng.integers(len(pts))), **seed_options(hand, opt))
        chk = scene_check(hand, obj, scene, poses[todo], opt.replace(contact_distance=1e-4))
        free = ((chk["penetration_mm"] <= 0) & (chk["obstacle_penetration_mm"] <= 0)
                & (chk["table_penetration_mm"] <= 0))
        if scene.plane is not None:
            free &= poses[todo, :3] @ scene.plane[:3] + scene.plane[3] > 0
        ok[todo] = free
    return poses[ok]


# ------------------------------------------------------------------------------------------------ entry point
def _check_inputs(points, normals, labels, target):
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ObjectError(f"points must have shape [N, 3], got {tuple(pts.shape)}")
    lab = np.asarray(labels)
    if lab.ndim != 1 or len(lab) != len(pts):
        raise ObjectError(f"labels must have one entry per point: got shape {tuple(lab.shape)} for {len(pts)} points")
    if not np.issubdtype(lab.dtype, np.integer):
        if not np.all(np.isfinite(lab)) or np.any(lab != np.round(lab)):
            raise ObjectError("labels must be integers (instance ids: 0 table, 1..K objects)")
    lab = lab.astype(np.int64)
    bad = ~np.all(np.isfinite(pts), axis=1)
    if bad.any():
        raise ObjectError(f"the scene cloud has {int(bad.sum())} NaN / infinite points (first at index "
                          f"{int(np.flatnonzero(bad)[0])}); drop them (and their labels) before planning")
    nrm = None
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape != pts.shape:
            raise ObjectError(f"normals have shape {tuple(nrm.shape)}, points {tuple(pts.shape)}; they must match")
        length = np.linalg.norm(nrm, axis=1)
        if not np.all(np.isfinite(nrm)) or np.any(length < 1e-9):
            raise ObjectError("normals contain NaN, infinite or zero-length vectors; pass normals=None to estimate them")
        nrm = nrm / length[:, None]
    target = whole_number(target, "target")
    count = int((lab == target).sum())
    if count == 0:
        present = ", ".join(str(v) for v in np.unique(lab)[:20])
        raise ObjectError(f"no points carry the target label {target} (labels present: {present or 'none'})")
    if count < 4:
        raise ObjectError(f"the target label {target} has only {count} points; a surface needs at least 4")
    return pts, nrm, lab, target


def plan_in_scene(hand: HandModel, points, normals, labels, target: int, num_grasps: int, seed: int = 0,
                  options: PlanOptions | None = None, table_plane=None, viewpoint=None,
                  clearance: float = DEFAULT_CLEARANCE, complete: bool = True) -> Grasps:
    """Plan `num_grasps` grasps of instance `target` in a segmented scene cloud (module docstring).

    points [N, 3] (m), normals [N, 3] or None (estimated, toward `viewpoint` when given, e.g. the camera
    position), labels int [N]; table_plane (a, b, c, d) or None: fitted to the label-0 points when there are
    any, else no table term. Grasps are in the cloud's frame, valid first by energy; valid means the planner's
    checks on the target plus no penetration (<= max_penetration_mm) of obstacles or the table and at least
    `clearance` (m) between the hand's surface samples and every obstacle. Target points on the table plane
    (segmentation bleed) are dropped from the target. metadata gains the scene checks' summary.
    """
    opt = options or PlanOptions()
    if not isinstance(opt, PlanOptions):
        raise OptionsError(f"options must be a PlanOptions, got {type(opt).__name__}")
    num_grasps = whole_number(num_grasps, "num_grasps")
    seed = whole_number(seed, "seed")
    if not is_number(clearance) or not 0 <= clearance <= 0.1:  # NaN fails this too
        raise OptionsError(f"clearance must be within [0, 0.1] m, got {clearance!r}")
    t0 = time.perf_counter()
    pts, nrm, lab, target = _check_inputs(points, normals, labels, target)
    tgt = lab == target
    if table_plane is not None:
        plane = _plane_of(table_plane)
    elif (lab == 0).sum() >= 3 and target != 0:
        plane = fit_table_plane(pts[lab == 0], up_hint=pts[tgt].mean(0))
    else:
        plane = None
    on_table = ON_TABLE_TOLERANCE
    if plane is not None:
        if (pts[tgt] @ plane[:3] + plane[3]).mean() < 0:
            plane = -plane  # the target stands on the free side
        table_pts = pts[lab == 0]
        if len(table_pts) >= 3:
            resid = np.abs(table_pts @ plane[:3] + plane[3])
            on_table = max(on_table, 3.0 * 1.4826 * float(np.median(resid)))
        keep = pts[tgt] @ plane[:3] + plane[3] > on_table
        if keep.sum() < 4:
            raise ObjectError(f"the target label {target} has {int(keep.sum())} points above the table plane; "
                              "nothing to grasp")
        idx = np.flatnonzero(tgt)[keep]
    else:
        idx = np.flatnonzero(tgt)
    t_pts = pts[idx]
    t_nrm = estimate_normals(t_pts, viewpoint=viewpoint) if nrm is None else nrm[idx]
    visible = len(t_pts)
    if complete:
        up = plane[:3] if plane is not None else _up_guess(t_nrm)
        t_pts, t_nrm = complete_by_symmetry(t_pts, t_nrm, up)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obj = object_from_points(t_pts, t_nrm, name=f"instance_{target}", device=hand.device, viewpoint=viewpoint)
    reach = hand_reach(hand)
    crop = (obj.bbox_min - reach, obj.bbox_max + reach)
    scene = build_obstacles(hand, pts, nrm, lab, target, plane, viewpoint, on_table, crop, hand.device)
    check_same_device(hand, obj)
    rng = np.random.default_rng(seed)
    seeds = _scene_seeds(hand, obj, scene, num_grasps, rng, opt) if num_grasps else np.zeros((0, hand.pose_size))
    pose = optimize_in_scene(hand, obj, scene, seeds, opt) if len(seeds) else seeds
    pose = finish_in_scene(hand, obj, scene, pose, opt, clearance)
    grasps = assemble_scene(hand, obj, scene, pose, opt, clearance)
    grasps.metadata.update(plan_metadata(hand, obj, opt, seed, num_grasps, len(seeds), time.perf_counter() - t0))
    grasps.metadata.update(frame="scene", target_label=target, target_points=int(visible), completed_points=int(len(t_pts) - visible),
                           obstacle_points=0 if scene.cloud is None else int(len(scene.cloud.vertices) // 7),
                           table_plane=None if plane is None else plane.tolist(), clearance=float(clearance))
    return grasps.sorted()


def assemble_scene(hand, obj, scene, pose, opt, clearance=DEFAULT_CLEARANCE) -> Grasps:
    """Grasps with energies (planner + scene terms), the scene check and validity."""
    if len(pose) == 0:
        return empty_grasps(hand, PLAN_TERMS + SCENE_TERMS)
    total, terms = evaluate_scene_energy(hand, obj, scene, pose, opt)
    chk = scene_check(hand, obj, scene, pose, opt)
    valid = _scene_valid(chk, opt, clearance)
    for k in ("self_penetration_mm", "opposition", "obstacle_penetration_mm", "table_penetration_mm",
              "obstacle_distance_mm"):
        terms[k] = chk[k]
    return Grasps(hand.name, hand.dof_names, pose, total, terms, chk["penetration_mm"], chk["contact_count"], valid,
                  pregrasp_poses(hand, pose, opt), squeeze_targets(hand, obj, pose, opt))
