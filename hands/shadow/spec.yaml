# Shadow Dexterous Hand, right; kinematics from dexsuite/dex-urdf (see fact sheet), geometry authored by warpgrasp
# (rooted at the palm: forearm and wrist joints WRJ2/WRJ1 dropped, 22 DOF)
description: hand.urdf
palm_link: palm
# palm faces -y, fingers point +z from the origin at the wrist; the axis leans toward the fingers
# and a little toward the thumb (+x) to aim between thumb and fingers (mid-range guess [0.201, -0.710, 0.675])
approach_axis: [0.1005, -0.7035, 0.7035]
palm_offset: [0.06, 0.11]
open_pose:
  FFJ4: -0.2    # spread: FF toward +x, RF/LF toward -x
  FFJ3: 0.0
  FFJ2: 0.0
  FFJ1: 0.0
  MFJ4: 0.0
  MFJ3: 0.0
  MFJ2: 0.0
  MFJ1: 0.0
  RFJ4: -0.2
  RFJ3: 0.0
  RFJ2: 0.0
  RFJ1: 0.0
  LFJ5: 0.0
  LFJ4: -0.3
  LFJ3: 0.0
  LFJ2: 0.0
  LFJ1: 0.0
  THJ5: -0.5    # thumb swung out, away from the index finger (tip 13 mm farther out); README "Thumb pre-shape"
  THJ4: 0.6     # thumb part way in front of the palm, straight
  THJ3: 0.0
  THJ2: 0.0
  THJ1: 0.0
closed_pose:
  FFJ4: 0.0
  FFJ3: 1.18
  FFJ2: 0.79
  FFJ1: 0.5
  MFJ4: 0.0
  MFJ3: 1.18
  MFJ2: 0.79
  MFJ1: 0.5
  RFJ4: 0.0
  RFJ3: 1.18
  RFJ2: 0.79
  RFJ1: 0.5
  LFJ5: 0.785
  LFJ4: 0.0
  LFJ3: 1.18
  LFJ2: 0.79
  LFJ1: 0.5
  THJ5: 0.5
  THJ4: 1.22
  THJ3: 0.0
  THJ2: 0.698
  THJ1: 1.5
contact_links: [palm, lfmetacarpal,
                ffproximal, ffmiddle, ffdistal,
                mfproximal, mfmiddle, mfdistal,
                rfproximal, rfmiddle, rfdistal,
                lfproximal, lfmiddle, lfdistal,
                thproximal, thmiddle, thdistal]
surface_samples_per_link: 32
collision_exceptions:
  - [palm, thproximal]   # thumb proximal box sits in the palm's thenar corner in every pose
barrier: {object_threshold: 0.005, self_threshold: 0.002}
# every seed rolled so that the thumb closes across the object's narrow side (PlanOptions.seed_narrow_roll = None
# takes this): measured with the thumb pre-shape above, every planned grasp shake-tested (bench/plan_variants.py,
# bench/results/plan-variants-shadow-thumb-narrow-roll-*-cpu-2026-12-17.json): held 55 -> 63 of 96 on the 4
# selection objects, 63 -> 69 of 96 on 4 untuned ones
seed_narrow_roll: 1.0
