# SCHUNK SVH 5-finger hand, right; kinematics from dexsuite/dex-urdf (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: right_hand_e1
# palm faces +y, fingers point +z; the e1 origin is at the wrist, so the axis leans toward the
# fingers to aim at the palm centre (mid-range guess is [0, 0.456, 0.890])
approach_axis: [0.0, 0.6, 0.8]
# measured from the wrist-level origin; open thumb and wrist flange stand ~6 cm proud along y
palm_offset: [0.09, 0.13]
open_pose:
  right_hand_Thumb_Opposition: 0.0
  right_hand_Thumb_Flexion: 0.0
  right_hand_Ring_Finger: 0.0
  right_hand_Finger_Spread: 0.4
  right_hand_Pinky: 0.0
  right_hand_Index_Finger_Proximal: 0.0
  right_hand_Index_Finger_Distal: 0.0
  right_hand_Middle_Finger_Proximal: 0.0
  right_hand_Middle_Finger_Distal: 0.0
# a fist with the thumb under the fingers; more opposition also curls the palm (j5 mimic)
# and drives ring/pinky into the middle finger, so it stays low
closed_pose:
  right_hand_Thumb_Opposition: 0.2
  right_hand_Thumb_Flexion: 0.8
  right_hand_Ring_Finger: 0.7
  right_hand_Finger_Spread: 0.4
  right_hand_Pinky: 0.7
  right_hand_Index_Finger_Proximal: 0.55
  right_hand_Index_Finger_Distal: 1.0
  right_hand_Middle_Finger_Proximal: 0.55
  right_hand_Middle_Finger_Distal: 1.0
contact_links: [right_hand_e1, right_hand_e2,
                right_hand_a, right_hand_b, right_hand_c,
                right_hand_l, right_hand_p, right_hand_t,
                right_hand_k, right_hand_o, right_hand_s,
                right_hand_j, right_hand_n, right_hand_r,
                right_hand_i, right_hand_m, right_hand_q]
surface_samples_per_link: 32
collision_exceptions:
  - [right_hand_e1, right_hand_a]           # thumb proximal box overlaps the palm in every pose
  - [right_hand_e1, right_hand_virtual_j]   # ring knuckle sphere rests 1.5 mm from the palm
  - [right_hand_a, right_hand_c]            # thumb proximal / distal boxes overlap when flexed
  - [right_hand_i, right_hand_q]            # pinky proximal / distal boxes overlap when flexed
barrier: {object_threshold: 0.005, self_threshold: 0.002}
