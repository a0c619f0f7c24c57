"""spec.yaml: the facts about a hand that a URDF / MJCF does not say (schema in README, "Hand spec").

When a description has no spec, `infer_spec` guesses every field from the kinematics and reports what it chose.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import HandSpecError
from .option_base import is_number

__all__ = ["HandSpec", "read_spec", "infer_spec", "SPEC_KEYS"]

SPEC_KEYS = {
    "description", "palm_link", "approach_axis", "palm_offset", "open_pose", "closed_pose", "contact_links",
    "surface_samples_per_link", "collision_samples_per_link", "check_samples_per_link", "collision_exceptions", "barrier", "name",
    "seed_spread", "seed_narrow_roll",
}


@dataclass(frozen=True)
class HandSpec:
    """Hand facts for planning. Lengths in m, angles in rad, frames named by link."""

    description: str  # path of the URDF / MJCF, absolute after loading
    palm_link: str
    approach_axis: tuple  # (3,) unit vector in the palm frame, from the palm toward a held object
    palm_offset: tuple  # (min, max) m: seed distance of the palm origin from the object surface
    open_pose: dict  # independent joint name -> value, a wide-open hand
    closed_pose: dict  # independent joint name -> value, fingers closed
    contact_links: tuple  # links whose surface samples enter contact energies and contact maps
    surface_samples_per_link: int = 32
    collision_samples_per_link: int = 32
    check_samples_per_link: int = 160  # dense samples for the final penetration check
    collision_exceptions: tuple = ()  # ((link_a, link_b), ...) pairs exempt from self-collision
    object_threshold: float = 0.005  # m, d_hat of the hand-object collision barrier
    self_threshold: float = 0.002  # m, d_hat of the finger self-collision barrier
    seed_spread: float = 0.0  # the planner's default PlanOptions.seed_spread for this hand (seeds.spread_joints)
    seed_narrow_roll: float = 0.0  # the planner's default PlanOptions.seed_narrow_roll for this hand
    name: str = ""
    inferred: tuple = field(default=())  # names of fields that were guessed, not read


def read_spec(path: str) -> dict:
    """Parse spec.yaml into a plain dict (unknown keys refused, so typos do not pass silently)."""
    import yaml

    if not os.path.isfile(path):
        raise HandSpecError(f"hand spec file not found: {path}")
    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except yaml.YAMLError as e:
        raise HandSpecError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise HandSpecError(f"{path}: a hand spec must be a mapping of keys, got {type(data).__name__}")
    unknown = set(data) - SPEC_KEYS
    if unknown:
        raise HandSpecError(f"{path}: unknown keys {sorted(unknown)}; allowed: {sorted(SPEC_KEYS)}")
    return data


def _numbers(source: str, key: str, value, count: int | None = None) -> np.ndarray:
    """value as float64 numbers (count of them, where given), or a HandSpecError that names the key."""
    what = "a number" if count == 1 else f"{count} numbers" if count else "a list of numbers"
    try:
        out = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise HandSpecError(f"{source}: {key} must be {what}; got {value!r}") from None
    if (count is not None and out.size != count) or isinstance(value, (str, bytes)):
        raise HandSpecError(f"{source}: {key} must be {what}; got {value!r}")
    return out


def _whole_number(source: str, key: str, value) -> int:
    if not is_number(value) or not np.isfinite(value) or value != int(value):
        raise HandSpecError(f"{source}: {key} must be a whole number; got {value!r}")
    return int(value)


def build_spec(raw: dict, desc, dof_names, lower, upper, source: str) -> HandSpec:
    """Validate a raw spec dict against the hand description; fill gaps with inferred values."""
    guess = infer_spec(desc, dof_names, lower, upper)
    inferred = []

    def get(key):
        if key in raw and raw[key] is not None:
            return raw[key]
        inferred.append(key)
        return getattr(guess, key)

    links = set(desc.link_names)
    palm = get("palm_link")
    if palm not in links:
        raise HandSpecError(f"{source}: palm_link '{palm}' is not a link of {desc.path}")
    axis = _numbers(source, "approach_axis", get("approach_axis"), 3)
    if not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
        raise HandSpecError(f"{source}: approach_axis must be 3 finite numbers, not all zero; got {axis.tolist()}")
    axis = axis / np.linalg.norm(axis)
    offset = tuple(_numbers(source, "palm_offset", get("palm_offset"), 2).tolist())
    if not (0 <= offset[0] <= offset[1]):
        raise HandSpecError(f"{source}: palm_offset must be [min, max] with 0 <= min <= max; got {list(offset)}")
    poses = {}
    for key in ("open_pose", "closed_pose"):
        pose = get(key)
        if not isinstance(pose, dict):
            raise HandSpecError(f"{source}: {key} must be a mapping of joint name -> value; got {pose!r}")
        pose = dict(pose)
        for jn, v in pose.items():
            if jn not in dof_names:
                raise HandSpecError(f"{source}: {key} names joint '{jn}', which is not an independent joint of the hand "
                                    f"(independent joints: {list(dof_names)})")
            i = dof_names.index(jn)
            v = pose[jn] = float(_numbers(source, f"{key}['{jn}']", v, 1)[0])
            if not (lower[i] - 1e-9 <= float(v) <= upper[i] + 1e-9):
                raise HandSpecError(f"{source}: {key}['{jn}'] = {v} is outside the joint limits [{lower[i]}, {upper[i]}]")
        for jn in dof_names:  # joints not listed take the inferred value
            pose.setdefault(jn, getattr(guess, key)[jn])
        poses[key] = {k: float(v) for k, v in pose.items()}
    contact = get("contact_links")
    if isinstance(contact, str) or not isinstance(contact, (list, tuple)):
        raise HandSpecError(f"{source}: contact_links must be a list of link names; got {contact!r}")
    contact = tuple(contact)
    for ln in contact:
        if ln not in links:
            raise HandSpecError(f"{source}: contact_links names '{ln}', which is not a link of {desc.path}")
    exceptions = raw.get("collision_exceptions") or ()
    if isinstance(exceptions, str) or not isinstance(exceptions, (list, tuple)):
        raise HandSpecError(f"{source}: collision_exceptions must be a list of [link, link] pairs; got {exceptions!r}")
    exceptions = tuple(tuple(p) if isinstance(p, (list, tuple)) else (p,) for p in exceptions)
    for pair in exceptions:
        if len(pair) != 2 or any(ln not in links for ln in pair):
            raise HandSpecError(f"{source}: collision_exceptions entry {list(pair)} must be two existing link names")
    barrier = raw.get("barrier") or {}
    if not isinstance(barrier, dict):
        raise HandSpecError(f"{source}: barrier must be a mapping (object_threshold, self_threshold); got {barrier!r}")
    unknown = set(barrier) - {"object_threshold", "self_threshold"}
    if unknown:
        raise HandSpecError(f"{source}: barrier has unknown keys {sorted(unknown)}")
    thresholds = {}
    for key in ("object_threshold", "self_threshold"):  # d_hat: the barriers are zero beyond it
        value = float(_numbers(source, f"barrier.{key}", barrier.get(key, getattr(HandSpec, key)), 1)[0])
        if not 0 < value <= 0.1:
            raise HandSpecError(f"{source}: barrier.{key} must be within (0, 0.1] m; got {value}")
        thresholds[key] = value
    counts = {}
    for key in ("surface_samples_per_link", "collision_samples_per_link", "check_samples_per_link"):
        n = _whole_number(source, key, raw.get(key, getattr(HandSpec, key)))
        if not 1 <= n <= 4096:
            raise HandSpecError(f"{source}: {key} must be between 1 and 4096; got {n}")
        counts[key] = n
    shares = {}
    for key in ("seed_spread", "seed_narrow_roll"):  # a hand with no spec at all takes infer_spec's (measured) shares
        value = raw.get(key, getattr(guess if not raw else HandSpec, key))
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
            raise HandSpecError(f"{source}: {key} must be a number within [0, 1]; got {value!r}")
        shares[key] = float(value)
    return HandSpec(
        description=desc.path, palm_link=palm, approach_axis=tuple(axis.tolist()), palm_offset=offset,
        open_pose=poses["open_pose"], closed_pose=poses["closed_pose"], contact_links=contact,
        collision_exceptions=exceptions,
        **thresholds, name=str(raw.get("name") or desc.name), inferred=tuple(inferred), **counts, **shares,
    )


# seeds of a hand with no spec all rolled across the object's narrow side: measured on the two third-party hands
# (bench/plan_variants.py, bench/results/plan-variants-third-party-narrow-roll-*-cpu-2026-12-17.json), held 64 of 180
# -> 77 of 171 planned on the selection objects and 91 of 184 -> 101 of 181 on 4 untuned ones
NO_SPEC_NARROW_ROLL = 1.0


def infer_spec(desc, dof_names, lower, upper) -> HandSpec:
    """Sensible defaults for a hand without spec.yaml, from its kinematics alone.

    palm: lowest common ancestor of the fingertips (leaf links with a moving joint on their chain); approach:
    from the palm's geometry centre to the fingertip centroid at mid-range; closed: for each joint the limit
    that brings the fingertips' geometry centres nearest a point in front of the palm, open: the other limit
    (pulled 10% into the range), except a finger's abduction joints (spreading_joints), open and closed at mid-range;
    contact links: every link with geometry below the palm, plus the palm; seeds: all rolled across the object's narrow
    side (NO_SPEC_NARROW_ROLL).
    """
    from .hand_geometry import link_fk_numpy, shape_centres

    n_links = len(desc.link_names)
    parent = desc.link_parent
    moving_child = {j.child for j in desc.joints if j.kind != "fixed"}
    has_children = {j.parent for j in desc.joints}
    leaves = [i for i in range(n_links) if i not in has_children]

    def chain(i):
        out = []
        while i >= 0:
            out.append(i)
            i = parent[i]
        return out

    tips = [i for i in leaves if any(k in moving_child for k in chain(i))] or leaves
    common = set(chain(tips[0]))
    for t in tips[1:]:
        common &= set(chain(t))
    palm = max(common, key=lambda i: len(chain(i)))  # deepest common ancestor
    lo = np.where(np.isfinite(lower), lower, -np.pi)
    hi = np.where(np.isfinite(upper), upper, np.pi)
    mid = 0.5 * (lo + hi)
    R, t = link_fk_numpy(desc, dof_names, mid)
    centres = shape_centres(desc, R, t)
    palm_centre = centres.get(palm, t[palm])
    tip_centroid = np.mean([centres.get(i, t[i]) for i in tips], axis=0)
    d = tip_centroid - palm_centre
    if np.linalg.norm(d) < 1e-6:
        d = np.array([0.0, 0.0, 1.0])
    approach = R[palm].T @ (d / np.linalg.norm(d))
    below_palm = [i for i in range(n_links) if palm in chain(i)]
    extent = max(np.ptp(t[below_palm], axis=0).max(), 0.05)  # the fingers' reach, not the scene the hand sits in
    closed, opened = {}, {}
    target = palm_centre + 0.5 * extent * (R[palm] @ approach)
    sideways = spreading_joints(desc, dof_names, lo, hi, R, palm, R[palm] @ approach)
    for i, jn in enumerate(dof_names):
        if sideways[i]:  # a finger's abduction: closing does not swing it from limit to limit
            closed[jn] = opened[jn] = float(mid[i])
            continue
        scores = []
        for v in (lo[i], hi[i]):
            q = mid.copy()
            q[i] = v
            Rv, tv = link_fk_numpy(desc, dof_names, q)
            # a tip's geometry centre, not its origin: a joint into a tip link does not move that link's origin
            cv = shape_centres(desc, Rv, tv)
            scores.append(np.mean([np.linalg.norm(cv.get(k, tv[k]) - target) for k in tips]))
        c = lo[i] if scores[0] <= scores[1] else hi[i]
        o = hi[i] if c == lo[i] else lo[i]
        closed[jn] = float(c)
        opened[jn] = float(o + 0.1 * (c - o))
    with_geometry = {s.link for s in desc.shapes}
    contact = tuple(desc.link_names[i] for i in below_palm if i in with_geometry)
    return HandSpec(
        description=desc.path, palm_link=desc.link_names[palm], approach_axis=tuple(approach.tolist()),
        palm_offset=(0.02, float(0.02 + 0.6 * extent)), open_pose=opened, closed_pose=closed,
        contact_links=contact, name=desc.name,
        seed_narrow_roll=NO_SPEC_NARROW_ROLL,
    )


# A finger's abduction joint, as infer_spec tells it from the kinematics alone (a joint below the palm):
SPREAD_AXIS_COS = 0.45  # its axis within ~63 deg of the palm's approach axis (flexion axes lie across it)
SPREAD_MAX_RANGE = 1.0  # rad: a small range ...
SPREAD_SYMMETRY = 0.1  # ... centred on zero within this share of it (a thumb's opposition swings farther)


def spreading_joints(desc, dof_names, lo, hi, R, palm, approach_world) -> np.ndarray:
    """bool [dof]: the joints below the palm that turn about an axis near the approach axis over a small range
    centred on zero (measured on gymnasium-robotics' Shadow MJCF: its four J3 abduction joints score |cos| 0.53-0.68
    with +-0.35 rad, every flexion joint <= 0.20; the thumb's base (0.64) spans 2.1 rad, the little finger's
    metacarpal (0.69) 0 .. 0.79 rad). R: link rotations at mid-range; approach_world: unit [3]."""
    parent = desc.link_parent
    by_name = {j.name: j for j in desc.joints}
    out = np.zeros(len(dof_names), dtype=bool)
    for i, name in enumerate(dof_names):
        j = by_name.get(name)
        if j is None or j.kind != "revolute" or not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            continue
        k, below = j.child, False
        while k >= 0 and not below:
            below, k = k == palm, parent[k]
        span = hi[i] - lo[i]
        axis = R[j.parent] @ j.origin[:3, :3] @ np.asarray(j.axis, dtype=np.float64)
        out[i] = (below and j.child != palm and abs(axis @ approach_world) >= SPREAD_AXIS_COS * np.linalg.norm(axis)
                  and 0 < span <= SPREAD_MAX_RANGE and abs(lo[i] + hi[i]) <= SPREAD_SYMMETRY * span)
    return out


def find_spec_file(description_path: str) -> str | None:
    """spec.yaml beside the description, if there is one."""
    candidate = os.path.join(os.path.dirname(description_path), "spec.yaml")
    return candidate if os.path.isfile(candidate) else None


def warn_inferred(spec: HandSpec) -> None:
    if spec.inferred:
        warnings.warn(
            f"hand '{spec.name}': no value given for {list(spec.inferred)}; inferred palm_link={spec.palm_link}, "
            f"approach_axis={np.round(spec.approach_axis, 3).tolist()}, palm_offset={np.round(spec.palm_offset, 3).tolist()}, "
            f"{len(spec.contact_links)} contact links. Write a spec.yaml beside the description to set them.",
            stacklevel=3,
        )
