"""Fit any hand to target contact maps (GenDexGrasp): random starts -> Adam on the device -> best start per map.

    grasps = fit_contact_map(hand, obj, target_map, num_starts=32, steps=300, seed=0)

E(pose) = w_c E_c + w_pen E_pen + w_j E_joint (+ w_self E_self):
    E_c     mean_o (C(o) - C_target(o))^2 (or mean |.|, FitOptions.contact_loss), C the contact map of
            warpgrasp.contact_maps on the map's object points,
    E_pen   GenDexGrasp-style linear penetration depth (m), both ways, each averaged over its samples: hand
            collision samples inside the object (mesh signed distance) + object samples inside the hand shapes
            (shape SDFs),
    E_joint the DiPGrasp joint-limit barrier (kernels/energies.joint_limit_barrier_kernel),
    E_self  the DiPGrasp finger self-collision barrier (off by default).
The fit is the search engine (warpgrasp.search) with search.FIT_TERMS and the maps as a ContactTarget: every
step (FK, queries, energies, backward, Adam, r6 re-orthonormalisation) runs on the device without a host round
trip, on CUDA captured once as a graph and replayed, and starts run in chunks that fit FitOptions.memory_budget_mb
(each chunk a whole number of maps). Grasps are target-major: grasp b fits map b // num_starts.

On a CPU the chunks run in FitOptions.threads worker threads (search.run_chunks, as the planner's; the grasps are
bit-identical for any thread count). The map's arg-mins are a grouped search (one group per link, whole links
skipped by a bound on D; the brute force's index) started from the previous arg-min, re-found every
FitOptions.contact_rematch_every steps; E_pen queries only hand samples near the object's box, from the object
field when FitOptions.object_field is on.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..checks import final_check, is_valid
from ..contact_maps import object_points
from ..devices import check_same_device
from ..errors import OptionsError
from ..grasps import Grasps
from ..kernels import contact_map as ck
from ..kinematics import check_pose
from ..object_field import field_or_none
from ..object_model import search_object
from ..option_base import whole_number
from ..options import PlanOptions
from ..pregrasp import pregrasp_poses
from ..rotations import axis_angle_to_matrix, matrix_to_r6, rotation_between
from ..search import FIT_TERMS, ContactTarget, Search, run_chunks, term_weights
from ..seeds import palm_in_root
from ..squeeze import squeeze_refine
from ..squeeze_force import squeeze_targets
from ..types import HandModel, ObjectModel
from .options import FitOptions

__all__ = ["fit_contact_map", "random_starts", "map_directions", "fit_field", "fit_check_options", "FIT_TERMS"]


def random_starts(hand: HandModel, obj: ObjectModel, count: int, rng: np.random.Generator,
                  options: FitOptions | None = None, points: np.ndarray | None = None,
                  target_maps: np.ndarray | None = None) -> np.ndarray:
    """`count` start poses [count, 9 + dof]: a direction u from the object centre (bbox centre), the palm
    origin at the object's support radius along u plus start_distance_scale * U(spec.palm_offset) beyond it,
    the palm approach axis along -u (facing the centre), a random roll, joints random within the limits
    (lower + joint_init_scale * U(0, 1) * range, GenDexGrasp) or at the open pose.

    u is uniform on the sphere (FitOptions.start_direction "random", GenDexGrasp), or with "map" points towards
    object points drawn from each target map (target_maps [K, N], count = K x S, target-major; see
    map_directions)."""
    opt = options or FitOptions()
    pts = obj.numpy_surface()[0] if points is None else np.asarray(points, dtype=np.float64)
    c = 0.5 * (obj.bbox_min + obj.bbox_max)
    if opt.start_direction == "map":
        if target_maps is None:
            raise OptionsError("FitOptions(start_direction='map') needs the target maps")
        u = map_directions(pts, c, np.asarray(target_maps, dtype=np.float64), count, rng, opt)
    else:
        u = rng.normal(size=(count, 3))
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    support = np.max((pts - c) @ u.T, axis=0)  # [count]
    lo, hi = hand.spec.palm_offset
    dist = support * opt.start_distance_scale + opt.start_distance_offset + rng.uniform(lo, hi, size=count)
    approach = -u
    R_align = rotation_between(np.broadcast_to(hand.approach_axis, (count, 3)), approach)
    R_roll = axis_angle_to_matrix(approach, rng.uniform(0, 2 * np.pi, size=count))
    R_palm = R_roll @ R_align
    palm_pos = c + u * dist[:, None]
    R_pr, t_pr = palm_in_root(hand, hand.open_q)
    R_root = R_palm @ R_pr.T
    t_root = palm_pos - np.einsum("bij,j->bi", R_root, t_pr)
    if opt.joint_init == "open":
        q = np.broadcast_to(hand.open_q, (count, hand.dof)).copy()
    else:
        lo_q = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.pi)
        hi_q = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.pi)
        q = lo_q + opt.joint_init_scale * rng.uniform(0, 1, size=(count, hand.dof)) * (hi_q - lo_q)
    return np.concatenate([t_root, matrix_to_r6(R_root), q], axis=1)


def _fit_chunks(hand, obj, pts, nrm, target, pose0, S, steps, opt, progress, threads=None, field=None):
    """Run the fit in chunks of whole maps, on CPU over worker threads (search.run_chunks; the result does not
    depend on the thread count): (poses [K S, D], unweighted terms {name: [K S]}, maps [K S, N])."""
    d, N = hand.device, pts.shape[0]
    loss = ck.LOSS_L1 if opt.contact_loss == "l1" else ck.LOSS_L2
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps * len(pose0), desc="fitting", unit="step", unit_scale=True, leave=False)

    def one(a, b, stop):
        maps = wp.array(np.asarray(target[a // S:-(-b // S)], dtype=np.float32), dtype=float, device=d)
        search = Search(hand, obj, pose0[a:b], opt, FIT_TERMS, target=ContactTarget(pts, nrm, maps, S, loss),
                        field=field)
        search.run(steps, opt.contact_rematch_every, (lambda n, m=b - a: bar.update(n * m)) if bar else None, stop)
        if stop.is_set():
            return None
        return search.pose.numpy().astype(np.float64), search.term_values(), search.cmap.numpy().astype(np.float64)

    try:
        parts = run_chunks(one, hand, opt, FIT_TERMS, len(pose0), threads, multiple=S, map_points=N)
    finally:
        if bar is not None:
            bar.close()
    if not parts:
        return np.zeros((0, hand.pose_size)), {t: np.zeros(0) for t in FIT_TERMS}, np.zeros((0, N))
    return (np.concatenate([p[0] for p in parts]), {t: np.concatenate([p[1][t] for p in parts]) for t in FIT_TERMS},
            np.concatenate([p[2] for p in parts]))


def fit_check_options(options: FitOptions) -> PlanOptions:
    """The PlanOptions whose thresholds judge fitted grasps (checks.final_check / is_valid): FitOptions'
    contact_distance, max_penetration_mm, min_contact_links, squeeze_refine_steps and squeeze_mode, the planner's
    rule otherwise. Pass it to warpgrasp.sim.relax as check_options so that relaxed fits are judged alike."""
    return PlanOptions(contact_distance=options.contact_distance,
                       max_penetration_mm=max(options.max_penetration_mm, 1e-9),
                       min_contact_links=int(options.min_contact_links),
                       squeeze_refine_steps=int(options.squeeze_refine_steps),
                       squeeze_mode=options.squeeze_mode)


def fit_field(obj: ObjectModel, options: FitOptions):
    """The object field E_pen reads under options (FitOptions.object_field): the fine grid over obj's box grown by
    field_band (the coarse grid, for far points the fit never queries, as small as it goes); built from the full
    mesh once and cached on disk (warpgrasp.object_field)."""
    band = float(options.field_band)
    return field_or_none(obj, spacing=float(options.field_spacing), band=band, coarse_spacing=max(band, 0.005),
                         reach=band)


def _check_target(target_map, N: int) -> np.ndarray:
    t = np.asarray(target_map, dtype=np.float64)
    if t.ndim == 1:
        t = t[None]
    if t.ndim != 2 or t.shape[1] != N:
        raise OptionsError(f"target_map has shape {tuple(np.shape(target_map))}; expected [K, {N}] or [{N}] (one value "
                           f"per object point; pass points= / normals= for maps on other points)")
    if not np.all(np.isfinite(t)):
        raise OptionsError(f"target_map row {int(np.argwhere(~np.all(np.isfinite(t), axis=1))[0, 0])} has NaN or "
                           f"infinite values")
    outside = (t < -1e-6) | (t > 1 + 1e-6)
    if outside.any():  # C(o) lies in [0, 1]: a map of other units (0-255, logits) would fit nonsense
        row = int(np.argwhere(outside.any(axis=1))[0, 0])
        raise OptionsError(f"target_map row {row} has values in [{t[row].min():.4g}, {t[row].max():.4g}]; contact "
                           f"values must lie within [0, 1]")
    return t


def map_directions(points: np.ndarray, centre: np.ndarray, target_maps: np.ndarray, count: int,
                   rng: np.random.Generator, options: FitOptions) -> np.ndarray:
    """Unit start directions [count, 3], count / K per map (target-major): from the centre towards an object
    point drawn with probability ~ C^start_map_power of that map, turned by Gaussian noise of start_map_jitter
    rad. A map with no contact (all ~0) draws uniformly."""
    K = len(target_maps)
    if count % K:
        raise OptionsError(f"{count} starts do not split evenly over {K} maps")
    S = count // K
    w = np.clip(target_maps, 0.0, None) ** options.start_map_power + 1e-12
    w /= w.sum(axis=1, keepdims=True)
    idx = np.concatenate([rng.choice(len(points), size=S, p=w[k]) for k in range(K)])
    u = points[idx] - centre
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    u = u + options.start_map_jitter * rng.normal(size=u.shape)  # small-angle turn of ~jitter rad
    return u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)


def fit_contact_map(hand: HandModel, obj: ObjectModel, target_map, num_starts: int | None = None,
                    steps: int | None = None, seed: int = 0, options: FitOptions | None = None, points=None,
                    normals=None, start_poses: np.ndarray | None = None, return_all: bool = False,
                    progress: bool = False) -> Grasps:
    """Fit `hand` to each target contact map [K, N] (or [N]) on `obj` (GenDexGrasp). Returns K Grasps, grasp k the
    lowest-final-energy start of map k (target order, not sorted), or all K x num_starts when return_all.

    points / normals: the object points [N, 3] the maps are defined on (default: obj's surface samples).
    start_poses: [K x S, 9 + dof] starts instead of random_starts (target-major). Grasps.terms: contact_error,
    penetration, joint_limit, self_collision (unweighted), contact_mae (mean |C - C_target|),
    self_penetration_mm; penetration_mm / contact_count / valid from checks.final_check on the full mesh. Each kept
    grasp ends as a planned one does: its fingers closed onto the object (warpgrasp.squeeze,
    FitOptions.squeeze_refine_steps; energy and terms stay those of the fitted pose).
    """
    opt = options or FitOptions()
    if not isinstance(opt, FitOptions):
        raise OptionsError(f"options must be a FitOptions, got {type(opt).__name__}")
    S = whole_number(opt.num_starts if num_starts is None else num_starts, "num_starts", minimum=1)
    steps = whole_number(opt.steps if steps is None else steps, "steps")
    seed = whole_number(seed, "seed")
    check_same_device(hand, obj)
    t0 = time.perf_counter()
    pts, nrm = object_points(obj, points, normals)
    target = _check_target(target_map, pts.shape[0])
    K = len(target)
    rng = np.random.default_rng(seed)
    if start_poses is None:
        pose0 = random_starts(hand, obj, K * S, rng, opt, pts.numpy(), target)
    else:
        pose0 = check_pose(hand, start_poses, "start_poses")
        if len(pose0) != K * S:
            raise OptionsError(f"start_poses has {len(pose0)} rows; need K x num_starts = {K} x {S}")
    field = fit_field(obj, opt) if opt.object_field else None
    t_start = time.perf_counter()
    pose, terms, cmap = _fit_chunks(hand, search_object(obj), pts, nrm, target, pose0, S, steps, opt, progress,
                                    field=field)
    w = term_weights(opt, FIT_TERMS)
    total = sum(w[t] * terms[t] for t in FIT_TERMS if w[t] > 0)
    terms["contact_mae"] = np.mean(np.abs(cmap - np.repeat(target, S, axis=0)), axis=1)
    target_index = np.repeat(np.arange(K), S)
    if not return_all:
        e = np.where(np.isfinite(total), total, np.inf).reshape(K, S)
        pick = np.arange(K) * S + np.argmin(e, axis=1)
        pose, total, target_index = pose[pick], total[pick], target_index[pick]
        terms = {k: v[pick] for k, v in terms.items()}
    t_search = time.perf_counter()
    popt = fit_check_options(opt)
    pose = squeeze_refine(hand, obj, pose, popt)  # close each finger onto the object (FitOptions.squeeze_refine_steps)
    chk = final_check(hand, obj, pose, popt)
    terms["self_penetration_mm"] = chk["self_penetration_mm"]
    terms["opposition"] = chk["opposition"]
    valid = is_valid(chk, popt)  # the planner's rule, so fitted and planned grasps are judged alike
    seconds = time.perf_counter() - t0
    meta = {"method": "gendex_fit", "object": obj.name, "object_source": obj.source, "seed": int(seed),
            "num_targets": int(K), "num_starts": S, "steps": steps, "options": opt.to_dict(),
            "target_index": target_index.tolist(), "device": hand.device, "seconds": seconds,
            "seconds_split": {"setup": t_start - t0, "search": t_search - t_start,
                              "final_check": time.perf_counter() - t_search}}
    return Grasps(hand.name, tuple(hand.dof_names), pose, total, terms, chk["penetration_mm"], chk["contact_count"],
                  valid, pregrasp_poses(hand, pose, popt), squeeze_targets(hand, obj, pose, popt), meta)
