<?xml version="1.0"?>
<!--
  Franka Emika Panda, 7 revolute joints, written for conav-drake from published facts only:
  - kinematics: Franka's published modified (Craig) DH table (a, d, alpha per joint, flange d = 0.107 m),
    "Robot and interface specifications", Franka Control Interface documentation; each joint origin below is
    RotX(alpha) TransX(a) TransZ(d) of its row, i.e. xyz = (a, -d sin(alpha), d cos(alpha)), rpy = (alpha, 0, 0);
  - joint position, velocity and torque limits: the same specification page;
  - link masses, centres of mass and inertias: the identified parameters of C. Gaze et al., "Dynamic
    Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
    Optimization", IEEE RA-L 4(4), 2019 (link 0: base housing estimate);
  - geometry: primitive capsules along each link's kinematic segment (radius from the datasheet's ~0.12 m link
    diameter), no meshes.
  The handle is a grip bar 0.10 m below the flange (along the flange z axis) where the patient holds.
  Actuators: one per joint (transmissions below); conav-drake locks the joints in the support pose.
-->
<robot name="panda" xmlns:drake="http://drake.mit.edu">
  <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="panda_dark"><color rgba="0.25 0.25 0.27 1"/></material>
  <material name="handle_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <link name="panda_link0">
    <inertial><origin xyz="-0.041018 -0.00014 0.049974"/><mass value="0.629769"/><inertia ixx="0.00315" ixy="0" ixz="0.00015" iyy="0.00388" iyz="0" izz="0.004285"/></inertial>
    <visual name="link0_visual"><origin xyz="0 0 0.11" rpy="0 0 0"/><geometry><drake:capsule radius="0.06" length="0.22"/></geometry><material name="panda_dark"/></visual>
    <collision name="link0_collision"><origin xyz="0 0 0.11" rpy="0 0 0"/><geometry><drake:capsule radius="0.06" length="0.22"/></geometry></collision>
  </link>
  <link name="panda_link1">
    <inertial><origin xyz="0.003875 0.002081 -0.04762"/><mass value="4.970684"/><inertia ixx="0.70337" ixy="-0.000139" ixz="0.006772" iyy="0.70661" iyz="0.019169" izz="0.009117"/></inertial>
    <visual name="link1_visual"><origin xyz="0 0 -0.095" rpy="0 3.14159265359 0"/><geometry><drake:capsule radius="0.06" length="0.19"/></geometry><material name="panda_white"/></visual>
    <collision name="link1_collision"><origin xyz="0 0 -0.095" rpy="0 3.14159265359 0"/><geometry><drake:capsule radius="0.06" length="0.19"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <parent link="panda_link0"/><child link="panda_link1"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87.0"/>
  </joint>
  <link name="panda_link2">
    <inertial><origin xyz="-0.003141 -0.02872 0.003495"/><mass value="0.646926"/><inertia ixx="0.007962" ixy="-0.003925" ixz="0.010254" iyy="0.02811" iyz="0.000704" izz="0.025995"/></inertial>
    <visual name="link2_visual"><origin xyz="0 -0.158 0" rpy="0 1.570796326795 -1.570796326795"/><geometry><drake:capsule radius="0.06" length="0.316"/></geometry><material name="panda_white"/></visual>
    <collision name="link2_collision"><origin xyz="0 -0.158 0" rpy="0 1.570796326795 -1.570796326795"/><geometry><drake:capsule radius="0.06" length="0.316"/></geometry></collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.570796326795 0 0"/>
    <parent link="panda_link1"/><child link="panda_link2"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87.0"/>
  </joint>
  <link name="panda_link3">
    <inertial><origin xyz="0.027518 0.039252 -0.066502"/><mass value="3.228604"/><inertia ixx="0.037242" ixy="-0.004761" ixz="-0.011396" iyy="0.036155" iyz="-0.012805" izz="0.01083"/></inertial>
    <visual name="link3_visual"><origin xyz="0.04125 0 0" rpy="0 1.570796326795 0"/><geometry><drake:capsule radius="0.06" length="0.0825"/></geometry><material name="panda_white"/></visual>
    <collision name="link3_collision"><origin xyz="0.04125 0 0" rpy="0 1.570796326795 0"/><geometry><drake:capsule radius="0.06" length="0.0825"/></geometry></collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.570796326795 0 0"/>
    <parent link="panda_link2"/><child link="panda_link3"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87.0"/>
  </joint>
  <link name="panda_link4">
    <inertial><origin xyz="-0.05317 0.104419 0.027454"/><mass value="3.587895"/><inertia ixx="0.025853" ixy="0.007796" ixz="-0.001332" iyy="0.019552" iyz="0.008641" izz="0.028323"/></inertial>
    <visual name="link4_visual"><origin xyz="-0.04125 0.192 0" rpy="0 1.570796326795 1.782423135561"/><geometry><drake:capsule radius="0.06" length="0.392762332715"/></geometry><material name="panda_white"/></visual>
    <collision name="link4_collision"><origin xyz="-0.04125 0.192 0" rpy="0 1.570796326795 1.782423135561"/><geometry><drake:capsule radius="0.06" length="0.392762332715"/></geometry></collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.570796326795 0 0"/>
    <parent link="panda_link3"/><child link="panda_link4"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87.0"/>
  </joint>
  <link name="panda_link5">
    <inertial><origin xyz="-0.011953 0.041065 -0.038437"/><mass value="1.225946"/><inertia ixx="0.035549" ixy="-0.002117" ixz="-0.004037" iyy="0.029474" iyz="0.000229" izz="0.008627"/></inertial>
    <visual name="link5_visual"><origin xyz="0 0 0"/><geometry><sphere radius="0.065"/></geometry><material name="panda_white"/></visual>
    <collision name="link5_collision"><origin xyz="0 0 0"/><geometry><sphere radius="0.065"/></geometry></collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796326795 0 0"/>
    <parent link="panda_link4"/><child link="panda_link5"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12.0"/>
  </joint>
  <link name="panda_link6">
    <inertial><origin xyz="0.060149 -0.014117 -0.010517"/><mass value="1.666555"/><inertia ixx="0.001964" ixy="0.000109" ixz="-0.001158" iyy="0.004354" iyz="0.000341" izz="0.005433"/></inertial>
    <visual name="link6_visual"><origin xyz="0.044 0 0" rpy="0 1.570796326795 0"/><geometry><drake:capsule radius="0.06" length="0.088"/></geometry><material name="panda_white"/></visual>
    <collision name="link6_collision"><origin xyz="0.044 0 0" rpy="0 1.570796326795 0"/><geometry><drake:capsule radius="0.06" length="0.088"/></geometry></collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.570796326795 0 0"/>
    <parent link="panda_link5"/><child link="panda_link6"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12.0"/>
  </joint>
  <link name="panda_link7">
    <inertial><origin xyz="0.010517 -0.004252 0.061597"/><mass value="0.735522"/><inertia ixx="0.012516" ixy="-0.000428" ixz="-0.001196" iyy="0.010027" iyz="-0.000741" izz="0.004815"/></inertial>
    <visual name="link7_visual"><origin xyz="0 0 0.0535" rpy="0 0 0"/><geometry><drake:capsule radius="0.06" length="0.107"/></geometry><material name="panda_dark"/></visual>
    <collision name="link7_collision"><origin xyz="0 0 0.0535" rpy="0 0 0"/><geometry><drake:capsule radius="0.06" length="0.107"/></geometry></collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.570796326795 0 0"/>
    <parent link="panda_link6"/><child link="panda_link7"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12.0"/>
  </joint>
  <link name="panda_link8"/>
  <joint name="panda_flange_joint" type="fixed">
    <origin xyz="0 0 0.107"/><parent link="panda_link7"/><child link="panda_link8"/>
  </joint>
  <!-- The grip bar the patient holds: a 0.25 m horizontal bar whose centre is the handle point. -->
  <link name="panda_handle">
    <inertial><mass value="0.3"/><inertia ixx="0.0016" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0001"/></inertial>
    <visual name="handle_bar_visual"><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.02" length="0.25"/></geometry><material name="handle_orange"/></visual>
    <collision name="handle_bar_collision"><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.02" length="0.25"/></geometry></collision>
    <visual name="handle_stem_visual"><origin xyz="0 0 -0.05"/><geometry><cylinder radius="0.015" length="0.1"/></geometry><material name="panda_dark"/></visual>
  </link>
  <joint name="panda_handle_joint" type="fixed">
    <origin xyz="0 0 0.1"/><parent link="panda_link8"/><child link="panda_handle"/>
  </joint>
  <transmission name="panda_transmission1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor1"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="panda_transmission2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor2"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="panda_transmission3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint3"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor3"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="panda_transmission4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint4"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor4"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="panda_transmission5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint5"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor5"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="panda_transmission6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint6"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor6"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="panda_transmission7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint7"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor7"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
