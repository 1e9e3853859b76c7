<?xml version="1.0"?>
<!-- A low four-wheel skid-steer rover for the high-centring scenario: wheels r = 0.1 m, b = 0.05 m,
     1.5 kg at x = +-0.25 m, y = +-0.2 m; chassis 20 kg, its belly a box 0.7 x 0.3 x 0.08 m centred
     at the axle height, so the ground clearance is 0.1 - 0.04 = 0.06 m: a ridge taller than that
     between the axles lifts it off its wheels.  Forward +x, z up. -->
<robot name="low_rover">
  <link name="chassis">
    <inertial><origin xyz="0 0 0"/><mass value="20"/><inertia ixx="0.161" iyy="0.827" izz="0.967" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.7 0.3 0.08"/></geometry></collision>
  </link>
  <joint name="left_front_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="left_front_wheel"/>
    <origin xyz="0.25 0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="20"/>
  </joint>
  <link name="left_front_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/><inertia ixx="0.004062500000000001" iyy="0.0075000000000000015" izz="0.004062500000000001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision>
  </link>
  <joint name="right_front_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="right_front_wheel"/>
    <origin xyz="0.25 -0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="20"/>
  </joint>
  <link name="right_front_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/><inertia ixx="0.004062500000000001" iyy="0.0075000000000000015" izz="0.004062500000000001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision>
  </link>
  <joint name="left_rear_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="left_rear_wheel"/>
    <origin xyz="-0.25 0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="20"/>
  </joint>
  <link name="left_rear_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/><inertia ixx="0.004062500000000001" iyy="0.0075000000000000015" izz="0.004062500000000001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision>
  </link>
  <joint name="right_rear_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="right_rear_wheel"/>
    <origin xyz="-0.25 -0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="20"/>
  </joint>
  <link name="right_rear_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="1.5"/><inertia ixx="0.004062500000000001" iyy="0.0075000000000000015" izz="0.004062500000000001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision>
  </link>
</robot>
