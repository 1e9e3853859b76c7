<?xml version="1.0"?>
<!-- A solid cylinder, r = 0.1 m, length 0.3 m, 2 kg, its axis along the link's y (collision rpy
     rotates the URDF cylinder's z axis onto y): I about the axis = 1/2 m r^2 = 0.01 kg m^2; rolls
     down a slope at a = 2/3 g sin(theta) when mu >= 1/3 tan(theta). -->
<robot name="roller">
  <link name="roller">
    <inertial><mass value="2.0"/><inertia ixx="0.02" iyy="0.010000000000000002" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.3"/></geometry></collision>
  </link>
  <!-- a tiny wheel out of reach of the ground: load_rover needs one wheel -->
  <joint name="dummy_wheel_joint" type="continuous">
    <parent link="roller"/><child link="dummy_wheel"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="dummy_wheel">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.01" length="0.01"/></geometry></collision>
  </link>
</robot>
