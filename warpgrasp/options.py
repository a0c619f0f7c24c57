"""PlanOptions: every weight, threshold, step size and count of the DiPGrasp planner, defaults from the paper
where it gives them (energy weights, 20 x 10 re-matching schedule, 4 force-closure contacts from the nearest 20%,
joint barrier margin 20% of the range) and from tuning on shipped hands and objects otherwise."""

from __future__ import annotations

from dataclasses import dataclass

from .errors import OptionsError
from .option_base import Options, check_nonnegative, check_numbers, check_positive, check_within

__all__ = ["PlanOptions", "LEGACY_CHECK", "options_for_steps"]

SQUEEZE_MODES = ("force", "fraction")  # PlanOptions.squeeze_mode
INFINITE_OK = ("max_penetration_mm", "max_self_penetration_mm", "max_approach_penetration_mm", "grad_clip")  # inf: off
MAX_FC_CONTACTS = 64  # the contact choice costs O(K^2 P) per grasp and step: 10^6 contacts would never finish

# The validity rule before issue 16 (warpgrasp 0.x up to commit 9e19c19): a link touches within 5 mm; no finger
# count, no wrench test. PlanOptions(**LEGACY_CHECK) or options.replace(**LEGACY_CHECK) reproduces its `valid`.
LEGACY_CHECK = {"contact_distance": 0.005, "min_contact_fingers": 0, "min_wrench_resistance": 0.0,
                "max_approach_penetration_mm": float("inf")}


@dataclass(frozen=True)
class PlanOptions(Options):
    # energy weights (DiPGrasp: E_p 2.0, E_n 1e-3, E_fc 0.1, joint barrier 2.0)
    weight_point_plane: float = 2.0
    weight_normal: float = 1e-3
    weight_force_closure: float = 0.1
    weight_joint_limit: float = 2.0
    weight_collision: float = 100.0  # hand -> object and object -> hand barriers (scale of metres^2 terms)
    weight_self_collision: float = 10.0  # 0 turns the finger self-collision term off
    # schedule: nearest points re-matched every `inner_steps` (paper: 20 outer x 10 inner)
    outer_steps: int = 20
    inner_steps: int = 10
    # Adam per group, step decay and gradient clipping
    lr_translation: float = 0.004  # m per step (Adam steps are about lr in size)
    lr_rotation: float = 0.03  # r6 units (~rad) per step
    lr_joint: float = 0.06  # rad (or m x joint scale) per step
    beta1: float = 0.9
    beta2: float = 0.999
    adam_eps: float = 1e-8
    grad_clip: float = 1e3
    lr_decay: float = 0.995  # learning rates times decay^step
    # matching and contacts
    match_max_distance: float = 0.1  # m: farther hand points are not matched (no pull); bounds the BVH search
    collision_query_distance: float = 0.02  # m: reach of the per-step collision query (deeper points are missed)
    barrier_object_points: int = 256  # object samples in the object -> hand barrier during the search (all 2048 in the check)
    fc_contacts: int = 4  # force-closure contact points per grasp (paper: 4)
    fc_nearest_fraction: float = 0.2  # picked by FPS among the nearest 20% of the hand points (paper)
    joint_margin_fraction: float = 0.2  # joint barrier active within 20% of the range of each limit (paper)
    # seeds
    seed_tilt_deg: float = 10.0  # random tilt of the approach axis away from the surface normal
    seed_retries: int = 4  # rounds of re-seeding colliding seeds farther out
    seed_preshape: float = 0.0  # seeds' joints start a random fraction in [0, this) of the way from open to closed
    # (0: open hands, the paper's seeds). measured (bench/seed_preshape.py, 4 selection objects, held / diversity of
    # held grasps): 0 -> 132 / 0.17 rad, 0.3 -> 127 / 0.17, 0.6 -> 107 / 0.19 of 192; so off by default
    seed_spread: float | None = None  # seeds' spread joints (seeds.spread_joints: abduction, finger spread, thumb
    # rotation) start uniform over this share of their range on each side of open (1: the whole range; 0: open).
    # None: the hand spec's seed_spread (Barrett 1, others 0; measured in bench/plan_variants.py, see README)
    seed_narrow_roll: float | None = None  # share of seeds whose roll puts the hand's closing axis
    # (seeds.closing_axis) across the object's narrow side (seeds.narrow_axes) instead of a random roll (0: the
    # paper's random rolls). None: the hand spec's seed_narrow_roll (Shadow 1, others 0; README "Thumb pre-shape")
    # final check. The rule (warpgrasp.checks.is_valid, issue 16) follows the strict shake test
    # (warpgrasp.sim protocol "dexgraspbench" = DexGraspBench, DGB); LEGACY_CHECK gives back the rule before it.
    contact_distance: float = 0.001  # m: a link touches the object within this (issue 16: <= 1 mm; was 5 mm)
    max_penetration_mm: float = 1.0  # valid grasps penetrate at most this much (hand <-> object)
    max_self_penetration_mm: float = 2.0
    min_contact_links: int = 2
    min_opposition: float = 0.3  # some two touching links push against each other: n_a . n_b <= -0.3
    min_contact_fingers: int = 2  # distinct fingers touching (HandModel.link_finger; palm not counted), at most the
    # hand's finger_count (issue 16: dexterous hands need >= 2 fingers; a parallel jaw's two count). 0 = off
    min_wrench_resistance: float = 0.95  # valid needs the wrench test's score (checks.measure) >= this; 0 = off.
    # The score is 1 - the unresisted share of the worst of the six pushes; 0.95 leaves the solver's tolerance
    max_approach_penetration_mm: float = 2.0  # the straight approach from the pregrasp penetrates at most this
    # (checks.choose_pregrasps); the shake test starts at the pregrasp and fails a start deeper than 10 mm. inf = off
    friction: float = 0.6  # sliding friction of the contacts' cones. DGB eval.yaml miu_coef[0]
    torsional_friction: float = 0.02  # m: torsional friction (moment per normal force). DGB eval.yaml miu_coef[1]
    push_force: float = 1.0  # N along +-x, +-y, +-z at the centre of mass. DGB fc_mocap: 10 m/s^2 x obj_mass 0.1 kg
    joint_stiffness: float = 5.0  # N m/rad: revolute drives' gain. DGB README changelog: hand kp 5
    prismatic_stiffness: float = 2000.0  # N/m: prismatic drives' gain (warpgrasp.sim.protocols, dexgraspbench)
    joint_slack: float = 0.05  # rad a revolute drive may yield beyond its squeeze target (2.5 mm at a 5 cm lever)
    prismatic_slack: float = 0.0025  # m a prismatic drive may yield beyond its squeeze target
    # joint torque available: stiffness x (|squeeze target - q| + slack), squeeze_fraction below
    wrench_sweeps: int = 300  # coordinate-descent sweeps of the wrench test (kernels/wrench.py). measured: an LP
    # agrees on 55/60 random contact sets at 300 (the rest: held only with large internal forces, scored low, never
    # the other way); 0.6 s for 128 Shadow grasps on the 2-core CPU (0.3 s of it the contact queries)
    # depenetration (warpgrasp.depenetrate, before the squeeze refinement): grasps over the penetration or
    # self-penetration limit open one finger at a time, then retreat the wrist, by the smallest step that fits.
    # measured (bench/held_quality.py, 4 untuned YCB objects, 96 planned grasps per hand): within both limits
    # Barrett 36 -> 85, Allegro 69 -> 92, LEAP 53 -> 90, with the same share held in the strict shake test
    depenetrate_steps: int = 5  # candidates per finger and for the wrist; 0 turns it off
    depenetrate_reach: float = 0.15  # a finger opens at most this fraction of the way to the open pose
    depenetrate_retreat_mm: float = 3.0  # the wrist retreats at most this far against the approach axis
    # squeeze refinement (warpgrasp.squeeze, the planner's last step): each finger closes until it touches
    squeeze_refine_steps: int = 8  # coarse fractions scanned toward the closed pose; 0 turns the refinement off
    squeeze_refine_reach: float = 0.3  # the scan goes this fraction of the way to the closed pose
    squeeze_refine_bisections: int = 4  # then bisection to the first touch (reach / steps / 2^4 of the way)
    squeeze_refine_penetration_mm: float = 0.5  # a closed finger may not push the penetration above this
    # squeeze / pre-grasp outputs
    squeeze_fraction: float = 0.15  # "fraction" squeeze target: joints this fraction of the way toward closed
    # "force": BODex's squeeze, q + K^-1 J^T f for contact forces f that cancel (warpgrasp.squeeze_force);
    # "fraction": squeeze_fraction toward the closed pose (also the fallback below two touching links)
    squeeze_mode: str = "force"
    squeeze_force: float = 15.0  # N: mean normal force per contact the squeeze target asks for. measured:
    # bench/results/squeeze-modes-selection-cpu-2026-12-16.json (6 N: 120, 15 N: 121 of 192 held; fraction 108)
    squeeze_contact_distance: float = 0.005  # m: links whose samples come this close press in the squeeze
    squeeze_friction_share: float = 0.5  # the squeeze forces stay within this share of the friction cone
    squeeze_cone_edges: int = 4  # edges of the linearised cones
    pregrasp_backoff: float = 0.0  # m: pre-grasp wrist backed off along the approach axis
    pregrasp_open_fraction: float = 0.03  # pre-grasp joints this fraction of the way toward the open pose. measured
    # (bench/pregrasp_modes.py, strict protocol, every planned grasp): with these defaults (and the fallbacks of
    # checks.PREGRASP_CANDIDATES) 132 of 192 held on the selection objects and 140 of 192 on 4 untuned ones,
    # against 121 / 101 for the wrist backed off 5 cm with the fingers half open (the default before): fingers that
    # travel far reach the free object one after another and push it away while the hand closes
    # batching and execution
    cuda_graph: bool = True  # capture each optimiser step as a CUDA graph (off: eager launches, for profiling)
    memory_budget_mb: float = 1024.0  # planner working memory per chunk; larger batches run in chunks
    max_grasps: int = 1_000_000  # plan() refuses more (README, "Reliability"): 10^7 would take weeks on a CPU
    threads: int = 0  # CPU worker threads for independent chunks (0: one per core); same result for any count.
    # Issue 17 item 4: Warp's CPU launches use one thread; it releases the GIL inside a launch, so threads scale
    # object field (issue 17 item 1; Lightning Grasp's precomputed contact fields): the search's matching and
    # collision barrier read a signed-distance + normal grid (warpgrasp.object_field, cached on disk) instead of
    # BVH queries; the final check always queries the full mesh. measured (bench/field_quality.py, CPU, 4 hands x 4
    # untuned objects, 384 planned grasps each way): held 294 vs 295, valid 20 vs 15, 1.45x faster than the BVH
    object_field: bool = True
    field_spacing: float = 0.0015  # m, fine grid: distance error p99 0.26 mm on the 16k-face YCB soup can
    # (bench/results/field-accuracy-cpu-*.json); 1.5 mm keeps the dense grid at ~10 MB for a 10 cm object
    field_band: float = 0.025  # m the fine grid reaches past the bounding box (> collision_query_distance)
    field_coarse_spacing: float = 0.005  # m, coarse grid out to match_max_distance (far pull only)

    def __post_init__(self):
        # cuda_graph is a bool: bools pass as numbers here
        check_numbers(self, skip=("squeeze_mode", "seed_spread", "seed_narrow_roll"), allow_inf=INFINITE_OK)
        if self.squeeze_mode not in SQUEEZE_MODES:
            raise OptionsError(f"PlanOptions.squeeze_mode must be one of {SQUEEZE_MODES}, got {self.squeeze_mode!r}")
        check_positive(self, ["outer_steps", "inner_steps", "lr_translation", "lr_rotation", "lr_joint",
                              "fc_contacts", "match_max_distance", "collision_query_distance", "contact_distance",
                              "friction", "push_force", "joint_stiffness", "prismatic_stiffness", "wrench_sweeps",
                              "barrier_object_points", "memory_budget_mb", "grad_clip", "max_grasps",
                              "field_spacing", "field_band", "field_coarse_spacing", "squeeze_force",
                              "squeeze_contact_distance", "squeeze_cone_edges"])
        check_within(self, ["squeeze_refine_reach", "depenetrate_reach", "fc_nearest_fraction", "joint_margin_fraction",
                            "squeeze_fraction",
                            "pregrasp_open_fraction", "squeeze_friction_share", "seed_preshape"])
        for name in ("seed_spread", "seed_narrow_roll"):  # None: the hand spec's value
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise OptionsError(f"PlanOptions.{name} must be a number or None, got {value!r}")
                check_within(self, [name])
        check_nonnegative(self, ["torsional_friction", "joint_slack", "prismatic_slack", "min_contact_fingers",
                                 "min_wrench_resistance", "max_approach_penetration_mm", "squeeze_refine_steps", "squeeze_refine_bisections",
                                 "squeeze_refine_penetration_mm", "depenetrate_steps",
                                 "depenetrate_retreat_mm", "seed_retries", "weight_point_plane", "weight_normal",
                                 "weight_force_closure", "weight_joint_limit", "weight_collision",
                                 "weight_self_collision", "pregrasp_backoff", "max_penetration_mm",
                                 "max_self_penetration_mm", "min_contact_links"])
        check_within(self, ["seed_tilt_deg"], 0.0, 90.0)  # past 90 the approach axis points away from the surface
        if self.fc_contacts > MAX_FC_CONTACTS:
            raise OptionsError(f"PlanOptions.fc_contacts must be at most {MAX_FC_CONTACTS} (the paper uses 4), "
                               f"got {self.fc_contacts}")
        if self.threads < 0 or self.threads != int(self.threads):
            raise OptionsError(f"PlanOptions.threads must be a whole number >= 0 (0: one per core), got {self.threads}")
        if not (0 < self.beta1 < 1 and 0 < self.beta2 < 1 and 0 < self.lr_decay <= 1):
            raise OptionsError("PlanOptions: beta1, beta2 must be in (0, 1) and lr_decay in (0, 1]")

    @property
    def total_steps(self) -> int:
        return self.outer_steps * self.inner_steps


def options_for_steps(steps: int | None, flag: str = "--steps") -> PlanOptions:
    """PlanOptions that run exactly `steps` optimiser steps (the CLIs' --steps): up to 10 as one re-matching
    round, otherwise steps / 10 rounds of the default 10. Other counts are refused, not rounded."""
    if steps is None:
        return PlanOptions()
    inner = PlanOptions.inner_steps
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise OptionsError(f"{flag} must be a whole number >= 1, got {steps!r}")
    if steps <= inner:
        return PlanOptions(outer_steps=1, inner_steps=steps)
    if steps % inner:
        raise OptionsError(f"{flag} must be at most {inner} or a multiple of {inner} (nearest points are re-matched "
                           f"every {inner} steps), got {steps}; e.g. {steps - steps % inner} or "
                           f"{steps - steps % inner + inner}")
    return PlanOptions(outer_steps=steps // inner, inner_steps=inner)
