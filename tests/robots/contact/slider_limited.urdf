<?xml version="1.0"?>
<!-- A 2 kg slider on a vertical prismatic joint, limited to [-0.2, 0.1] m -->
<robot name="slider_limited">
  <link name="world"/>
  <joint name="arm_joint" type="prismatic">
    <parent link="world"/><child link="arm"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.1" effort="100" velocity="10"/>
  </joint>
  <link name="arm">
    <!-- 2 kg point-like mass at 0.5 m from the axis: I = m L^2 + 1e-4 = 0.5001 kg m^2 -->
    <inertial><origin xyz="0 0 0"/><mass value="2"/>
      <inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <!-- a tiny wheel out of reach of the ground: load_rover needs one wheel -->
  <joint name="dummy_wheel_joint" type="continuous">
    <parent link="world"/><child link="dummy_wheel"/>
    <origin xyz="0 0 3" rpy="0 0 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="dummy_wheel">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.01" length="0.01"/></geometry></collision>
  </link>
</robot>
