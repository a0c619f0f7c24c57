"""The batched search engine. Every grasp optimisation in warpgrasp runs through `Search`: `plan`, `optimize`,
`refine`, `plan_in_scene`, `fit_contact_map`, the MALA sampler, `warpgrasp.torch` and the benchmarks.

    search = Search(hand, obj, pose, options)                 # B grasps (numpy [B, 9 + dof]) on the hand's device
    search.run(steps=200, rematch_every=10)                   # Adam on all B at once, no host round trip per step
    search.pose.numpy(), search.term_values()

State (device arrays of one chunk of B grasps): `pose` [B, D] and its Adam moments `m`, `v`; FK buffers
(`link_rot`, `link_pos` [B, L], world surface samples `surf`, `surf_n` [B, P] and collision samples `col`,
`col_n` [B, Q]); correspondences, computed off the tape and constant in the gradient (nearest object points of
the surface samples and the force-closure contacts, nearest object points of the collision samples, contact-map
arg-mins, nearest obstacle points); `energy` [B]. The contact-map arg-min is a grouped search over the hand's
links (kernels.contact_map.contact_argmin_grouped_kernel) started from the last arg-min.

Terms: `TERMS` is the one registry of energy terms. A `Term` names the options field that holds its weight, the
correspondences it reads, and its launch, which adds weight x E_b into an energy array on the tape. A search
runs the terms it is given, in that order (PLAN_TERMS, SCENE_TERMS, FIT_TERMS are the front-ends' lists); scene
obstacles (`SceneObstacles`) and contact-map targets (`ContactTarget`) are arguments of the same engine.

One step: FK on the tape -> correspondences (surface matches every `rematch_every` steps, the rest every step) ->
terms on the tape -> backward -> Adam (per-group rates, clipping, decay, joint projection) -> r6 re-orthonormalised.
On CUDA each step variant is captured once as a graph and replayed. `descend` and `evaluate` run any number of
poses in chunks that fit `memory_budget_mb`; on a CPU device they split the poses into at least `threads` chunks
(options.threads, 0: one per core; each of at least MIN_GRASPS_PER_THREAD poses) and run them in that many
worker threads. Warp releases the GIL inside a CPU
launch, and every grasp's arithmetic is independent of the others in its chunk, so the result is bit-identical
to one thread (tests/test_plan_threads.py).

Object fields: with `field` (warpgrasp.object_field, or options.object_field) the correspondences read a
precomputed signed-distance + normal grid instead of BVH queries; the energies are unchanged.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np
import warp as wp

from .contact_maps import GAMMA, SHARPNESS
from .devices import check_same_device, cpu_workers
from .kernels import contact_map as cmap_kernels
from .kernels import energies, matching, optim, scene as scene_kernels
from .kernels.hand_shapes import hand_box_kernel
from .kernels.kinematics import kinematics
from .kinematics import check_pose
from .seeds import palm_in_root
from .types import HandModel, ObjectModel, SceneObstacles

__all__ = ["Search", "Term", "TERMS", "register_term", "PLAN_TERMS", "SCENE_TERMS", "FIT_TERMS", "ContactTarget",
           "SceneObstacles", "descend", "evaluate", "evaluate_energy", "memory_per_pose", "chunk_size", "chunks",
           "adam_groups", "rotation_rate_scale", "ROTATION_LEVER", "worker_threads", "chunk_ranges", "search_field",
           "term_weights", "run_chunks", "map_in_threads"]

@dataclass(frozen=True)
class Term:
    """One energy term of the registry.

    name: key in Grasps.terms; weight: the options field holding its weight (PlanOptions / FitOptions);
    reads: correspondences it needs ("surface", "collision", "collision_full" (every collision sample within
    penetration_margin of the object's box, matched at any depth), "contact_map", "obstacles");
    launch(search, out, weight): adds weight x E_b into out [B] (recorded on the active tape).
    """

    name: str
    weight: str
    launch: Callable
    reads: tuple = ()


TERMS: dict[str, Term] = {}


def register_term(term: Term) -> Term:
    """Add (or replace) a term in the registry; a Search then runs it when its name is in `terms`."""
    TERMS[term.name] = term
    return term


@dataclass(frozen=True)
class ContactTarget:
    """Target contact maps of a fit: maps float [K, N] on points / normals vec3 [N] (device arrays); grasp b of a
    search fits map b // starts_per_target (target-major); loss: kernels.contact_map.LOSS_L1 or LOSS_L2."""

    points: wp.array
    normals: wp.array
    maps: wp.array
    starts_per_target: int
    loss: int


# ------------------------------------------------------------------------------------------- the terms
def _point_plane(s, out, w):
    wp.launch(energies.point_to_plane_energy_kernel, dim=(s.B, s.hand.surface_count), device=s.device,
              inputs=[s.surf, s.match_y, s.match_n, w], outputs=[out])


def _normal(s, out, w):
    wp.launch(energies.normal_alignment_energy_kernel, dim=(s.B, s.hand.surface_count), device=s.device,
              inputs=[s.surf_n, s.match_n, w], outputs=[out])


def _force_closure(s, out, w):
    s.wrench.zero_()
    wp.launch(energies.force_closure_wrench_kernel, dim=(s.B, s.contacts.shape[1]), device=s.device,
              inputs=[s.surf, s.match_n, s.contacts, s.com], outputs=[s.wrench])
    wp.launch(energies.force_closure_energy_kernel, dim=s.B, device=s.device, inputs=[s.wrench, w], outputs=[out])


def _collision_hand(s, out, w):
    wp.launch(energies.hand_object_barrier_kernel, dim=(s.B, s.hand.collision_count), device=s.device,
              inputs=[s.col, s.col_c, s.col_cn, s.hand.spec.object_threshold, w], outputs=[out])


def _barrier_boxes(s):
    """The posed hands' boxes grown by the object barrier's reach, off the tape: the object -> hand barriers' cull."""
    wp.launch(hand_box_kernel, dim=s.B, device=s.device,
              inputs=[s.link_rot, s.link_pos, s.hand.shapes, s.hand.spec.object_threshold],
              outputs=[s.barrier_lo, s.barrier_hi], record_tape=False)
    return s.barrier_lo, s.barrier_hi


def _collision_object(s, out, w):
    energies.launch_object_hand_barrier(s.link_rot, s.link_pos, s.barrier_points, s.hand.shapes, *_barrier_boxes(s),
                                        s.hand.spec.object_threshold, w, out, s.scratch("collision_object"))


def _joint_limit(s, out, w):
    wp.launch(energies.joint_limit_barrier_kernel, dim=(s.B, s.hand.dof), device=s.device,
              inputs=[s.pose, s.dof_lower, s.dof_upper, s.options.joint_margin_fraction, w], outputs=[out])


def _self_collision(s, out, w):
    h = s.hand
    energies.launch_self_collision_barrier(s.col, h.collision_link, s.link_rot, s.link_pos, h.shapes,
                                           h.spec.self_threshold, w, out, s.scratch("self_collision", points=True))


def _collision_scene(s, out, w):
    if s.obstacles.cloud is not None:
        wp.launch(energies.hand_object_barrier_kernel, dim=(s.B, s.hand.collision_count), device=s.device,
                  inputs=[s.col, s.obs_c, s.obs_cn, s.hand.spec.object_threshold, w], outputs=[out])


def _object_scene(s, out, w):
    if s.obstacles.cloud is not None:
        energies.launch_object_hand_barrier(s.link_rot, s.link_pos, s.obs_points, s.hand.shapes, *_barrier_boxes(s),
                                            s.hand.spec.object_threshold, w, out, s.scratch("object_scene"))


def _table(s, out, w):
    if s.obstacles.plane is not None:
        plane = s.obstacles.plane
        wp.launch(scene_kernels.half_space_barrier_kernel, dim=(s.B, s.hand.collision_count), device=s.device,
                  inputs=[s.col, wp.vec3(*plane[:3].astype(np.float32)), float(plane[3]),
                          s.hand.spec.object_threshold, w], outputs=[out])


def _contact_error(s, out, w):
    t = s.target
    cmap_kernels.contact_values(s.surf, t.points, t.normals, s.cmap_index, GAMMA, SHARPNESS, s.cmap)
    wp.launch(cmap_kernels.contact_error_kernel, dim=(s.B, s.cmap.shape[1]), device=s.device,
              inputs=[s.cmap, t.maps, t.starts_per_target, t.loss, w], outputs=[out])


def _penetration(s, out, w):
    """GenDexGrasp's linear penetration, both ways, each averaged over its samples."""
    h, margin = s.hand, s.options.penetration_margin
    wp.launch(cmap_kernels.hand_object_penetration_kernel, dim=(s.B, h.collision_count), device=s.device,
              inputs=[s.col, s.col_c, s.col_cn, margin, w / h.collision_count], outputs=[out])
    # the hands' boxes, off the tape: object points outside one cannot be within margin of that hand's shapes
    wp.launch(hand_box_kernel, dim=s.B, device=s.device, inputs=[s.link_rot, s.link_pos, h.shapes, margin],
              outputs=[s.hand_lo, s.hand_hi], record_tape=False)
    cmap_kernels.launch_object_hand_penetration(s.link_rot, s.link_pos, s.pen_points, h.shapes, s.hand_lo, s.hand_hi,
                                                margin, w / s.pen_points.shape[0], out, s.scratch("penetration"))


for _term in (
    Term("point_plane", "weight_point_plane", _point_plane, ("surface",)),  # DiPGrasp E_p
    Term("normal", "weight_normal", _normal, ("surface",)),  # DiPGrasp E_n
    Term("force_closure", "weight_force_closure", _force_closure, ("surface",)),  # |G c| of K FPS contacts
    Term("collision_hand", "weight_collision", _collision_hand, ("collision",)),  # hand samples -> object barrier
    Term("collision_object", "weight_collision", _collision_object),  # object samples -> hand shapes barrier
    Term("joint_limit", "weight_joint_limit", _joint_limit),  # log barrier near the joint limits
    Term("self_collision", "weight_self_collision", _self_collision),  # finger <-> finger barrier
    Term("collision_scene", "weight_collision", _collision_scene, ("obstacles",)),  # hand -> obstacle cloud
    Term("object_scene", "weight_collision", _object_scene),  # obstacle points -> hand shapes
    Term("table", "weight_collision", _table),  # hand -> support half-space
    Term("contact_error", "weight_contact", _contact_error, ("contact_map",)),  # GenDexGrasp map error
    Term("penetration", "weight_penetration", _penetration, ("collision_full",)),  # GenDexGrasp E_pen
):
    register_term(_term)

def term_weights(options, terms) -> dict:
    """{term: its weight in options} (the registry names the options field of each term)."""
    return {t: float(getattr(options, TERMS[t].weight)) for t in terms}


PLAN_TERMS = ("point_plane", "normal", "force_closure", "collision_hand", "collision_object", "joint_limit",
              "self_collision")
SCENE_TERMS = ("collision_scene", "object_scene", "table")
FIT_TERMS = ("contact_error", "penetration", "joint_limit", "self_collision")
# m beyond penetration_margin: E_pen's box cull (Search.correspond) never drops a sample that counts
PENETRATION_BOX_SLACK = 1e-4


# ------------------------------------------------------------------------------------------- the engine
ROTATION_LEVER = 0.15  # m: the root-to-palm distance up to which lr_rotation applies as given (shipped hands: 0-0.105)


def rotation_rate_scale(hand: HandModel) -> float:
    """Factor on lr_rotation: ROTATION_LEVER / (root-to-palm distance at the open pose), at most 1. The pose's
    rotation turns the hand about its root link, so a root far from the palm (a hand inside a scene file, or on an
    arm: gymnasium-robotics' Shadow MJCF 1.39 m, pybullet's Panda 0.66 m) would swing the palm by metres per
    radian and the search would throw the hand off the object."""
    lever = float(np.linalg.norm(palm_in_root(hand, hand.open_q)[1]))
    return min(1.0, ROTATION_LEVER / lever) if lever > 0 else 1.0


def adam_groups(hand: HandModel, lr_translation: float, lr_rotation: float, lr_joint: float):
    """Device arrays for the Adam kernel: per-column rates [D], projection bounds [D] and the joint limits [dof].

    Prismatic joints move metres, not radians: their rate is scaled down with their range. The rotation's rate is
    scaled by rotation_rate_scale (1 for hands rooted near the palm).
    """
    d = hand.device
    lr_rotation = lr_rotation * rotation_rate_scale(hand)
    lr = np.concatenate([np.full(3, lr_translation), np.full(6, lr_rotation), np.full(hand.dof, lr_joint)])
    span = np.where(np.isfinite(hand.dof_upper - hand.dof_lower), hand.dof_upper - hand.dof_lower, 2 * np.pi)
    lr[9:] = np.minimum(lr[9:], lr_joint * span / 1.5)
    lo = np.concatenate([np.full(9, -1e30), np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -1e30)])
    hi = np.concatenate([np.full(9, 1e30), np.where(np.isfinite(hand.dof_upper), hand.dof_upper, 1e30)])

    def arr(a):
        return wp.array(np.asarray(a, dtype=np.float32), dtype=float, device=d)

    return arr(lr), arr(lo), arr(hi), arr(hand.dof_lower), arr(hand.dof_upper)


class Search:
    """Device state of B grasps under a list of energy terms (module docstring).

    pose: numpy [B, 9 + dof] (copied to the device as float32) or a float32 wp.array [B, D] with
    requires_grad, used in place (zero-copy torch tensors). options: PlanOptions, or FitOptions for FIT_TERMS
    (any object with the weight fields of the terms plus lr_translation, lr_rotation, lr_joint, beta1, beta2,
    adam_eps, grad_clip, lr_decay). obstacles: SceneObstacles for SCENE_TERMS; target: ContactTarget for
    contact_error. obj is searched as given (callers pass `search_object(obj)` for large meshes). field: an
    ObjectFieldData of the object (warpgrasp.object_field) read by the object correspondences instead of obj's
    BVH (None: the BVH; `descend` passes search_field(obj, options) when options.object_field is on).
    """

    def __init__(self, hand: HandModel, obj: ObjectModel, pose, options, terms=PLAN_TERMS,
                 obstacles: SceneObstacles | None = None, target: ContactTarget | None = None, cuda_graph: bool = True,
                 field=None):
        check_same_device(hand, obj)
        unknown = [t for t in terms if t not in TERMS]
        if unknown:
            raise KeyError(f"unknown energy terms {unknown}; registered: {sorted(TERMS)}")
        d = self.device = hand.device
        self.hand, self.obj, self.options, self.terms = hand, obj, options, tuple(terms)
        self.obstacles, self.target = obstacles, target
        self.weights = term_weights(options, self.terms)
        reads = {r for t in self.terms for r in TERMS[t].reads}
        if "obstacles" in reads and obstacles is None:
            raise ValueError("scene terms need obstacles=SceneObstacles(...)")
        if "contact_map" in reads and target is None:
            raise ValueError("contact_error needs target=ContactTarget(...)")
        B = pose.shape[0]
        L, P, Q, D = hand.link_count, hand.surface_count, hand.collision_count, hand.pose_size
        self.B = B

        def z(shape, dtype=float, grad=False):
            return wp.zeros(shape, dtype=dtype, device=d, requires_grad=grad)

        if isinstance(pose, wp.array):
            self.pose = pose
        else:
            self.pose = wp.array(np.asarray(pose).astype(np.float32), dtype=float, device=d, requires_grad=True)
        self.m, self.v = z((B, D)), z((B, D))
        self.link_rot, self.link_pos = z((B, L), wp.mat33, True), z((B, L), wp.vec3, True)
        self.surf, self.surf_n = z((B, P), wp.vec3, True), z((B, P), wp.vec3, True)
        self.col, self.col_n = z((B, Q), wp.vec3, True), z((B, Q), wp.vec3, True)
        self.energy = z(B, grad=True)
        self.ones = wp.ones(B, dtype=float, device=d)
        self.active = wp.ones(B, dtype=int, device=d)
        self.counter = wp.zeros(1, dtype=int, device=d)
        self.barrier_lo, self.barrier_hi = z(B, wp.vec3), z(B, wp.vec3)  # hand boxes of the object -> hand barriers
        self._scratch = {}
        self.lr, self.lower, self.upper, self.dof_lower, self.dof_upper = adam_groups(
            hand, options.lr_translation, options.lr_rotation, options.lr_joint)
        self.com = wp.vec3(*obj.center_of_mass.astype(np.float32))
        self.reads = reads
        if "surface" in reads:
            self.match_y, self.match_n, self.match_d = z((B, P), wp.vec3), z((B, P), wp.vec3), z((B, P))
            self.contacts = wp.zeros((B, options.fc_contacts), dtype=int, device=d)
            self.wrench = z(B, wp.spatial_vector, True)
        if reads & {"collision", "collision_full"}:
            self.col_c, self.col_cn, self.col_d = z((B, Q), wp.vec3), z((B, Q), wp.vec3), z((B, Q))
        if "collision_object" in self.terms:
            # object -> hand barrier on the first FPS samples only (FPS order: a coarser, still even, cover)
            self.barrier_points = obj.surface_points[: min(obj.surface_count, options.barrier_object_points)]
        if "penetration" in self.terms:
            self.pen_points = obj.surface_points[: min(obj.surface_count, options.penetration_object_points)]
            self.hand_lo, self.hand_hi = z(B, wp.vec3), z(B, wp.vec3)  # boxes of the posed hands (E_pen's cull)
        if "contact_map" in reads:
            N = target.points.shape[0]
            self.cmap_index, self.cmap = z((B, N), int), z((B, N), float, True)
            self.cmap_spheres = z((B, hand.surface_groups.shape[0] - 1), wp.vec4)  # the arg-min's group bounds
            self.cmap_warm = False  # cmap_index holds an arg-min to start the next one from
        if "obstacles" in reads and obstacles.cloud is not None:
            cloud = obstacles.cloud
            self.obs_c, self.obs_cn, self.obs_d = z((B, Q), wp.vec3), z((B, Q), wp.vec3), z((B, Q))
            self.obs_points = cloud.surface_points[: min(cloud.surface_count, 2 * options.barrier_object_points)]
        self.field = field
        self._field = None if field is None else field.struct
        self.cuda_graph = bool(cuda_graph) and wp.get_device(d).is_cuda
        self.graphs = {}

    def scratch(self, term: str, points: bool = False) -> tuple:
        """Gradient buffers of a one-pass barrier term (kernels.energies.barrier_scratch), made on first use (the
        first, eager step) and reused."""
        if term not in self._scratch:
            Q = self.hand.collision_count if points else 0
            self._scratch[term] = energies.barrier_scratch(self.B, self.hand.link_count, Q, self.device)
        return self._scratch[term]

    # -- pieces of a step -------------------------------------------------------------------------------------
    def kinematics(self):
        """Link frames and world surface / collision samples at the current poses (recorded on an active tape)."""
        kinematics(self.hand, self.pose, self.link_rot, self.link_pos,
                   {"surface": (self.surf, self.surf_n), "collision": (self.col, self.col_n)})

    def correspond(self, rematch: bool = True):
        """Correspondences off the tape; the surface matches (and force-closure contacts) and the contact-map
        arg-mins only when rematch."""
        h, o, opt = self.hand, self.obj, self.options
        if rematch and "surface" in self.reads:
            matching.match_surface(o, float(opt.match_max_distance), opt.fc_nearest_fraction, h.surface_inner,
                                   self.surf, self.match_y, self.match_n, self.match_d, self.contacts, self._field)
        if "collision" in self.reads:
            # the collision barrier needs distances below d_hat only; deeper points are still found within this
            reach = float(max(opt.collision_query_distance, 2.0 * h.spec.object_threshold))
            matching.match_near(o, reach, h.spec.object_threshold, self.col, self.col_c, self.col_cn, self.col_d,
                                self._field)
        if "collision_full" in self.reads:
            # E_pen counts a sample only within penetration_margin outside the object: samples farther outside its
            # box are left unmatched unqueried (same energy, most of the hand skips the BVH)
            box = float(getattr(opt, "penetration_margin", 0.0)) + PENETRATION_BOX_SLACK
            matching.match_near(o, float(max(0.2, 2.0 * o.extent)), box, self.col, self.col_c, self.col_cn,
                                self.col_d, self._field)
        if "contact_map" in self.reads and (rematch or not self.cmap_warm):
            t = self.target
            cmap_kernels.contact_argmin(self.surf, t.points, t.normals, GAMMA, self.cmap_index,
                                        self.hand.surface_groups, self.cmap_spheres, warm=self.cmap_warm)
            self.cmap_warm = True
        if "obstacles" in self.reads and self.obstacles.cloud is not None:
            matching.match_near(self.obstacles.cloud, self.obstacles.shell_depth, h.spec.object_threshold, self.col,
                                self.obs_c, self.obs_cn, self.obs_d)

    def add_energies(self, out: wp.array, weights: dict | None = None):
        """Add every term times its weight into out [B] (terms of weight 0 are skipped)."""
        weights = self.weights if weights is None else weights
        for name in self.terms:
            if weights[name] != 0.0:
                TERMS[name].launch(self, out, weights[name])

    def record_energy(self, tape: wp.Tape, out: wp.array, rematch: bool = True):
        """FK and the weighted total energy into out [B] on `tape`, correspondences re-computed off it."""
        with tape:
            self.kinematics()
        self.correspond(rematch)
        with tape:
            self.add_energies(out)

    def _step_body(self, rematch: bool):
        tape = wp.Tape()
        self.energy.zero_()
        self.record_energy(tape, self.energy, rematch)
        tape.backward(grads={self.energy: self.ones})
        o = self.options
        wp.launch(optim.increment_kernel, dim=1, inputs=[self.counter], device=self.device, record_tape=False)
        wp.launch(optim.adam_step_kernel, dim=(self.B, self.hand.pose_size), device=self.device,
                  inputs=[self.pose.grad, self.lr, self.lower, self.upper, self.active, self.counter, o.beta1,
                          o.beta2, o.adam_eps, o.grad_clip, o.lr_decay], outputs=[self.pose, self.m, self.v])
        wp.launch(optim.orthonormalize_r6_kernel, dim=self.B, inputs=[self.pose], device=self.device)
        tape.zero()

    def step(self, rematch: bool = True):
        """One optimiser step; on CUDA each step variant runs eagerly once (compiling its kernels), is then
        captured as a graph and replayed."""
        key = bool(rematch) and bool(self.reads & {"surface", "contact_map"})
        if not self.cuda_graph:
            self._step_body(key)
            return
        if key not in self.graphs:
            self.graphs[key] = None
            self._step_body(key)
        else:
            if self.graphs[key] is None:  # a capture records the step without running it: launch it below
                with wp.ScopedCapture(device=self.device) as cap:
                    self._step_body(key)
                self.graphs[key] = cap.graph
            wp.capture_launch(self.graphs[key])

    def run(self, steps: int, rematch_every: int = 1, progress=None, stop: threading.Event | None = None):
        """`steps` optimiser steps, surface correspondences and contact-map arg-mins re-matched every
        `rematch_every` steps (DiPGrasp: 10; the fit: FitOptions.contact_rematch_every).
        progress: callable(n) told of each finished step; stop: an event that ends the run early when set."""
        for k in range(steps):
            if stop is not None and stop.is_set():
                return
            self.step(rematch=(k % rematch_every == 0))
            if progress is not None:
                progress(1)

    def term_values(self) -> dict:
        """Unweighted value of every term at the current poses (correspondences re-computed), numpy float64 [B]."""
        with wp.ScopedDevice(self.device):
            self.kinematics()
            self.correspond(rematch=True)
            out = {}
            for name in self.terms:
                arr = wp.zeros(self.B, dtype=float, device=self.device)
                TERMS[name].launch(self, arr, 1.0)
                out[name] = arr.numpy().astype(np.float64)
        return out

    def energy_and_gradient(self, pose: np.ndarray):
        """(weighted energy [B], d energy / d pose [B, D]) as float64 numpy at host poses [B, D] (correspondences
        re-computed at these poses). The search's own poses are overwritten."""
        self.pose.assign(np.ascontiguousarray(pose, dtype=np.float32))
        with wp.ScopedDevice(self.device):
            tape = wp.Tape()
            self.energy.zero_()
            self.record_energy(tape, self.energy)
            tape.backward(grads={self.energy: self.ones})
            e = self.energy.numpy().astype(np.float64)
            g = self.pose.grad.numpy().astype(np.float64)
            tape.zero()
        return e, g


# ------------------------------------------------------------------------------------------- chunked runs
def memory_per_pose(hand: HandModel, options, terms=PLAN_TERMS, map_points: int = 0) -> int:
    """Bytes of device memory one grasp needs in a search (buffers and their gradients, plus the final check's
    dense samples); map_points: N of contact_error's map."""
    L, P, Q, D = hand.link_count, hand.surface_count, hand.collision_count, hand.pose_size
    K = getattr(options, "fc_contacts", 0) if "force_closure" in terms else 0
    f = 4
    link = L * (36 + 12) * f * 2
    surface = P * (12 + 12) * f * 2 + P * (12 + 12 + 4) * f
    collision = Q * (12 + 12) * f * 2 + Q * (12 + 12 + 4) * f
    pose = D * f * 4  # pose, grad, m, v
    check = hand.check_count * 12 * 2 + L * 16  # final_check adds dense samples and per-link contact buffers
    contact_map = map_points * f * 3 if "contact_error" in terms else 0  # arg-min index, map and its gradient
    return link + surface + collision + pose + check + contact_map + K * 4 + len(terms) * f * 2 + 24 * f


def chunk_size(hand: HandModel, options, terms=PLAN_TERMS, map_points: int = 0) -> int:
    """Grasps per chunk: options.memory_budget_mb (on CUDA at most half the free memory) over memory_per_pose."""
    per = memory_per_pose(hand, options, terms, map_points)
    budget = options.memory_budget_mb * 2**20
    dev = wp.get_device(hand.device)
    if dev.is_cuda:
        budget = min(budget, 0.5 * dev.free_memory)
    return max(1, int(budget // per))


def chunks(total: int, per_chunk: int, multiple: int = 1):
    """(start, stop) ranges covering range(total); each chunk holds a multiple of `multiple` rows (but one)."""
    per_chunk = max(multiple, (per_chunk // multiple) * multiple)
    for start in range(0, total, per_chunk):
        yield start, min(total, start + per_chunk)


def search_field(obj: ObjectModel, options):
    """The object field the search reads for obj under options (object_field's grid sizes from the options), or
    None (the BVH) where it would be too large (object_field.field_or_none)."""
    from .object_field import field_or_none

    return field_or_none(obj, spacing=float(options.field_spacing), band=float(options.field_band),
                        coarse_spacing=float(options.field_coarse_spacing), reach=float(options.match_max_distance))


def worker_threads(device, options, threads: int | None = None) -> int:
    """Worker threads for chunks on `device`: 1 on CUDA (one stream does the work), else `threads`, else
    options.threads (0 or missing: one per core, os.cpu_count())."""
    return cpu_workers(device, getattr(options, "threads", 0) if threads is None else threads)


_tape_lock = threading.Lock()


def _thread_local_tape():
    """Make Warp's active tape per thread, once per process.

    wp.Tape records into one process-wide slot (warp's runtime.tape), so two threads recording at once would
    write into each other's tapes (or raise). This replaces the slot by a property backed by threading.local:
    the thread that had a tape keeps it, every other thread starts with none. Nothing else changes, so
    single-threaded code behaves exactly as before.
    """
    import warp._src.context as context

    wp.init()
    runtime_type = type(context.runtime)
    with _tape_lock:
        if isinstance(runtime_type.__dict__.get("tape"), property):
            return
        local = threading.local()
        local.tape = context.runtime.__dict__.pop("tape", None)

        def get(self):
            return getattr(local, "tape", None)

        def put(self, value):
            local.tape = value

        runtime_type.tape = property(get, put)


def _load_kernels(device, terms):
    """Load (compiling if needed) the kernel modules a search of `terms` launches, before the workers start:
    Warp does not lock a module's first load, so two threads must not race to it."""
    from .kernels import kinematics as kinematics_kernels

    modules = [kinematics_kernels, matching, energies, optim]
    if set(terms) & set(SCENE_TERMS):
        modules.append(scene_kernels)
    if set(terms) & {"contact_error", "penetration"}:
        modules.append(cmap_kernels)
    for module in modules:
        wp.load_module(module, device=device)


def _in_threads(fn, ranges, threads: int, device, terms):
    """map_in_threads with the search's kernel modules loaded first."""
    return map_in_threads(fn, ranges, threads, lambda: _load_kernels(device, terms))


def map_in_threads(fn, ranges, threads: int, load=None, name: str = "warpgrasp-search") -> list:
    """[fn(a, b, stop) for (a, b) in ranges], in `threads` worker threads (named `name`-N) when there are several
    ranges; load(), if given, runs first (load the kernel modules fn launches: Warp does not lock a module's first
    load). Ctrl-C (KeyboardInterrupt in the waiting thread) sets the stop event that fn's searches check each step,
    waits for the workers and re-raises."""
    stop = threading.Event()
    if threads <= 1 or len(ranges) <= 1:
        return [fn(a, b, stop) for a, b in ranges]
    _thread_local_tape()
    if load is not None:
        load()
    with ThreadPoolExecutor(max_workers=min(threads, len(ranges)), thread_name_prefix=name) as pool:
        futures = [pool.submit(fn, a, b, stop) for a, b in ranges]
        try:
            return [f.result() for f in futures]
        except BaseException:
            stop.set()
            raise


# A worker thread gets at least this many grasps: below it the GIL-held Python side of each launch, not the
# kernel, is the cost, and a second thread only waits for the first (Barrett, 2-core CPU: 32 grasps a thread
# gain 1.2x, 128 gain 1.2-1.9x; bench/results/plan-barrett-issue17-cpu-2026-12-16.json).
MIN_GRASPS_PER_THREAD = 16


def chunk_ranges(hand, options, terms, total: int, threads: int, multiple: int = 1, map_points: int = 0):
    """Chunks of a run: within the memory budget (chunk_size), each a multiple of `multiple` rows, and, on several
    threads, at least min(threads, total // MIN_GRASPS_PER_THREAD) of them, as even as the budget allows."""
    per = chunk_size(hand, options, terms, map_points)
    split = min(threads, total // MIN_GRASPS_PER_THREAD)
    if split > 1:
        units = -(-total // multiple)  # whole groups of `multiple` rows, shared out over `split` chunks
        per = min(per, multiple * -(-units // split))
    return list(chunks(total, per, multiple))


def run_chunks(fn, hand: HandModel, options, terms, total: int, threads: int | None = None, multiple: int = 1,
               map_points: int = 0) -> list:
    """[fn(a, b, stop) for every chunk (a, b) of range(total)], in chunk order: chunks within the memory budget,
    each a multiple of `multiple` rows (a fit's whole maps), run in worker threads on CPU (worker_threads; at
    least min(threads, total // MIN_GRASPS_PER_THREAD) chunks). fn builds its own Search of rows a:b and runs it
    with `stop` (a threading.Event set on Ctrl-C); map_points: N of contact_error's map (chunk_size)."""
    n_threads = worker_threads(hand.device, options, threads)
    ranges = chunk_ranges(hand, options, terms, total, n_threads, multiple, map_points)
    return _in_threads(fn, ranges, n_threads, hand.device, terms)


def descend(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options, steps: int, rematch_every: int = 1,
            terms=PLAN_TERMS, obstacles: SceneObstacles | None = None, progress=None,
            cuda_graph: bool = True, field=None, threads: int | None = None) -> np.ndarray:
    """Optimised poses [B, D] (float32 values as float64) after `steps` steps from pose [B, D], in chunks.
    progress: callable(n) told of n grasp-steps done (from the worker threads). field: Search's. threads:
    worker threads on CPU (default options.threads; see worker_threads); the result does not depend on it."""
    out = np.empty_like(np.asarray(pose, dtype=np.float64))
    n_threads = worker_threads(hand.device, options, threads)
    if field is None and getattr(options, "object_field", False):
        field = search_field(obj, options)  # once, before the workers start

    def one(a, b, stop):
        search = Search(hand, obj, pose[a:b], options, terms, obstacles=obstacles, cuda_graph=cuda_graph, field=field)
        search.run(steps, rematch_every, (lambda n, m=b - a: progress(n * m)) if progress else None, stop)
        if stop.is_set():
            return
        out[a:b] = search.pose.numpy()

    _in_threads(one, chunk_ranges(hand, options, terms, len(pose), n_threads), n_threads, hand.device, terms)
    return out


def evaluate(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options, terms=PLAN_TERMS,
             obstacles: SceneObstacles | None = None, threads: int | None = None):
    """(weighted total [B], unweighted terms {name: [B]}) at the given poses, in chunks, on obj's BVH (never
    a field: these are the reported energies). threads: as descend's."""
    weights = term_weights(options, terms)
    n_threads = worker_threads(hand.device, options, threads)
    ranges = chunk_ranges(hand, options, terms, len(pose), n_threads)
    if not ranges:
        return np.zeros(0), {t: np.zeros(0) for t in terms}

    def one(a, b, stop):
        return Search(hand, obj, pose[a:b], options, terms, obstacles=obstacles).term_values()

    parts = _in_threads(one, ranges, n_threads, hand.device, terms)
    totals = [sum(weights[t] * vals[t] for t in terms) for vals in parts]
    return np.concatenate(totals), {t: np.concatenate([vals[t] for vals in parts]) for t in terms}


def evaluate_energy(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options=None):
    """(total energy [B], per-term unweighted values {name: [B]}) of the DiPGrasp terms at the given poses, on
    the full mesh. options: PlanOptions (default PlanOptions())."""
    from .options import PlanOptions

    opt = options or PlanOptions()
    pose = check_pose(hand, pose)
    check_same_device(hand, obj)
    return evaluate(hand, obj, pose, opt, PLAN_TERMS)
