# Robotiq 3-finger adaptive gripper (articulated model); kinematics from ros-industrial-attic/robotiq (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: palm
# palm top faces +y; fingers 1 and 2 at -x, the middle finger at +x close toward x = 0
# (the fact sheet's guesses lean along x only because of that 2-vs-1 layout)
approach_axis: [0.0, 1.0, 0.0]
# palm top at y 0.051; the open fingers fan out to y 0.163
palm_offset: [0.09, 0.14]
open_pose:   # basic mode, fingers straight and splayed outward
  palm_finger_1_joint: 0.0
  finger_1_joint_1: 0.0
  finger_1_joint_2: 0.0
  finger_1_joint_3: 0.0
  palm_finger_2_joint: 0.0
  finger_2_joint_1: 0.0
  finger_2_joint_2: 0.0
  finger_2_joint_3: 0.0
  finger_middle_joint_1: 0.0
  finger_middle_joint_2: 0.0
  finger_middle_joint_3: 0.0
closed_pose:   # tips meet above the palm centre (the model allows joints to pi, far past the real gripper)
  palm_finger_1_joint: 0.0
  finger_1_joint_1: 0.9
  finger_1_joint_2: 1.0
  finger_1_joint_3: 1.0
  palm_finger_2_joint: 0.0
  finger_2_joint_1: 0.9
  finger_2_joint_2: 1.0
  finger_2_joint_3: 1.0
  finger_middle_joint_1: 0.9
  finger_middle_joint_2: 1.0
  finger_middle_joint_3: 1.0
contact_links: [palm,
                finger_1_link_1, finger_1_link_2, finger_1_link_3,
                finger_2_link_1, finger_2_link_2, finger_2_link_3,
                finger_middle_link_1, finger_middle_link_2, finger_middle_link_3]
surface_samples_per_link: 48
collision_exceptions:   # box stand-ins for the L-shaped link_1 meshes overlap the palm and link_3
  - [palm, finger_1_link_1]
  - [palm, finger_2_link_1]
  - [palm, finger_middle_link_1]
  - [finger_1_link_1, finger_1_link_3]
  - [finger_2_link_1, finger_2_link_3]
  - [finger_middle_link_1, finger_middle_link_3]
barrier: {object_threshold: 0.005, self_threshold: 0.002}
