"""The final check of grasps on the full object mesh, the validity rule, and the assembly of a `Grasps` batch.

Runs on FK-only buffers (no gradients). Thresholds come from the caller's options (a PlanOptions, or any
object with the fields named below): the planner, the fitter, the scene planner and the simulator all judge
grasps with the thresholds they were given.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .devices import check_same_device
from .grasps import Grasps
from .kernels import checks as check_kernels
from .kernels import wrench as wrench_kernels
from .kinematics import check_pose, forward_kinematics, to_pose_array, transform_samples
from .pregrasp import pregrasp_poses, squeeze_poses
from .search import PLAN_TERMS, chunk_ranges, evaluate, map_in_threads, search_field, worker_threads
from .squeeze_force import squeeze_targets
from .types import HandModel, ObjectModel

__all__ = ["final_check", "measure", "object_penetration_mm", "proof_field", "is_valid", "opposition", "assemble_grasps", "empty_grasps",
           "wrench_score", "joint_chains", "drive_limits", "contact_wrench_resistance"]


def final_check(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options=None) -> dict:
    """Penetration, contacts and the wrench test of each grasp, on the full object mesh (measure()).

    Uses the hand's dense check samples (check_samples_per_link) and all object samples. options: PlanOptions
    (default PlanOptions()); its final-check fields are read (contact_distance, friction, ..., memory_budget_mb).
    """
    from .options import PlanOptions

    check_same_device(hand, obj)
    return measure(hand, obj, check_pose(hand, pose), options or PlanOptions())


def proof_field(obj: ObjectModel, opt):
    """The ObjectField struct that lets the hand -> object depth skip exact queries (kernels.field
    field_proves_outside), or None: only for a closed mesh (a watertight, normal-signed one; winding-number signs
    can jump, so open meshes and clouds always query) with opt.object_field on (the planner's field, cached)."""
    from .options import PlanOptions

    if not isinstance(opt, PlanOptions) or not opt.object_field or obj.is_cloud or not obj.watertight:
        return None
    if obj.sign_method != ObjectModel.SIGN_NORMAL:
        return None
    field = search_field(obj, opt)
    return None if field is None else field.struct


def measure(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt, depths: bool = True,
            contacts: bool = True) -> dict:
    """final_check of poses that are already validated (float [B, D] of this hand): the planner's own seeds and
    results skip check_pose. For callers that read only part of it: depths=False skips the penetration queries and
    the wrench test (penetration_mm, self_penetration_mm and wrench_resistance are NaN: contacts only);
    contacts=False skips the contact and wrench kernels (opposition and wrench_resistance NaN, the contact counts
    and fingers -1: depths only). Returns numpy arrays [B]:

    penetration_mm: deepest of hand-in-object and object-in-hand; self_penetration_mm;
    contact_count: links with a surface sample within opt.contact_distance of the object (inside counts);
    opposition: -(smallest dot product of two touching links' contact normals): 1 for an antipodal pair, 0 with all
    contacts at right angles or on one side;
    contact_fingers: distinct fingers (HandModel.link_finger) among the touching links; hand_fingers: the hand's
    finger_count (what is_valid caps min_contact_fingers at); touching_fingers: bit f set when finger f touches;
    wrench_resistance: in [0, 1], 1 - the largest share of a push along +-x, +-y, +-z (opt.push_force N at the centre
    of mass) that forces in the contacts' friction cones (opt.friction, opt.torsional_friction), within the
    drives' torques (drive_limits), cannot resist; 1 = all six resisted, 0 = none (kernels/wrench.py). One
    contact per touching link: its mean object point and normal.
    """
    d = hand.device
    keys = ("penetration_mm", "self_penetration_mm", "contact_count", "opposition", "contact_fingers",
            "hand_fingers", "touching_fingers", "wrench_resistance")
    ints = ("contact_count", "contact_fingers", "hand_fingers", "touching_fingers")
    out = {k: [] for k in keys}
    chain = wp.array(joint_chains(hand), dtype=int, device=d)
    finger_of = _finger_matrix(hand)
    com = np.asarray(obj.center_of_mass, dtype=np.float64)
    length = max(0.5 * obj.extent, 0.01)
    field = proof_field(obj, opt) if depths else None

    def one(a, b):
        B = b - a
        nan = np.full(B, np.nan)
        res = {}
        link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose[a:b]))
        res["penetration_mm"], res["self_penetration_mm"] = (
            _depths_mm(hand, obj, link_rot, link_pos, field, self_too=True) if depths else (nan, nan))
        if not contacts:
            none = np.full(B, -1, np.int64)
            res.update(opposition=nan, wrench_resistance=nan, contact_count=none, contact_fingers=none,
                       touching_fingers=none, hand_fingers=np.full(B, hand.finger_count))
            return res
        surf, _ = transform_samples(hand, link_rot, link_pos, "surface")
        samples, normal_sum, point_sum = check_kernels.links_in_contact(hand, obj, opt.contact_distance, surf)
        touching = samples.numpy() > 0
        res["opposition"] = opposition(normal_sum.numpy())
        res["contact_count"] = touching.sum(axis=1)
        fingers = touching.astype(np.int64) @ finger_of > 0  # [B, F]
        res["contact_fingers"] = fingers.sum(axis=1)
        res["touching_fingers"] = fingers.astype(np.int64) @ (1 << np.arange(fingers.shape[1], dtype=np.int64))
        res["hand_fingers"] = np.full(B, hand.finger_count)
        if not depths:  # contacts only
            res["wrench_resistance"] = nan
            return res
        residual = wp.zeros((B, 6), dtype=float, device=d)
        violation = wp.zeros((B, 6), dtype=float, device=d)
        limits = wp.array(drive_limits(hand, pose[a:b], opt).astype(np.float32), dtype=float, device=d)
        wrench_kernels.grasp_wrench_resistance(hand, link_rot, link_pos, samples, normal_sum, point_sum, chain, limits,
                                               com, opt.push_force, length, opt.friction, opt.torsional_friction,
                                               opt.wrench_sweeps, residual, violation)
        res["wrench_resistance"] = wrench_score(residual.numpy(), violation.numpy())
        return res

    for res in check_chunks(one, hand, opt, len(pose)):
        for k in keys:
            out[k].append(res[k])
    if not out["opposition"]:
        return {k: np.zeros(0, dtype=np.int64 if k in ints else np.float64) for k in out}
    return {k: np.concatenate(v).astype(np.int64 if k in ints else np.float64) for k, v in out.items()}


def object_penetration_mm(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt) -> np.ndarray:
    """measure()'s penetration_mm [B] alone (deepest of hand-in-object and object-in-hand, mm), for callers that
    read nothing else (seed filter, approach check): no self-penetration, contact or wrench launches."""
    field = proof_field(obj, opt)

    def one(a, b):
        link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose[a:b]))
        return _depths_mm(hand, obj, link_rot, link_pos, field, self_too=False)[0]

    out = check_chunks(one, hand, opt, len(pose))
    return np.concatenate(out).astype(np.float64) if out else np.zeros(0)


def _depths_mm(hand: HandModel, obj: ObjectModel, link_rot, link_pos, field, self_too: bool):
    """(deepest of hand-in-object and object-in-hand [B] mm, self-penetration [B] mm or None) of posed hands."""
    d, B = hand.device, link_rot.shape[0]
    dense, _ = transform_samples(hand, link_rot, link_pos, "check")
    depth_h, depth_o = (wp.zeros(B, dtype=float, device=d) for _ in range(2))
    depth_s = wp.zeros(B, dtype=float, device=d) if self_too else None
    check_kernels.penetration_depths(hand, obj, link_rot, link_pos, dense, obj.surface_points,
                                     float(2.0 * obj.extent), depth_h, depth_o, depth_s, field=field)
    return 1e3 * np.maximum(depth_h.numpy(), depth_o.numpy()), (1e3 * depth_s.numpy() if self_too else None)


def check_chunks(fn, hand: HandModel, opt, total: int) -> list:
    """[fn(a, b) for the chunks (a, b) of range(total)], in chunk order: chunks within the memory budget
    (chunk_size) and, on a CPU device, split over the search's worker threads (search.worker_threads, at least
    MIN_GRASPS_PER_THREAD poses each; Warp releases the GIL inside a CPU launch). A pose's result does not depend
    on its chunk, so the checks are the same for any thread count."""
    n_threads = worker_threads(hand.device, opt)
    return map_in_threads(lambda a, b, stop: fn(a, b), chunk_ranges(hand, opt, PLAN_TERMS, total, n_threads),
                          n_threads, lambda: _load_check_kernels(hand.device), name="warpgrasp-check")


def _load_check_kernels(device) -> None:
    """Load the check's kernel modules before the workers start (Warp does not lock a module's first load)."""
    from .kernels import hand_shapes, kinematics

    for module in (kinematics, check_kernels, wrench_kernels, hand_shapes):
        wp.load_module(module, device=device)


def wrench_score(residual: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """wrench_resistance [B] from the wrench test's residual and drive-limit violation [B, 6] (kernels/wrench.py):
    per direction 1 - the larger of the two, clipped to [0, 1]; the worst direction counts."""
    return np.clip(1.0 - np.maximum(residual, violation), 0.0, 1.0).min(axis=1)


def contact_wrench_resistance(points, normals, center_of_mass=(0.0, 0.0, 0.0), push_force: float = 1.0,
                              friction: float = 0.6, torsional_friction: float = 0.02, length: float = 0.05,
                              sweeps: int = 100, device="cpu") -> np.ndarray:
    """The wrench test on point contacts without a hand (no drive limits): wrench_resistance [B] (measure()).

    points, normals: float [B, C, 3] or [C, 3], m, object frame; normals are unit and point out of the object (the
    finger pushes along -normal); a zero normal marks an empty slot. length (m) scales moments against forces.
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    if pts.ndim == 2:
        pts, nrm = pts[None], nrm[None]
    if pts.shape != nrm.shape or pts.ndim != 3 or pts.shape[2] != 3:
        raise ValueError(f"points and normals must both be [B, C, 3]; got {pts.shape} and {nrm.shape}")
    B, C, _ = pts.shape
    norm = np.linalg.norm(nrm, axis=2)
    count = (norm > 1e-9).astype(np.int32)
    nrm = np.where(count[..., None] > 0, nrm / np.maximum(norm, 1e-12)[..., None], 0.0)
    residual = wp.zeros((B, 6), dtype=float, device=device)
    violation = wp.zeros((B, 6), dtype=float, device=device)
    wrench_kernels.solve_wrench_resistance(
        device, wp.array(count, dtype=int, device=device),
        wp.array(pts.astype(np.float32), dtype=wp.vec3, device=device),
        wp.array(nrm.astype(np.float32), dtype=wp.vec3, device=device),
        wp.full((C, 1), -1, dtype=int, device=device), wp.zeros(1, dtype=int, device=device),
        wp.zeros((B, 1), dtype=wp.vec3, device=device), wp.zeros((B, 1), dtype=wp.vec3, device=device),
        wp.full((B, 1), 1e30, dtype=float, device=device), center_of_mass, push_force, length, friction,
        torsional_friction, sweeps, residual, violation)
    return wrench_score(residual.numpy(), violation.numpy())


def joint_chains(hand: HandModel) -> np.ndarray:
    """int [L, K]: the moving joints between each link and the root, nearest first, -1 padded (K >= 1).
    Joint j places link j + 1 (HandModel.joint_names)."""
    moving = hand.joint_type.numpy() != 0
    chains = []
    for link in range(hand.link_count):
        c, m = [], link
        while m > 0:
            if moving[m - 1]:
                c.append(m - 1)
            m = int(hand.link_parent[m])
        chains.append(c)
    K = max(1, max(len(c) for c in chains))
    return np.array([c + [-1] * (K - len(c)) for c in chains], dtype=np.int32)


def drive_limits(hand: HandModel, pose: np.ndarray, opt) -> np.ndarray:
    """float [B, J]: the torque (N m, revolute) or force (N, prismatic) each joint's drive can hold at the grasp:
    stiffness x (|squeeze target - q| + slack), the target squeeze_fraction toward the closed pose
    (pregrasp.squeeze_poses: the drive's reach, also under squeeze_mode "force", whose target asks each drive for
    the torque of cancelling contact forces); opt.joint_stiffness / joint_slack, prismatic_stiffness / prismatic_slack.
    Fixed joints: 1e30 (never limiting)."""
    kind = hand.joint_type.numpy()
    dof = np.maximum(hand.joint_dof.numpy(), 0)
    scale = hand.joint_scale.numpy().astype(np.float64)
    q = pose[:, 9:]
    target = squeeze_poses(hand, pose, opt)[:, 9:]
    move = np.abs(scale * (target[:, dof] - q[:, dof]))
    lim = np.where(kind == 2, opt.prismatic_stiffness * (move + opt.prismatic_slack),
                   opt.joint_stiffness * (move + opt.joint_slack))
    return np.where(kind == 0, 1e30, np.maximum(lim, 1e-6))


def _finger_matrix(hand: HandModel) -> np.ndarray:
    """int [L, F]: 1 where link l belongs to finger f."""
    m = np.zeros((hand.link_count, max(hand.finger_count, 1)), dtype=np.int64)
    own = hand.link_finger >= 0
    m[np.flatnonzero(own), hand.link_finger[own]] = 1
    return m


def opposition(normal_sum: np.ndarray) -> np.ndarray:
    """-(min over pairs of touching links of n_a . n_b) per grasp [B] from per-link normal sums [B, L, 3];
    0 with fewer than two touching links. A grasp squeezes the object only where contacts oppose."""
    length = np.linalg.norm(normal_sum, axis=2, keepdims=True)
    n = np.where(length > 1e-9, normal_sum / np.maximum(length, 1e-12), 0.0)
    dots = np.einsum("bli,bmi->blm", n, n)
    touching = (length[..., 0] > 1e-9)
    pair = touching[:, :, None] & touching[:, None, :]
    dots = np.where(pair, dots, np.inf)
    best = dots.reshape(len(n), -1).min(axis=1)
    return np.where(np.isfinite(best), -best, 0.0)


def is_valid(check: dict, options) -> np.ndarray:
    """The validity rule on a final_check result: bool [B]. Penetration (max_penetration_mm) and
    self-penetration (max_self_penetration_mm) within limits, at least min_contact_links links touching, two of them
    opposing each other (min_opposition), contacts on at least min_contact_fingers distinct fingers (at most the
    hand's finger count; 0 = off), a wrench_resistance of at least min_wrench_resistance (0 = off) and, where the
    check has one (assemble_grasps), an approach_penetration_mm within max_approach_penetration_mm (inf = off).
    options.replace(**warpgrasp.options.LEGACY_CHECK) gives the rule before issue 16."""
    ok = (within_penetration_limits(check, options)
          & (check["contact_count"] >= options.min_contact_links)
          & (check["opposition"] >= options.min_opposition))
    fingers = getattr(options, "min_contact_fingers", 0)
    if fingers > 0:
        ok &= check["contact_fingers"] >= np.minimum(fingers, check["hand_fingers"])
    resistance = getattr(options, "min_wrench_resistance", 0.0)
    if resistance > 0:
        ok &= check["wrench_resistance"] >= resistance
    return ok


def within_penetration_limits(check: dict, options) -> np.ndarray:
    """bool [B]: the penetration part of is_valid: penetration_mm <= max_penetration_mm, self_penetration_mm <=
    max_self_penetration_mm and, where the check has one, approach_penetration_mm <= max_approach_penetration_mm
    (inf = off)."""
    ok = ((np.asarray(check["penetration_mm"]) <= options.max_penetration_mm)
          & (np.asarray(check["self_penetration_mm"]) <= options.max_self_penetration_mm))
    approach = getattr(options, "max_approach_penetration_mm", float("inf"))
    if "approach_penetration_mm" in check and np.isfinite(approach):
        ok &= np.asarray(check["approach_penetration_mm"]) <= approach
    return ok


def empty_grasps(hand: HandModel, term_names=PLAN_TERMS) -> Grasps:
    """A Grasps batch of zero grasps of this hand."""
    return Grasps(hand.name, hand.dof_names, np.zeros((0, hand.pose_size)), np.zeros(0),
                  {t: np.zeros(0) for t in term_names}, np.zeros(0), np.zeros(0, dtype=np.int64),
                  np.zeros(0, dtype=bool))


# Pre-grasps tried in this order (backoff m, open fraction): the options' own (by default the grasp's wrist with the
# fingers 3% toward open), then the wrist backed off 5 cm with the fingers half open (the default before), then
# backed off fully open. measured: bench/results/pregrasp-modes-*-cpu-2026-12-16.json (PlanOptions.pregrasp_*)
PREGRASP_CANDIDATES = ((None, None), (0.05, 0.5), (0.05, 1.0))


def approach_check(hand: HandModel, obj: ObjectModel, pose: np.ndarray, pregrasp: np.ndarray, options,
                   points: int = 4) -> np.ndarray:
    """Deepest penetration (mm) [B] along the straight approach pregrasp -> grasp (wrist and joints interpolated
    as the shake test drives them), at `points` fractions 0, 1/points, ... before the grasp."""
    t = np.arange(points) / points
    path = pregrasp[None] + t[:, None, None] * (pose - pregrasp)[None]  # r6 interpolates fine: rotations match
    pen = object_penetration_mm(hand, obj, path.reshape(-1, pose.shape[1]), options)
    return pen.reshape(points, len(pose)).max(axis=0)


def choose_pregrasps(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options):
    """(pregrasp poses [B, D], approach penetration mm [B]): per grasp the first of PREGRASP_CANDIDATES whose
    approach stays within options.max_approach_penetration_mm, else the one that penetrates least."""
    best, best_pen = None, None
    for backoff, open_fraction in PREGRASP_CANDIDATES:
        o = options.replace(**{k: v for k, v in (("pregrasp_backoff", backoff),
                                                 ("pregrasp_open_fraction", open_fraction)) if v is not None})
        if best is None:
            best = pregrasp_poses(hand, pose, o)
            best_pen = approach_check(hand, obj, pose, best, options)
        else:  # only the grasps whose approach still penetrates try the next candidate
            rows = np.flatnonzero(best_pen > options.max_approach_penetration_mm)
            pre = pregrasp_poses(hand, pose[rows], o)
            pen = approach_check(hand, obj, pose[rows], pre, options)
            better = pen < best_pen[rows]
            best[rows[better]], best_pen[rows[better]] = pre[better], pen[better]
        if np.all(best_pen <= options.max_approach_penetration_mm):
            break
    return best, best_pen


def assemble_grasps(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options) -> Grasps:
    """Grasps of poses [B, D]: DiPGrasp energies (options' weights, full mesh), the final check, the pregrasp
    (choose_pregrasps) and squeeze poses (squeeze_force.squeeze_targets, options.squeeze_mode), and `valid` by
    is_valid with options' thresholds. terms gains self_penetration_mm, opposition, contact_fingers,
    wrench_resistance and approach_penetration_mm. In the given order (not sorted)."""
    if len(pose) == 0:
        return empty_grasps(hand)
    pose = check_pose(hand, pose)  # once: a search that diverged to NaN is reported here
    check_same_device(hand, obj)
    total, terms = evaluate(hand, obj, pose, options, PLAN_TERMS)
    chk = measure(hand, obj, pose, options)
    pregrasp, chk["approach_penetration_mm"] = choose_pregrasps(hand, obj, pose, options)
    for k in ("self_penetration_mm", "opposition", "wrench_resistance", "approach_penetration_mm"):
        terms[k] = chk[k]
    terms["contact_fingers"] = chk["contact_fingers"].astype(np.float64)
    return Grasps(hand.name, hand.dof_names, pose, total, terms, chk["penetration_mm"], chk["contact_count"],
                  is_valid(chk, options), pregrasp, squeeze_targets(hand, obj, pose, options))
