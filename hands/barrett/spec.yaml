# Barrett BH8 hand (dex-urdf bhand_model); kinematics from dexsuite/dex-urdf (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: base_link
# palm top faces +z; the fact sheet's mid-range guess [0.001, -0.135, 0.991] leans to -y only
# because finger 3 sits on that side, so we use the symmetric palm normal
approach_axis: [0.0, 0.0, 1.0]
# palm top (knuckles) at z 0.091; the flat-open fingers lie at z 0.065..0.12
palm_offset: [0.09, 0.13]
# zero pose is flat open with fingers 1 and 2 facing finger 3; med/dist close toward NEGATIVE values here
# open: a pre-shape with the fingers bent a little (med -0.6, dist -0.3): from the flat zero pose the local
# search rarely curls the fingers around an object (measured: 1/16 shake-test successes on the can flat,
# 15/16 with this pre-shape)
open_pose:
  finger_1_prox_joint: 0.0
  finger_1_med_joint: -0.6
  finger_1_dist_joint: -0.3
  finger_2_prox_joint: 0.0
  finger_2_med_joint: -0.6
  finger_2_dist_joint: -0.3
  finger_3_med_joint: -0.6
  finger_3_dist_joint: -0.3
closed_pose:
  finger_1_prox_joint: 0.0
  finger_1_med_joint: -1.9
  finger_1_dist_joint: -0.785
  finger_2_prox_joint: 0.0
  finger_2_med_joint: -1.9
  finger_2_dist_joint: -0.785
  finger_3_med_joint: -1.9
  finger_3_dist_joint: -0.785
contact_links: [base_link, finger_1_prox_link, finger_2_prox_link,
                finger_1_med_liink, finger_2_med_link, finger_3_med_link,
                finger_1_dist_link, finger_2_dist_link, finger_3_dist_link]
surface_samples_per_link: 48
collision_exceptions: []
# seeds draw the two finger-spread joints uniform over their whole range (PlanOptions.seed_spread = None takes this):
# measured on 4 untuned YCB objects, 96 planned grasps, strict shake test (bench/plan_variants.py,
# bench/results/plan-variants-spread-untuned-cpu-2026-12-17.json): diversity of held grasps 0.13 -> 0.31 rad,
# held 79 -> 73 of 96; on the 4 selection objects 0.13 -> 0.28 rad, held 46 -> 47 of 64
seed_spread: 1.0
barrier: {object_threshold: 0.005, self_threshold: 0.002}
