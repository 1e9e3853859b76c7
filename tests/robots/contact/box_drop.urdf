<?xml version="1.0"?>
<!-- A free box, 0.4 x 0.3 x 0.2 m, 10 kg (uniform: Ixx = m (b^2 + c^2)/12 ...), for the body-contact
     tests: dropped on flat rigid ground it rests at its half height 0.1 m. -->
<robot name="box_drop">
  <link name="box">
    <inertial><mass value="10"/>
      <inertia ixx="0.10833333333333334" iyy="0.16666666666666666" izz="0.20833333333333334" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.4 0.3 0.2"/></geometry></collision>
  </link>
  <!-- a tiny wheel out of reach of the ground: load_rover needs one wheel -->
  <joint name="dummy_wheel_joint" type="continuous">
    <parent link="box"/><child link="dummy_wheel"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="dummy_wheel">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.01" length="0.01"/></geometry></collision>
  </link>
</robot>
