<?xml version="1.0"?>
<!-- The 3-DOF planar arm of Fig. 1 (Yilmaz et al., IEEE TIE 2021) with the reference
     parameters of safl: link lengths 0.35, 0.30, 0.25 m; masses 1.0, 0.8, 0.5 kg (uniform
     rods); viscous friction 0.2, 0.2, 0.1 N m s/rad; geared motors with rotor inertia
     1e-6 kg m^2 and gear ratio 100 (reflected inertia 0.01 kg m^2 per joint).
     The arm moves in the world x-z plane: task coordinates are (x, z) = (horizontal,
     vertical up); Drake's default gravity (-z) is the paper's -y.
     Joint position limits are nominal (a continuous plant does not enforce them); the
     effort and velocity entries are deliberately loose: actuator limits (Table I:
     78.2e-3 N m x 100 = 7.82 N m nominal) are modelled by safl systems, not the plant.
      -->
<robot name="planar_3dof" xmlns:drake="http://drake.mit.edu">
  <link name="world"/>
  <link name="link1">
    <!-- uniform rod of length 0.35 m and mass 1.0 kg along +x; inertia about its centre of mass -->
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.01020833333" iyz="0" izz="0.01020833333"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.01" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="world"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <!-- about -y: positive q turns +x towards +z (counter-clockwise in the x-z plane) -->
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="1000" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <transmission name="transmission1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor1">
      <drake:rotor_inertia value="1e-06"/>
      <drake:gear_ratio value="100"/>
    </actuator>
  </transmission>
  <link name="link2">
    <!-- uniform rod of length 0.3 m and mass 0.8 kg along +x; inertia about its centre of mass -->
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.01" length="0.3"/></geometry>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <!-- about -y: positive q turns +x towards +z (counter-clockwise in the x-z plane) -->
    <axis xyz="0 -1 0"/>
    <limit lower="-2.618" upper="2.618" effort="1000" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <transmission name="transmission2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor2">
      <drake:rotor_inertia value="1e-06"/>
      <drake:gear_ratio value="100"/>
    </actuator>
  </transmission>
  <link name="link3">
    <!-- uniform rod of length 0.25 m and mass 0.5 kg along +x; inertia about its centre of mass -->
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.002604166667" iyz="0" izz="0.002604166667"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.01" length="0.25"/></geometry>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <!-- about -y: positive q turns +x towards +z (counter-clockwise in the x-z plane) -->
    <axis xyz="0 -1 0"/>
    <limit lower="-2.618" upper="2.618" effort="1000" velocity="100"/>
    <dynamics damping="0.1"/>
  </joint>
  <transmission name="transmission3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor3">
      <drake:rotor_inertia value="1e-06"/>
      <drake:gear_ratio value="100"/>
    </actuator>
  </transmission>
  <link name="end_effector"/>
  <joint name="end_effector_weld" type="fixed">
    <parent link="link3"/>
    <child link="end_effector"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
</robot>
