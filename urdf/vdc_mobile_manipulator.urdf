<?xml version="1.0"?>
<!--
  The mobile manipulator of Brahmi et al. (ICINCO 2016): a 3-DOF revolute arm (MX-64 servos) on a
  two-wheel differential-drive platform with a passive caster. How the numbers were chosen:
  docs/robot_model.md. SI units throughout.

  Frames: base_link origin = mid-point of the driving-wheel axle (0.05 m above the ground),
  x forward, y to the left wheel, z up. Wheel joint frames have z along +y of base_link,
  so a positive wheel rate rolls the robot forward.
-->
<robot name="vdc_mobile_manipulator">

  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
  <material name="orange"><color rgba="0.95 0.5 0.1 1"/></material>

  <!-- Platform: aluminium chassis, 12 V battery, ATmega32 board, XBee, motors (3.0 kg). -->
  <link name="base_link">
    <inertial>
      <origin xyz="-0.06 0 0.03" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0136" ixy="0" ixz="0" iyy="0.0325" iyz="0" izz="0.0389"/>
    </inertial>
    <visual>
      <origin xyz="-0.07 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.34 0.20 0.12"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.07 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.34 0.20 0.12"/></geometry>
    </collision>
  </link>

  <!-- Driving wheels: 0.05 m radius, 0.03 m wide, 0.15 kg (hub + tyre). -->
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.05e-4" ixy="0" ixz="0" iyy="1.05e-4" iyz="0" izz="1.875e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.125 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="1.5" velocity="21.0"/>
    <dynamics damping="0.01" friction="0.02"/>
  </joint>

  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.05e-4" ixy="0" ixz="0" iyy="1.05e-4" iyz="0" izz="1.875e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.125 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="1.5" velocity="21.0"/>
    <dynamics damping="0.01" friction="0.02"/>
  </joint>

  <!-- Passive ball caster at the rear, lumped into the platform by the controller's model. -->
  <link name="caster_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.25e-5" ixy="0" ixz="0" iyy="1.25e-5" iyz="0" izz="1.25e-5"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
  <joint name="caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_link"/>
    <origin xyz="-0.20 0 -0.025" rpy="0 0 0"/>
  </joint>

  <!-- Arm link 1: turret carrying the joint-2 MX-64 and its bracket. -->
  <link name="arm_link_1">
    <inertial>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="4.6e-4" ixy="0" ixz="0" iyy="4.6e-4" iyz="0" izz="1.04e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.14"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.14"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="6.0" velocity="6.6"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>

  <!-- Arm link 2: upper arm, 0.15 m, carrying the joint-3 MX-64 near its tip. -->
  <link name="arm_link_2">
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="0.22"/>
      <inertia ixx="4.6e-4" ixy="0" ixz="0" iyy="4.6e-4" iyz="0" izz="9.0e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.04 0.05 0.15"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.04 0.05 0.15"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 0.14" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" effort="6.0" velocity="6.6"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>

  <!-- Arm link 3: forearm and tool, 0.15 m to the tool point. -->
  <link name="arm_link_3">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="2.4e-4" ixy="0" ixz="0" iyy="2.4e-4" iyz="0" izz="3.0e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.03 0.04 0.15"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.03 0.04 0.15"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_3" type="revolute">
    <parent link="arm_link_2"/>
    <child link="arm_link_3"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="2.4" effort="6.0" velocity="6.6"/>
    <dynamics damping="0.05" friction="0.03"/>
  </joint>

  <!-- Tool point (massless frame). -->
  <link name="ee_link"/>
  <joint name="ee_joint" type="fixed">
    <parent link="arm_link_3"/>
    <child link="ee_link"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>

</robot>
