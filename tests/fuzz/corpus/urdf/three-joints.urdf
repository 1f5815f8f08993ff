<?xml version="1.0"?>
<robot name="fuzz_arm">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="tool"/>
  <link name="tip"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="1.5" effort="10"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4" rpy="1.5708 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" velocity="1.5" effort="10"/>
  </joint>
  <joint name="j3" type="prismatic">
    <parent link="l2"/><child link="tool"/>
    <origin xyz="0.1 0 0" rpy="0 0.5 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.2" velocity="0.1" effort="10"/>
  </joint>
  <joint name="tip_fixed" type="fixed">
    <parent link="tool"/><child link="tip"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
</robot>
