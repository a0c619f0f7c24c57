# Franka Emika Panda gripper (parallel jaw); kinematics from dexsuite/dex-urdf (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: panda_hand
# fingers slide along +-y and reach out along +z (pads z 0.059..0.113 m)
approach_axis: [0.0, 0.0, 1.0]
# hand body ends at z 0.066, finger tips at 0.113: the jaws straddle the object
palm_offset: [0.08, 0.12]
open_pose: {panda_finger_joint1: 0.04}   # 8 cm gap (panda_finger_joint2 mimics it)
closed_pose: {panda_finger_joint1: 0.0}
contact_links: [panda_hand, panda_leftfinger, panda_rightfinger]
surface_samples_per_link: 64
collision_exceptions:
  - [panda_leftfinger, panda_rightfinger]   # the pads meet at the closed limit
barrier: {object_threshold: 0.005, self_threshold: 0.002}
