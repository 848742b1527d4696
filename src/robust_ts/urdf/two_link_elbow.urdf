<?xml version="1.0"?>
<!--
  The two-link elbow manipulator of the source paper (Table 1):
  l1 = l2 = 1 m, point masses m1 = 10 kg and m2 = 5 kg at the link tips,
  both joints about -y so that the arm moves in the x-z plane; with
  gravity (0, 0, -9.8) the tip is at
      x = l1 cos q1 + l2 cos(q1 + q2),   z = l1 sin q1 + l2 sin(q1 + q2).
  The inertial tags are exact point masses (zero rotational inertia); the
  visual geometry is only for the viewer.  Frame `tool` is the tip.
-->
<robot name="two_link_elbow">
  <material name="base"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="link"><color rgba="0.85 0.55 0.15 1"/></material>
  <material name="mass"><color rgba="0.15 0.35 0.75 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.08" length="0.16"/></geometry>
      <material name="base"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="5000" velocity="20"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="5000" velocity="20"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
