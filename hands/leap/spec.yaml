# LEAP hand, right; kinematics from dexsuite/dex-urdf (see fact sheet), geometry authored by warpgrasp
description: hand.urdf
palm_link: palm_lower
# palm faces -z, fingers point +x from the origin at the index knuckle; the axis leans toward -y
# to aim at the middle of the palm (mid-range guess [0.177, 0.150, -0.973])
approach_axis: [0.0, -0.349, -0.937]
palm_offset: [0.04, 0.09]
open_pose:   # joints are named 0..15 as upstream; "1"/"5"/"9" flex the MCP, "0"/"4"/"8" spread
  "0": -0.15
  "1": 0.0
  "2": 0.0
  "3": 0.0
  "4": 0.0
  "5": 0.0
  "6": 0.0
  "7": 0.0
  "8": 0.15
  "9": 0.0
  "10": 0.0
  "11": 0.0
  "12": 0.8    # thumb swung out in front of the palm, straight
  "13": 0.0
  "14": 0.0
  "15": 0.0
closed_pose:   # fingers curled over, thumb pressing from below
  "0": 0.0
  "1": 1.1
  "2": 1.5
  "3": 1.6
  "4": 0.0
  "5": 1.1
  "6": 1.5
  "7": 1.6
  "8": 0.0
  "9": 1.1
  "10": 1.5
  "11": 1.6
  "12": 1.8
  "13": 0.0
  "14": 0.5
  "15": 0.4
contact_links: [palm_lower,
                mcp_joint, pip, dip, fingertip,
                mcp_joint_2, pip_2, dip_2, fingertip_2,
                mcp_joint_3, pip_3, dip_3, fingertip_3,
                thumb_pip, thumb_dip, thumb_fingertip]
surface_samples_per_link: 32
collision_exceptions: []
barrier: {object_threshold: 0.005, self_threshold: 0.002}
