"""Batched forward kinematics of hand link trees and their surface points.

Grasp vector layout (row b of `pose`, D = 9 + dof columns):
    pose[b, 0:3]  wrist (root link) translation in the object frame, m
    pose[b, 3:9]  wrist rotation as r6 = first two columns of R (Gram-Schmidt restores R; see rotation_from_r6)
    pose[b, 9:]   independent joint values in the hand's dof order, rad or m
Link frames are kept as (rotation mat33, position vec3) pairs so every step is a plain product that wp.Tape
differentiates; no quaternion normalisation is on the gradient path.
"""

import warp as wp

JOINT_FIXED = wp.constant(0)
JOINT_REVOLUTE = wp.constant(1)
JOINT_PRISMATIC = wp.constant(2)

POSE_ROTATION_START = 3
POSE_JOINT_START = 9


@wp.func
def rotation_from_r6(a1: wp.vec3, a2: wp.vec3) -> wp.mat33:
    """Gram-Schmidt of two 3-vectors into a rotation whose first two columns follow a1 and a2."""
    b1 = wp.normalize(a1)
    b2 = wp.normalize(a2 - wp.dot(b1, a2) * b1)
    b3 = wp.cross(b1, b2)
    return wp.matrix_from_cols(b1, b2, b3)


@wp.func
def axis_rotation(axis: wp.vec3, angle: float) -> wp.mat33:
    """Rodrigues rotation about a unit axis."""
    c = wp.cos(angle)
    s = wp.sin(angle)
    t = 1.0 - c
    x = axis[0]
    y = axis[1]
    z = axis[2]
    return wp.mat33(
        t * x * x + c, t * x * y - s * z, t * x * z + s * y,
        t * x * y + s * z, t * y * y + c, t * y * z - s * x,
        t * x * z - s * y, t * y * z + s * x, t * z * z + c,
    )


@wp.kernel
def forward_kinematics_kernel(
    pose: wp.array2d(dtype=float),
    # Model:
    joint_parent: wp.array(dtype=int),
    joint_type: wp.array(dtype=int),
    joint_dof: wp.array(dtype=int),
    joint_scale: wp.array(dtype=float),
    joint_offset: wp.array(dtype=float),
    joint_axis: wp.array(dtype=wp.vec3),
    joint_origin_rot: wp.array(dtype=wp.mat33),
    joint_origin_pos: wp.array(dtype=wp.vec3),
    joint_post_rot: wp.array(dtype=wp.mat33),
    joint_post_pos: wp.array(dtype=wp.vec3),
    # outputs
    link_rot_out: wp.array2d(dtype=wp.mat33),
    link_pos_out: wp.array2d(dtype=wp.vec3),
):
    """One thread per grasp walks the tree. pose [B, D]; joint j places link j + 1; link_* [B, L]."""
    b = wp.tid()
    R0 = rotation_from_r6(
        wp.vec3(pose[b, 3], pose[b, 4], pose[b, 5]), wp.vec3(pose[b, 6], pose[b, 7], pose[b, 8])
    )
    link_rot_out[b, 0] = R0
    link_pos_out[b, 0] = wp.vec3(pose[b, 0], pose[b, 1], pose[b, 2])
    for j in range(joint_parent.shape[0]):
        p = joint_parent[j]
        Rp = link_rot_out[b, p]
        tp = link_pos_out[b, p]
        Ro = joint_origin_rot[j]
        to = joint_origin_pos[j]
        Rq = wp.identity(3, dtype=float)
        tq = wp.vec3(0.0)
        kind = joint_type[j]
        if kind != JOINT_FIXED:
            q = joint_scale[j] * pose[b, POSE_JOINT_START + joint_dof[j]] + joint_offset[j]
            if kind == JOINT_REVOLUTE:
                Rq = axis_rotation(joint_axis[j], q)
            else:
                tq = q * joint_axis[j]
        Rj = Rp * Ro * Rq
        tj = tp + Rp * (to + Ro * tq)
        link_rot_out[b, j + 1] = Rj * joint_post_rot[j]
        link_pos_out[b, j + 1] = tj + Rj * joint_post_pos[j]


@wp.kernel
def transform_points_kernel(
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    # Model:
    point_link: wp.array(dtype=int),
    point_local: wp.array(dtype=wp.vec3),
    normal_local: wp.array(dtype=wp.vec3),
    # outputs
    point_out: wp.array2d(dtype=wp.vec3),
    normal_out: wp.array2d(dtype=wp.vec3),
):
    """Link-frame samples to the object frame. Launch dim (B, P); point_* [P]; *_out [B, P]."""
    b, i = wp.tid()
    link = point_link[i]
    R = link_rot[b, link]
    point_out[b, i] = link_pos[b, link] + R * point_local[i]
    normal_out[b, i] = R * normal_local[i]


# ------------------------------------------------------------------------------------------------- launchers
SAMPLE_SETS = {  # HandModel fields of each sample set: (link [P], local points [P], local normals [P])
    "surface": ("surface_link", "surface_local", "surface_normal_local"),
    "collision": ("collision_link", "collision_local", "collision_normal_local"),
    "check": ("check_link", "check_local", "check_normal_local"),
}


def launch_forward_kinematics(hand, pose, link_rot_out, link_pos_out):
    """Link frames of B grasps: pose float [B, D] -> link_rot_out mat33 [B, L], link_pos_out vec3 [B, L]."""
    wp.launch(forward_kinematics_kernel, dim=pose.shape[0], device=hand.device,
              inputs=[pose, hand.joint_parent, hand.joint_type, hand.joint_dof, hand.joint_scale, hand.joint_offset,
                      hand.joint_axis, hand.joint_origin_rot, hand.joint_origin_pos, hand.joint_post_rot,
                      hand.joint_post_pos],
              outputs=[link_rot_out, link_pos_out])


def launch_transform_samples(hand, which, link_rot, link_pos, points_out, normals_out):
    """One sample set ("surface", "collision", "check") of B posed hands into points_out / normals_out [B, P]."""
    link, local, nlocal = (getattr(hand, name) for name in SAMPLE_SETS[which])
    wp.launch(transform_points_kernel, dim=(link_rot.shape[0], link.shape[0]), device=hand.device,
              inputs=[link_rot, link_pos, link, local, nlocal], outputs=[points_out, normals_out])


def kinematics(hand, pose, link_rot_out, link_pos_out, samples: dict):
    """FK and then every sample set in `samples` ({which: (points_out, normals_out)}), in that order."""
    launch_forward_kinematics(hand, pose, link_rot_out, link_pos_out)
    for which, (points_out, normals_out) in samples.items():
        launch_transform_samples(hand, which, link_rot_out, link_pos_out, points_out, normals_out)
