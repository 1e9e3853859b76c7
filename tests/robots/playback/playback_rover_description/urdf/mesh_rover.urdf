<?xml version="1.0"?>
<!-- Written by tests/robots/playback/make_fixture.py: a four-wheel rover with STL, OBJ and DAE
     visuals, package:// and relative mesh paths, and two visuals whose files are missing
     (antenna: falls back to its collision cylinder; bumper: to its collision mesh). -->
<robot name="playback_mesh_rover">
  <material name="green"><color rgba="0.15 0.70 0.20 1"/></material>
  <material name="tyre"><color rgba="0.18 0.18 0.20 1"/></material>
  <material name="cyan"><color rgba="0.10 0.80 0.85 1"/></material>

  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="12.0"/>
      <inertia ixx="0.1044" ixy="0" ixz="0" iyy="0.2644" iyz="0" izz="0.34"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/chassis.stl"/></geometry>
      <material name="green"/></visual>
    <collision><geometry><box size="0.5 0.3 0.12"/></geometry></collision>
  </link>

  <link name="front_left_wheel">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.00420" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.00420"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><mesh filename="../meshes/wheel.obj" scale="0.1 0.1 0.06"/></geometry>
      <material name="tyre"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry></collision>
  </link>
  <joint name="front_left_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="front_left_wheel"/>
    <origin xyz="0.18 0.19 -0.04"/><axis xyz="0 1 0"/>
  </joint>
  <link name="front_right_wheel">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.00420" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.00420"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><mesh filename="../meshes/wheel.obj" scale="0.1 0.1 0.06"/></geometry>
      <material name="tyre"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry></collision>
  </link>
  <joint name="front_right_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="front_right_wheel"/>
    <origin xyz="0.18 -0.19 -0.04"/><axis xyz="0 1 0"/>
  </joint>
  <link name="rear_left_wheel">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.00420" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.00420"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><mesh filename="../meshes/wheel.obj" scale="0.1 0.1 0.06"/></geometry>
      <material name="tyre"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry></collision>
  </link>
  <joint name="rear_left_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="rear_left_wheel"/>
    <origin xyz="-0.18 0.19 -0.04"/><axis xyz="0 1 0"/>
  </joint>
  <link name="rear_right_wheel">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.00420" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.00420"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><mesh filename="../meshes/wheel.obj" scale="0.1 0.1 0.06"/></geometry>
      <material name="tyre"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry></collision>
  </link>
  <joint name="rear_right_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="rear_right_wheel"/>
    <origin xyz="-0.18 -0.19 -0.04"/><axis xyz="0 1 0"/>
  </joint>
  <link name="mast">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.8"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0.3"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/mast.dae"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><box size="0.06 0.14 0.3"/></geometry></collision>
  </link>
  <joint name="mast_joint" type="fixed">
    <parent link="base_link"/><child link="mast"/><origin xyz="0.15 0 0.06"/>
  </joint>

  <link name="antenna">
    <inertial><origin xyz="0 0 0.1"/><mass value="0.1"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.00001"/></inertial>
    <visual><origin xyz="0 0 0.1"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/antenna.stl"/></geometry>
      <material name="cyan"/></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.02" length="0.2"/></geometry></collision>
  </link>
  <joint name="antenna_joint" type="fixed">
    <parent link="base_link"/><child link="antenna"/><origin xyz="-0.2 0.1 0.06" rpy="0.2 0 0"/>
  </joint>

  <link name="bumper">
    <inertial><mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.005"/></inertial>
    <visual><geometry><mesh filename="package://playback_rover_description/meshes/bumper_detailed.dae"/></geometry></visual>
    <collision><origin xyz="0.01 0 0" rpy="0 0.25 0"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/bumper_collision.stl"/></geometry></collision>
  </link>
  <joint name="bumper_joint" type="fixed">
    <parent link="base_link"/><child link="bumper"/><origin xyz="0.28 0 -0.02"/>
  </joint>
</robot>
