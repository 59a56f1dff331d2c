<?xml version="1.0"?>
<!--
  A walking patient for conav-drake: a 75 kg, 1.76 m adult (anthropometric proportions after D. A. Winter,
  "Biomechanics and Motor Control of Human Movement", 4th ed., 2009, Table 4.1: hip height ~0.53 of stature,
  Winter's whole leg is 0.161 of body mass, 12 kg; each leg here is 7.5 kg, 10 %, with the rest in the pelvis). Planar motion (x, y prismatic + yaw revolute, so each can be actuated) and
  two legs on revolute hip-pitch joints that follow a walking gait; the rear lidar's scan plane (0.26 m)
  cuts each leg at calf height as a 0.06 m radius circle. The hands hold the robot's handle: the
  `patient_hands` frame sits 0.35 m ahead of the pelvis at 0.90 m (elbows bent); the arms are visual only,
  so the hands never collide with the handle they hold.
  Frame `patient_pelvis` has its origin on the floor under the body axis, x forward (like the robot's {R}).
-->
<robot name="patient" xmlns:drake="http://drake.mit.edu">
  <material name="gown_blue"><color rgba="0.55 0.7 0.85 1"/></material>
  <material name="skin"><color rgba="0.87 0.72 0.6 1"/></material>
  <material name="trousers"><color rgba="0.2 0.25 0.4 1"/></material>

  <link name="patient_x_link"/>
  <link name="patient_y_link"/>
  <joint name="patient_x" type="prismatic">
    <parent link="world"/><child link="patient_x_link"/><axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" velocity="2.0" effort="1000"/>
  </joint>
  <joint name="patient_y" type="prismatic">
    <parent link="patient_x_link"/><child link="patient_y_link"/><axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" velocity="2.0" effort="1000"/>
  </joint>
  <joint name="patient_yaw" type="continuous">
    <parent link="patient_y_link"/><child link="patient_pelvis"/><axis xyz="0 0 1"/>
    <limit velocity="3.0" effort="300"/>
  </joint>

  <!-- Torso, head and arms: 60 kg, inertia of a 0.17 m x 0.8 m cylinder about its centre. -->
  <link name="patient_pelvis">
    <inertial>
      <origin xyz="0 0 1.25"/>
      <mass value="60.0"/>
      <inertia ixx="3.633" ixy="0" ixz="0" iyy="3.633" iyz="0" izz="0.867"/>
    </inertial>
    <visual name="torso_visual"><origin xyz="0 0 1.25"/><geometry><drake:capsule radius="0.17" length="0.5"/></geometry><material name="gown_blue"/></visual>
    <collision name="torso_collision"><origin xyz="0 0 1.25"/><geometry><drake:capsule radius="0.17" length="0.5"/></geometry></collision>
    <visual name="head_visual"><origin xyz="0 0 1.65"/><geometry><sphere radius="0.11"/></geometry><material name="skin"/></visual>
    <collision name="head_collision"><origin xyz="0 0 1.65"/><geometry><sphere radius="0.11"/></geometry></collision>
    <visual name="left_arm_visual"><origin xyz="0.175 0.14 1.15" rpy="0 2.504522 -0.330297"/><geometry><drake:capsule radius="0.04" length="0.622"/></geometry><material name="gown_blue"/></visual>
    <visual name="right_arm_visual"><origin xyz="0.175 -0.14 1.15" rpy="0 2.504522 0.330297"/><geometry><drake:capsule radius="0.04" length="0.622"/></geometry><material name="gown_blue"/></visual>
  </link>

  <link name="patient_hands">
    <visual name="hands_visual"><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
  </link>
  <joint name="patient_hands_joint" type="fixed">
    <origin xyz="0.35 0 0.90"/><parent link="patient_pelvis"/><child link="patient_hands"/>
  </joint>

  <!-- Legs: 7.5 kg each, hip at 0.90 m, 0.10 m either side of the body axis; pitch swings the leg. -->
  <link name="patient_left_leg">
    <inertial><origin xyz="0 0 -0.45"/><mass value="7.5"/><inertia ixx="0.513" ixy="0" ixz="0" iyy="0.513" iyz="0" izz="0.0135"/></inertial>
    <visual name="left_leg_visual"><origin xyz="0 0 -0.45"/><geometry><drake:capsule radius="0.06" length="0.78"/></geometry><material name="trousers"/></visual>
    <collision name="left_leg_collision"><origin xyz="0 0 -0.45"/><geometry><drake:capsule radius="0.06" length="0.78"/></geometry></collision>
  </link>
  <joint name="patient_left_hip" type="revolute">
    <origin xyz="0 0.10 0.90"/><parent link="patient_pelvis"/><child link="patient_left_leg"/><axis xyz="0 1 0"/>
    <limit lower="-0.7" upper="0.7" velocity="6.0" effort="300"/>
  </joint>
  <link name="patient_right_leg">
    <inertial><origin xyz="0 0 -0.45"/><mass value="7.5"/><inertia ixx="0.513" ixy="0" ixz="0" iyy="0.513" iyz="0" izz="0.0135"/></inertial>
    <visual name="right_leg_visual"><origin xyz="0 0 -0.45"/><geometry><drake:capsule radius="0.06" length="0.78"/></geometry><material name="trousers"/></visual>
    <collision name="right_leg_collision"><origin xyz="0 0 -0.45"/><geometry><drake:capsule radius="0.06" length="0.78"/></geometry></collision>
  </link>
  <joint name="patient_right_hip" type="revolute">
    <origin xyz="0 -0.10 0.90"/><parent link="patient_pelvis"/><child link="patient_right_leg"/><axis xyz="0 1 0"/>
    <limit lower="-0.7" upper="0.7" velocity="6.0" effort="300"/>
  </joint>

  <!-- The body does not collide with itself (legs cross the sagittal plane while walking). -->
  <drake:collision_filter_group name="patient_body">
    <drake:member link="patient_pelvis"/>
    <drake:member link="patient_left_leg"/>
    <drake:member link="patient_right_leg"/>
    <drake:ignored_collision_filter_group name="patient_body"/>
  </drake:collision_filter_group>

  <transmission name="patient_x_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="patient_x"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="patient_x_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="patient_y_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="patient_y"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="patient_y_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="patient_yaw_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="patient_yaw"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="patient_yaw_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="patient_left_hip_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="patient_left_hip"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="patient_left_hip_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="patient_right_hip_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="patient_right_hip"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="patient_right_hip_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
