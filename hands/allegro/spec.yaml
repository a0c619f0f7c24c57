# Wonik Allegro hand, right; kinematics from dexsuite/dex-urdf (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: base_link
# palm faces +x, fingers point +z from the origin at the knuckle line; tilted 17 deg toward the
# fingers (mid-range guess [0.816, 0.100, 0.569])
approach_axis: [0.9535, 0.0, 0.3011]
# palm face is only 12 mm in front of the origin
palm_offset: [0.03, 0.08]
open_pose:
  joint_0.0: 0.0
  joint_1.0: 0.0
  joint_2.0: 0.0
  joint_3.0: 0.0
  joint_4.0: 0.0
  joint_5.0: 0.0
  joint_6.0: 0.0
  joint_7.0: 0.0
  joint_8.0: 0.0
  joint_9.0: 0.0
  joint_10.0: 0.0
  joint_11.0: 0.0
  joint_12.0: 0.9     # thumb turned part way in front of the palm (limits 0.263..1.396)
  joint_13.0: 0.6     # straight thumb twisted about its length, curls toward the middle finger (README)
  joint_14.0: 0.0
  joint_15.0: 0.0
closed_pose:   # a fist, thumb across below the fingers
  joint_0.0: 0.0
  joint_1.0: 1.2
  joint_2.0: 1.709
  joint_3.0: 1.618
  joint_4.0: 0.0
  joint_5.0: 1.2
  joint_6.0: 1.709
  joint_7.0: 1.618
  joint_8.0: 0.0
  joint_9.0: 1.2
  joint_10.0: 1.709
  joint_11.0: 1.618
  joint_12.0: 1.396
  joint_13.0: 1.163
  joint_14.0: 1.2
  joint_15.0: 1.3
contact_links: [base_link,
                link_1.0, link_2.0, link_3.0, link_3.0_tip,
                link_5.0, link_6.0, link_7.0, link_7.0_tip,
                link_9.0, link_10.0, link_11.0, link_11.0_tip,
                link_14.0, link_15.0, link_15.0_tip]
surface_samples_per_link: 32
collision_exceptions: []
barrier: {object_threshold: 0.005, self_threshold: 0.002}
