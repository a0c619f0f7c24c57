# SAKE Robotics EZGripper Gen2, dual (2-finger) articulated; kinematics from SAKErobotics/EZGripper (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: left_ezgripper_palm_link
# knuckles at x 0.073, fingers close toward +x in the z = 0 plane; the mid-range guess
# [0.985, 0, 0.174] tilts in z only because the palm box is off-centre in z
approach_axis: [1.0, 0.0, 0.0]
# palm front at x 0.087; zero pose is flat open (fingers along +-y)
palm_offset: [0.10, 0.15]
open_pose:   # the second finger mimics the first
  left_ezgripper_knuckle_palm_L1_1: 0.0
  left_ezgripper_knuckle_L1_L2_1: 0.0
closed_pose:   # distal links meet in front of the palm
  left_ezgripper_knuckle_palm_L1_1: 1.36
  left_ezgripper_knuckle_L1_L2_1: 0.78
contact_links: [left_ezgripper_palm_link,
                left_ezgripper_finger_L1_1, left_ezgripper_finger_L2_1,
                left_ezgripper_finger_L1_2, left_ezgripper_finger_L2_2]
surface_samples_per_link: 64
collision_exceptions: []
barrier: {object_threshold: 0.005, self_threshold: 0.002}
