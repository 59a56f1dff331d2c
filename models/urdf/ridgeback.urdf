<?xml version="1.0"?>
<!--
  Clearpath Ridgeback omnidirectional base, written for conav-drake from published facts only:
  - Clearpath "Ridgeback" datasheet: footprint 960 x 793 mm, height 296 mm, mass 135 kg, 1.1 m/s,
    mecanum wheels, Hokuyo UST-10LX lidars at the front and rear bumpers;
  - the seed paper (Kodur & Kyrarini 2023, Fig. 1): a Franka Panda on the top plate, rear lidar facing
    the patient.
  Planar motion is three joints in series (x prismatic, y prismatic, yaw revolute), each with an actuator,
  because Drake's PlanarJoint cannot be actuated; conav-drake drives them with implicit PD velocity gains.
  The chassis is a central block plus a full-footprint top plate and two low bumpers, leaving a slot at
  the lidar height (0.26 m) so both scanners see out, as on the real robot.
-->
<robot name="ridgeback" xmlns:drake="http://drake.mit.edu">
  <material name="ridgeback_grey"><color rgba="0.3 0.3 0.32 1"/></material>
  <material name="ridgeback_yellow"><color rgba="0.95 0.75 0.1 1"/></material>
  <material name="wheel_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="lidar_blue"><color rgba="0.1 0.3 0.8 1"/></material>

  <link name="base_x_link"/>
  <link name="base_y_link"/>
  <joint name="base_x" type="prismatic">
    <parent link="world"/><child link="base_x_link"/><axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" velocity="1.1" effort="1000"/>
  </joint>
  <joint name="base_y" type="prismatic">
    <parent link="base_x_link"/><child link="base_y_link"/><axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" velocity="1.1" effort="1000"/>
  </joint>
  <joint name="base_yaw" type="continuous">
    <parent link="base_y_link"/><child link="base_link"/><axis xyz="0 0 1"/>
    <limit velocity="2.0" effort="300"/>
  </joint>

  <!-- {R}: footprint centre on the floor, x forward. Inertia of a uniform 0.96 x 0.793 x 0.266 m box. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.163"/>
      <mass value="135.0"/>
      <inertia ixx="7.871" ixy="0" ixz="0" iyy="11.164" iyz="0" izz="17.442"/>
    </inertial>
    <visual name="chassis_visual"><origin xyz="0 0 0.148"/><geometry><box size="0.70 0.793 0.236"/></geometry><material name="ridgeback_grey"/></visual>
    <collision name="chassis_collision"><origin xyz="0 0 0.148"/><geometry><box size="0.70 0.793 0.236"/></geometry></collision>
    <visual name="top_plate_visual"><origin xyz="0 0 0.281"/><geometry><box size="0.96 0.793 0.03"/></geometry><material name="ridgeback_yellow"/></visual>
    <collision name="top_plate_collision"><origin xyz="0 0 0.281"/><geometry><box size="0.96 0.793 0.03"/></geometry></collision>
    <visual name="front_bumper_visual"><origin xyz="0.415 0 0.115"/><geometry><box size="0.13 0.793 0.17"/></geometry><material name="ridgeback_grey"/></visual>
    <collision name="front_bumper_collision"><origin xyz="0.415 0 0.115"/><geometry><box size="0.13 0.793 0.17"/></geometry></collision>
    <visual name="rear_bumper_visual"><origin xyz="-0.415 0 0.115"/><geometry><box size="0.13 0.793 0.17"/></geometry><material name="ridgeback_grey"/></visual>
    <collision name="rear_bumper_collision"><origin xyz="-0.415 0 0.115"/><geometry><box size="0.13 0.793 0.17"/></geometry></collision>
    <!-- Mecanum wheels (visual only; the planar joints carry the motion). -->
    <visual name="wheel_front_left_visual"><origin xyz="0.319 0.2755 0.0759" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0759" length="0.08"/></geometry><material name="wheel_black"/></visual>
    <visual name="wheel_front_right_visual"><origin xyz="0.319 -0.2755 0.0759" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0759" length="0.08"/></geometry><material name="wheel_black"/></visual>
    <visual name="wheel_rear_left_visual"><origin xyz="-0.319 0.2755 0.0759" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0759" length="0.08"/></geometry><material name="wheel_black"/></visual>
    <visual name="wheel_rear_right_visual"><origin xyz="-0.319 -0.2755 0.0759" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0759" length="0.08"/></geometry><material name="wheel_black"/></visual>
  </link>

  <!-- Hokuyo UST-10LX scanners in the bumper slots; x of each frame is the centre beam. Frames only:
       a housing around the optical centre would blind a depth camera placed there for cross-checks. -->
  <link name="front_laser"/>
  <joint name="front_laser_mount" type="fixed">
    <origin xyz="0.393 0 0.26" rpy="0 0 0"/><parent link="base_link"/><child link="front_laser"/>
  </joint>
  <link name="rear_laser"/>
  <joint name="rear_laser_mount" type="fixed">
    <origin xyz="-0.393 0 0.26" rpy="0 0 3.141592653589793"/><parent link="base_link"/><child link="rear_laser"/>
  </joint>

  <!-- Where the Panda's link0 is welded: top plate, towards the rear, facing backwards. -->
  <link name="arm_mount"/>
  <joint name="arm_mount_joint" type="fixed">
    <origin xyz="-0.20 0 0.296" rpy="0 0 3.141592653589793"/><parent link="base_link"/><child link="arm_mount"/>
  </joint>

  <transmission name="base_x_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="base_x"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="base_x_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="base_y_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="base_y"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="base_y_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="base_yaw_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="base_yaw"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="base_yaw_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
