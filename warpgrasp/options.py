"""PlanOptions: every weight, threshold, step size and count of the DiPGrasp planner, defaults from the paper
where it gives them (energy weights, 20 x 10 re-matching schedule, 4 force-closure contacts from the nearest 20%,
joint barrier margin 20% of the range) and from tuning on shipped hands and objects otherwise."""

from __future__ import annotations

from dataclasses import dataclass

from .errors import OptionsError
from .option_base import Options, check_numbers, check_positive, check_within

__all__ = ["PlanOptions"]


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
    # final check
    contact_distance: float = 0.005  # m: a link touches the object within this distance
    max_penetration_mm: float = 1.0  # valid grasps penetrate at most this much (hand <-> object)
    max_self_penetration_mm: float = 2.0
    min_contact_links: int = 2
    min_opposition: float = 0.3  # some two touching links push against each other: n_a . n_b <= -0.3
    # squeeze / pre-grasp outputs
    squeeze_fraction: float = 0.15  # squeeze target: joints this fraction of the way toward the closed pose
    pregrasp_backoff: float = 0.05  # m: pre-grasp wrist backed off along the approach axis
    pregrasp_open_fraction: float = 0.5  # pre-grasp joints this fraction of the way toward the open pose
    # batching and execution
    cuda_graph: bool = True  # capture each optimiser step as a CUDA graph (off: eager launches, for profiling)
    memory_budget_mb: float = 1024.0  # planner working memory per chunk; larger batches run in chunks
    max_grasps: int = 1_000_000  # plan() refuses more (README, "Reliability"): 10^7 would take weeks on a CPU

    def __post_init__(self):
        check_numbers(self)  # cuda_graph is a bool: bools pass as numbers here
        check_positive(self, ["outer_steps", "inner_steps", "lr_translation", "lr_rotation", "lr_joint",
                              "fc_contacts", "match_max_distance", "collision_query_distance", "contact_distance",
                              "barrier_object_points", "memory_budget_mb", "grad_clip", "max_grasps"])
        check_within(self, ["fc_nearest_fraction", "joint_margin_fraction", "squeeze_fraction",
                            "pregrasp_open_fraction"])
        if not (0 < self.beta1 < 1 and 0 < self.beta2 < 1 and 0 < self.lr_decay <= 1):
            raise OptionsError("PlanOptions: beta1, beta2 must be in (0, 1) and lr_decay in (0, 1]")

    @property
    def total_steps(self) -> int:
        return self.outer_steps * self.inner_steps
