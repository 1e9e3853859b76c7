<?xml version="1.0"?>
<!-- caster_bot.urdf with a dragging arm.  Two driven wheels (r = 0.1 m, b = 0.04 m, 1 kg) at x = +0.1 m, y = +-0.18 m and a caster sphere
     (r = 0.05 m) at x = -0.15 m on a fixed joint; chassis box 0.4 x 0.3 x 0.1 m, 10 kg, centre of
     mass at x = 0: behind the axle, so without the caster's contact the body tips back.  Frames:
     chassis origin at axle height, forward +x, z up; wheel and caster bottoms both at z = -0.1 m,
     so the body is level when all three touch. -->
<robot name="arm_bot">
  <link name="chassis">
    <inertial><origin xyz="0 0 0.02"/><mass value="10"/><inertia ixx="0.0833" iyy="0.1417" izz="0.2083" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.4 0.3 0.1"/></geometry></collision>
  </link>
  <joint name="caster_mount" type="fixed">
    <parent link="chassis"/><child link="caster"/><origin xyz="-0.15 0 -0.05"/>
  </joint>
  <link name="caster">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.0002" iyy="0.0002" izz="0.0002" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="left_wheel"/>
    <origin xyz="0.1 0.18 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="20"/>
  </joint>
  <link name="left_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0.0026333333333333334" iyy="0.005000000000000001" izz="0.0026333333333333334" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.04"/></geometry></collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="right_wheel"/>
    <origin xyz="0.1 -0.18 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="20"/>
  </joint>
  <link name="right_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0.0026333333333333334" iyy="0.005000000000000001" izz="0.0026333333333333334" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.04"/></geometry></collision>
  </link>
  <!-- a passive arm hanging from the chassis rear (pivot 0.1 m above the ground), its end a small
       box 0.12 m below the pivot: longer than the pivot height, so it rests on the ground trailing
       backwards and drags when the robot drives -->
  <joint name="arm_joint" type="revolute">
    <parent link="chassis"/><child link="arm"/>
    <origin xyz="-0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="1.2" effort="10" velocity="5"/>
  </joint>
  <link name="arm">
    <inertial><origin xyz="0 0 -0.12"/><mass value="0.5"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 -0.12"/><geometry><box size="0.05 0.1 0.02"/></geometry></collision>
  </link>
</robot>
