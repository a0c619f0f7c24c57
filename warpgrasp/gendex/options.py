"""FitOptions: every weight, step size and count of contact-map fitting (GenDexGrasp, Li et al., ICRA 2023).

Sources. "code" = the authors' release github.com/tengyu-liu/GenDexGrasp, utils_model/CMapAdam.py and
AdamGrasp.py: Adam with one learning rate 5e-3 on [t, r6, q], 300 iterations, 32 particles (random starts),
joints initialised at lower + 0.5 * U(0, 1) * range, the palm placed ~1.2 object radii from the centre along a
random direction facing it, E = mean |C - C_goal| + 100 * E_pen (+ a relu joint-limit term), contact map
gamma = 2, sharpness = 10 (contact_maps.py). "ours" = chosen here on the shipped hands and objects (tuned on
parallel_jaw / box: 16 random starts, 300 steps); the speed settings (contact_rematch_every, object_field, threads)
were measured on Shadow and YCB objects not used for tuning (issue 18).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import OptionsError
from ..option_base import Options, check_nonnegative, check_numbers, check_positive, check_within
from ..options import SQUEEZE_MODES

__all__ = ["FitOptions"]


@dataclass(frozen=True)
class FitOptions(Options):
    # energy E = weight_contact * E_c + weight_penetration * E_pen + weight_joint_limit * E_joint (+ self)
    contact_loss: str = "l1"  # "l1": mean |C - C_t| (code; fits better here); "l2": mean (C - C_t)^2
    weight_contact: float = 1.0
    weight_penetration: float = 100.0  # code: 100 x E_pen, E_pen the mean depth (m) over the hand samples
    penetration_margin: float = 0.002  # m (ours): depth counted from 2 mm outside, so fits stay <= 1 mm in
    penetration_object_points: int = 512  # object samples in the object -> hand term (first FPS samples; ours)
    weight_joint_limit: float = 1.0  # DiPGrasp joint barrier (code used relu outside the limits)
    joint_margin_fraction: float = 0.05  # barrier active within 5% of the range of each limit (ours)
    # DiPGrasp's finger self-collision barrier (code had none; ours, the planner's weight): with joints started over
    # the whole range, fingers start crossed. measured on the 3 selection objects (4 hands x 8 maps, joint_init_scale
    # 1.0; bench/results/gendex-finish-selection-jis1.0{,-self10}-{A,B}-cpu-2026-12-18.json): within the penetration
    # limits and held 67.7% -> 75.0%, strict 78.1% both, GenDexGrasp's test 87.5% -> 83.3%
    weight_self_collision: float = 10.0
    # Adam per group (code: 5e-3 for every column), no decay (code: plain Adam)
    steps: int = 300  # code: max_iter 300
    lr_translation: float = 5e-3  # m
    lr_rotation: float = 0.02  # r6 units (~rad); code 5e-3, ours: 4x turns starts around in 300 steps
    lr_joint: float = 5e-3  # rad (prismatic joints: scaled by range / 1.5, as in the planner)
    beta1: float = 0.9
    beta2: float = 0.99  # ours (Adam default 0.999): forgets the penetration spikes of the approach faster
    adam_eps: float = 1e-8
    grad_clip: float = 1e3
    lr_decay: float = 1.0
    # random starts (code: 32 particles)
    num_starts: int = 32
    start_direction: str = "random"  # "random": uniform on the sphere (code); "map": from the centre towards
    # object points drawn with probability ~ C^start_map_power of the target map, start_map_jitter rad of noise
    # (ours). measured on the selection objects: strict 50.0% vs 52.8% random, fits no nearer the recorded grasps
    # (bench/results/gendex-finish-selection-start-map-cpu-2026-12-17.json, fit-recorded-start-map-...), so off
    start_map_power: float = 4.0
    start_map_jitter: float = 0.3  # rad, std of the direction's perturbation
    start_distance_scale: float = 1.2  # palm at this times the object's support radius along the start direction
    start_distance_offset: float = 0.0  # m, added to that distance
    joint_init: str = "random"  # "random": lower + joint_init_scale * U(0, 1) * range (code); "open": open pose
    # code 0.5 (the lower half of each range); ours 1.0, the whole range. measured on the 3 selection objects (4 hands
    # x 8 maps, shipped CVAE, force target; bench/results/gendex-finish-selection-jis{0.5,0.75,1.0}-{A,B}-cpu-
    # 2026-12-18.json): strict 72.9 / 80.2 / 78.1%, usable 38.5 / 47.9 / 45.8%, diversity of the strict-held grasps
    # (pooled per hand) Shadow 0.181 / 0.221 / 0.282, Allegro 0.218 / 0.239 / 0.250 rad; only 1.0 reaches 0.25 on both
    joint_init_scale: float = 1.0
    # final check (planner.final_check): valid = penetration <= max_penetration_mm and >= min_contact_links
    contact_distance: float = 0.005  # m
    max_penetration_mm: float = 1.0
    min_contact_links: int = 2
    # finishing: each finger of the best start closes until it touches the object (warpgrasp.squeeze, the planner's
    # last step; 0 = off, the paper's pipeline). ours, measured on 3 hands x 3 selection objects (not trained on, not
    # the test objects; bench/results/gendex-finish-cpu-2026-12-16.json): strict shake-test success of the relaxed
    # fits 16% -> 46% (the same fits, 144 grasps), GenDexGrasp's test 62% -> 90%
    squeeze_refine_steps: int = 8
    # the squeeze target the shake test closes toward (PlanOptions.squeeze_mode): "force", balanced contact forces
    # (warpgrasp.squeeze_force, the planner's default), or "fraction", every joint 15% toward closed. ours, measured
    # on the same fits (4 hands x the 3 selection objects, shipped CVAE, 96 grasps, squeezed + relaxed, MuJoCo C;
    # bench/results/gendex-finish-selection-force-{A,B}-cpu-2026-12-17.json): strict success 45.8% -> 72.9%, usable
    # 24.0% -> 38.5%, GenDexGrasp's test unchanged (85.4%)
    squeeze_mode: str = "force"
    # contact-map arg-mins (the hand point nearest each object point, constant in the gradient) re-found every
    # this many steps; in between the map is evaluated at the same hand points as they move (code: every step; ours:
    # 10, as DiPGrasp re-matches: steps 2.6-5x cheaper on CPU than every step, at the same fraction of valid starts
    # on three YCB objects, bench/results/generate-shadow-cpu-2026-12-16.json, sections "fit_steps" and "quality")
    contact_rematch_every: int = 10
    # batching: starts run in chunks of at most this much working memory (a multiple of the starts per map)
    memory_budget_mb: float = 1024.0
    threads: int = 0  # CPU worker threads over chunks of whole maps (0: one per core); same result for any count
    # object field (warpgrasp.object_field, cached on disk): E_pen's hand -> object depths read a signed-distance grid
    # of the full mesh instead of BVH queries of the decimated search mesh (the final check stays on the full mesh).
    # E_pen only queries hand samples within penetration_margin of the object's box, so one fine grid over the box
    # grown by field_band covers them (ours: steps 1.4-2x cheaper on the open YCB mug, whose BVH signs by winding
    # number, section "fit_steps" of the result file above; built in ~3 s on 2 cores the first time)
    object_field: bool = True
    field_spacing: float = 0.0015  # m (the planner's: distance error p99 0.26 mm on the YCB soup can)
    field_band: float = 0.005  # m past the bounding box (> penetration_margin)

    def __post_init__(self):
        check_numbers(self, skip=("contact_loss", "joint_init", "start_direction", "object_field", "squeeze_mode"),
                      allow_bool=False, allow_inf=("max_penetration_mm", "grad_clip"))  # inf: no limit
        if not isinstance(self.object_field, bool):
            raise OptionsError(f"FitOptions.object_field must be True or False, got {self.object_field!r}")
        if self.contact_loss not in ("l1", "l2"):
            raise OptionsError(f"FitOptions.contact_loss must be 'l1' or 'l2', got {self.contact_loss!r}")
        if self.start_direction not in ("random", "map"):
            raise OptionsError(f"FitOptions.start_direction must be 'random' or 'map', got {self.start_direction!r}")
        if self.squeeze_mode not in SQUEEZE_MODES:
            raise OptionsError(f"FitOptions.squeeze_mode must be one of {SQUEEZE_MODES}, got {self.squeeze_mode!r}")
        if self.joint_init not in ("random", "open"):
            raise OptionsError(f"FitOptions.joint_init must be 'random' or 'open', got {self.joint_init!r}")
        check_positive(self, ["steps", "lr_translation", "lr_rotation", "lr_joint", "num_starts", "grad_clip",
                              "penetration_object_points", "start_distance_scale", "contact_distance",
                              "memory_budget_mb", "contact_rematch_every", "field_spacing", "field_band"])
        if self.field_band <= self.penetration_margin:
            raise OptionsError(f"FitOptions.field_band ({self.field_band} m) must exceed penetration_margin "
                               f"({self.penetration_margin} m): the field must cover every sample E_pen queries")
        for name in ("threads", "contact_rematch_every", "squeeze_refine_steps"):
            value = getattr(self, name)
            if value < 0 or value != int(value):
                raise OptionsError(f"FitOptions.{name} must be a whole number >= 0, got {value}")
        check_nonnegative(self, ["start_map_power", "start_map_jitter", "weight_contact", "weight_penetration",
                                 "weight_joint_limit", "weight_self_collision", "penetration_margin",
                                 "max_penetration_mm", "min_contact_links"])
        check_within(self, ["joint_margin_fraction", "joint_init_scale"])
        if not (0 < self.beta1 < 1 and 0 < self.beta2 < 1 and 0 < self.lr_decay <= 1):
            raise OptionsError("FitOptions: beta1, beta2 must be in (0, 1) and lr_decay in (0, 1]")
