"""Squeeze targets from balanced contact forces (BODex's squeeze pose).

The shake test closes the hand toward a squeeze target; a joint held by a PD drive of stiffness k at q while its
target is q_s pushes with k (q_s - q). Moving every finger a fixed fraction toward the closed pose gives forces that
nobody balanced: at kp 5 N m/rad, 0.2 rad is 1 N m, ~20 N at a fingertip, and unequal fingers shove the object out
of the hand. BODex instead sets q_s = q + K^-1 J^T f for contact forces f that cancel each other (internal forces):
each finger presses with f at equilibrium and the object feels no net push.

Here (PlanOptions.squeeze_mode = "force"), per grasp: one contact per link with surface samples within
squeeze_contact_distance of the object (their mean closest object point and normal); forces in linearised friction
cones (squeeze_cone_edges edges, squeeze_friction_share x friction) pressing into the object, the mean normal force
per contact fixed at squeeze_force N, as close to cancelling as the contacts allow (internal_forces); the contact
points' Jacobians by finite differences of forward kinematics; each dof's stiffness as the simulator's drives give
it (dof_stiffness). A grasp touching with fewer than two links keeps the fraction squeeze (pregrasp.squeeze_poses).
"""

from __future__ import annotations

import numpy as np

from .kinematics import forward_kinematics, to_pose_array, transform_samples
from .kernels import checks as check_kernels
from .pregrasp import squeeze_poses
from .search import chunk_size, chunks
from .types import HandModel, ObjectModel

__all__ = ["squeeze_targets", "link_contacts", "internal_forces", "contact_jacobians", "force_squeeze_poses",
           "dof_stiffness"]


def squeeze_targets(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt) -> np.ndarray:
    """The squeeze poses [B, D] of grasps `pose` by opt.squeeze_mode: "fraction" (pregrasp.squeeze_poses) or
    "force" (force_squeeze_poses)."""
    if opt.squeeze_mode == "force":
        return force_squeeze_poses(hand, obj, pose, opt)[0]
    return squeeze_poses(hand, np.asarray(pose, dtype=np.float64), opt)


def link_contacts(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt):
    """Per grasp and link: (touching bool [B, L], point [B, L, 3], normal [B, L, 3] unit, out of the object), the
    mean closest object point and normal of the link's surface samples within opt.squeeze_contact_distance (m)."""
    B, L = len(pose), hand.link_count
    touching = np.zeros((B, L), bool)
    point, normal = np.zeros((B, L, 3)), np.zeros((B, L, 3))
    for a, b in chunks(B, chunk_size(hand, opt)):
        link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose[a:b]))
        surf, _ = transform_samples(hand, link_rot, link_pos, "surface")
        count, nsum, psum = check_kernels.links_in_contact(hand, obj, opt.squeeze_contact_distance, surf)
        c = count.numpy()
        n = nsum.numpy().astype(np.float64)
        length = np.linalg.norm(n, axis=2, keepdims=True)
        touching[a:b] = (c > 0) & (length[..., 0] > 1e-9)
        point[a:b] = psum.numpy() / np.maximum(c, 1)[..., None]
        normal[a:b] = np.where(length > 1e-9, n / np.maximum(length, 1e-12), 0.0)
    return touching, point, normal


def internal_forces(points: np.ndarray, normals: np.ndarray, mask: np.ndarray, center: np.ndarray, force: float,
                    friction: float, edges: int = 4, length: float = 0.05, eps: float = 1e-3, iterations: int = 300):
    """Contact forces [B, C, 3] (N, on the object, pressing into it) that cancel each other as far as the contacts
    allow, with a mean normal force of `force` per contact, inside linearised cones (`edges` edges, half-angle
    atan(friction)); and the net force left [B] (N). points / normals [B, C, 3] (normals out of the object), mask
    bool [B, C] (the contacts that exist), center [3]: the moment reference, length (m) scales moments.

    Edge weights w >= 0 minimise |G w|^2 + rho (sum w - total)^2 + eps |w|^2 (G: the edges' wrenches), by
    accelerated projected gradient over the whole batch."""
    B, C, _ = points.shape
    ref = np.where(np.abs(normals[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    t1 = np.cross(normals, ref)
    t1 /= np.maximum(np.linalg.norm(t1, axis=-1, keepdims=True), 1e-12)
    t2 = np.cross(normals, t1)
    ang = 2 * np.pi * np.arange(edges) / edges
    dirs = (-normals[:, :, None, :] + friction * (np.cos(ang)[None, None, :, None] * t1[:, :, None, :]
                                                  + np.sin(ang)[None, None, :, None] * t2[:, :, None, :]))
    dirs = dirs * mask[:, :, None, None]  # [B, C, E, 3]; absent contacts push nothing
    moments = np.cross((points - center)[:, :, None, :], dirs) / length
    G = np.concatenate([dirs, moments], axis=3).reshape(B, C * edges, 6)  # rows: edges
    active = np.repeat(mask, edges, axis=1).astype(np.float64)  # [B, CE]
    total = force * mask.sum(axis=1)  # [B]
    rho = 10.0
    lip = 2.0 * (np.einsum("bki,bki->b", G, G) + rho * active.sum(axis=1) + eps)  # >= the gradient's Lipschitz bound
    w = active * (total / np.maximum(active.sum(axis=1), 1))[:, None]  # start: equal weights
    y, w_prev, t = w.copy(), w.copy(), 1.0
    for _ in range(iterations):
        grad = 2.0 * (np.einsum("bki,bi->bk", G, np.einsum("bki,bk->bi", G, y))
                      + rho * (y.sum(axis=1) - total)[:, None] * active + eps * y)
        w = np.maximum(y - grad / lip[:, None], 0.0) * active
        t_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        y = w + ((t - 1.0) / t_next) * (w - w_prev)
        w_prev, t = w, t_next
    f = (w.reshape(B, C, edges, 1) * dirs).sum(axis=2)
    net = np.linalg.norm(np.einsum("bki,bk->bi", G, w)[:, :3], axis=1)
    return f, net


def dof_stiffness(hand: HandModel, opt) -> np.ndarray:
    """float [dof]: the drive stiffness each hand dof feels in simulation: every joint of the dof (mimic followers
    too) has its own drive, so k_dof = sum of stiffness x scale^2 over them (opt.joint_stiffness /
    prismatic_stiffness)."""
    kind = hand.joint_type.numpy()
    dof = hand.joint_dof.numpy()
    scale = hand.joint_scale.numpy().astype(np.float64)
    k = np.zeros(len(hand.dof_names))
    for j in np.flatnonzero(dof >= 0):
        k[dof[j]] += scale[j] ** 2 * (opt.prismatic_stiffness if kind[j] == 2 else opt.joint_stiffness)
    return np.maximum(k, 1e-9)


def contact_jacobians(hand: HandModel, pose: np.ndarray, links: np.ndarray, points: np.ndarray, opt,
                      step: float = 1e-4) -> np.ndarray:
    """d(contact point)/d(dof) [B, C, 3, D] by finite differences of forward kinematics: contact c of grasp b sits
    at points[b, c] (object frame) on link links[b, c] and moves with it; chunked like the final check."""
    B, C = links.shape
    D = len(hand.dof_names)
    jac = np.zeros((B, C, 3, D))

    def frames(p):  # rotation and position of each contact's link [n, C, 3, 3], [n, C, 3]
        rot, pos = (a.numpy().astype(np.float64) for a in forward_kinematics(hand, to_pose_array(hand, p)))
        return np.take_along_axis(rot, l[..., None, None], axis=1), np.take_along_axis(pos, l[..., None], axis=1)

    for a, b in chunks(B, chunk_size(hand, opt)):
        l, x = links[a:b], points[a:b]
        rot0, pos0 = frames(pose[a:b])
        local = np.einsum("bcji,bcj->bci", rot0, x - pos0)  # R^T (p - t)
        for k in range(D):
            p = pose[a:b].copy()
            p[:, 9 + k] += step
            rot, pos = frames(p)
            jac[a:b, ..., k] = (np.einsum("bcij,bcj->bci", rot, local) + pos - x) / step
    return jac


def force_squeeze_poses(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt):
    """Squeeze targets [B, D] (module docstring) and a bool [B] of the grasps that got the force squeeze (the others
    keep pregrasp.squeeze_poses). opt: PlanOptions (squeeze_force, squeeze_contact_distance, squeeze_friction_share,
    squeeze_cone_edges, friction, joint_stiffness, prismatic_stiffness, squeeze_fraction for the fallback)."""
    pose = np.asarray(pose, dtype=np.float64)
    out = squeeze_poses(hand, pose, opt)
    touching, point, normal = link_contacts(hand, obj, pose, opt)
    used = touching.sum(axis=1) >= 2
    rows = np.flatnonzero(used)
    if len(rows) == 0:
        return out, used
    # each grasp's touching links first, in as many slots as the grasp touching most has: the solver and the
    # Jacobians work on contacts only, not on every link
    slots = int(touching[rows].sum(axis=1).max())
    links = np.argsort(~touching[rows], axis=1, kind="stable")[:, :slots]
    mask = np.take_along_axis(touching[rows], links, axis=1)
    pts = np.take_along_axis(point[rows], links[..., None], axis=1)
    nrm = np.take_along_axis(normal[rows], links[..., None], axis=1)
    f, _ = internal_forces(pts, nrm, mask, np.asarray(obj.center_of_mass, dtype=np.float64), opt.squeeze_force,
                           opt.squeeze_friction_share * opt.friction, opt.squeeze_cone_edges,
                           max(0.5 * obj.extent, 0.01))
    # the hand pushes the object with f, so the joints exert J^T f (f acts at each link's contact point)
    tau = np.einsum("bcid,bci->bd", contact_jacobians(hand, pose[rows], links, pts, opt), f)
    out[rows, 9:] = np.clip(pose[rows, 9:] + tau / dof_stiffness(hand, opt), hand.dof_lower, hand.dof_upper)
    return out, used
