<?xml version="1.0"?>
<!-- Tiny test hand for tests/test_energies.py: every primitive kind URDF has (box, sphere, cylinder) plus one
     mesh shape, and revolute, continuous and prismatic joints. Lengths in m. -->
<robot name="energy_hand">
  <link name="palm">
    <collision><geometry><box size="0.06 0.02 0.04"/></geometry></collision>
  </link>
  <link name="finger_a">
    <collision><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.008" length="0.04"/></geometry></collision>
    <collision><origin xyz="0 0 0.04"/><geometry><sphere radius="0.009"/></geometry></collision>
  </link>
  <link name="finger_b">
    <collision><origin xyz="0 0 0.02" rpy="0 0 0.3"/><geometry><box size="0.012 0.012 0.04"/></geometry></collision>
  </link>
  <link name="finger_b_tip">
    <collision><origin xyz="0 0 0"/><geometry><mesh filename="tip.obj"/></geometry></collision>
  </link>
  <link name="slider">
    <collision><origin xyz="0 0.02 0"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <joint name="a_joint" type="revolute">
    <parent link="palm"/><child link="finger_a"/>
    <origin xyz="0.025 0 0.02" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="1.0" effort="1" velocity="1"/>
  </joint>
  <joint name="b_joint" type="revolute">
    <parent link="palm"/><child link="finger_b"/>
    <origin xyz="-0.025 0 0.02" rpy="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="tip_joint" type="continuous">
    <parent link="finger_b"/><child link="finger_b_tip"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="slide_joint" type="prismatic">
    <parent link="palm"/><child link="slider"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.02" effort="1" velocity="1"/>
  </joint>
</robot>
