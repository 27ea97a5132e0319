<?xml version="1.0"?>
<!-- A small 7-joint arm for pyclik's examples: no meshes, so it needs no other package.
     Axes z, y, z, y, z, y, z (a spherical shoulder and wrist); lengths in m, limits in rad
     and rad/s, efforts in N m; the links are rods of uniform density along their length. -->
<robot name="pyclik_arm">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="80"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.025"/>
      <mass value="3"/>
      <inertia ixx="0.001825" ixy="0" ixz="0" iyy="0.001825" iyz="0" izz="0.0024"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" velocity="2" effort="80"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="3"/>
      <inertia ixx="0.0237" ixy="0" ixz="0" iyy="0.0237" iyz="0" izz="0.0024"/>
    </inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2.2" effort="60"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.025"/>
      <mass value="2.5"/>
      <inertia ixx="0.001521" ixy="0" ixz="0" iyy="0.001521" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.1" upper="2.9" velocity="2.2" effort="60"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.125"/>
      <mass value="2.5"/>
      <inertia ixx="0.01402" ixy="0" ixz="0" iyy="0.01402" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2.6" effort="20"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.025"/>
      <mass value="1.5"/>
      <inertia ixx="0.0009125" ixy="0" ixz="0" iyy="0.0009125" iyz="0" izz="0.0012"/>
    </inertial>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="3" velocity="2.6" effort="20"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.025"/>
      <mass value="1"/>
      <inertia ixx="0.0006083" ixy="0" ixz="0" iyy="0.0006083" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2.6" effort="20"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="0.5"/>
      <inertia ixx="0.0006167" ixy="0" ixz="0" iyy="0.0006167" iyz="0" izz="0.0004"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link7"/>
    <child link="tool"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
