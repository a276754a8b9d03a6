<?xml version="1.0"?>
<!-- UR5 in the style of ROS-Industrial's ur_description: the expansion (prefix="",
     joint_limited=false) of ur_description/urdf/ur5.urdf.xacro from the ros-industrial/universal_robot
     repository (Kinetic-era version with shoulder_offset 0.13585 and elbow_offset -0.1197; pi = 3.14159265
     as in that file), with visuals, collisions, transmissions and Gazebo tags left out. Inertials are the
     file's cylinder_inertial macro: mass, centre of mass (inertial origin) and the diagonal inertia
     0.0833333 m (3 r^2 + l^2), 0.0833333 m (3 r^2 + l^2), 0.5 m r^2 (radius 0.6 on the wrists as in the
     original). Used by tests/test_chain_urdf.py and tests/test_chain_pinocchio.py. -->
<robot name="ur5">
  <link name="base_link">
    <inertial>
      <mass value="4.0"/>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <inertia ixx="0.00443333156" ixy="0.0" ixz="0.0" iyy="0.00443333156" iyz="0.0" izz="0.0072"/>
    </inertial>
  </link>
  <link name="shoulder_link">
    <inertial>
      <mass value="3.7"/>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <inertia ixx="0.010267495893" ixy="0.0" ixz="0.0" iyy="0.010267495893" iyz="0.0" izz="0.00666"/>
    </inertial>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <mass value="8.393"/>
      <origin xyz="0.0 0.0 0.28" rpy="0 0 0"/>
      <inertia ixx="0.22689067591" ixy="0.0" ixz="0.0" iyy="0.22689067591" iyz="0.0" izz="0.0151074"/>
    </inertial>
  </link>
  <link name="forearm_link">
    <inertial>
      <mass value="2.275"/>
      <origin xyz="0.0 0.0 0.25" rpy="0 0 0"/>
      <inertia ixx="0.049443313556" ixy="0.0" ixz="0.0" iyy="0.049443313556" iyz="0.0" izz="0.004095"/>
    </inertial>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <mass value="1.219"/>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <inertia ixx="0.111172755531" ixy="0.0" ixz="0.0" iyy="0.111172755531" iyz="0.0" izz="0.21942"/>
    </inertial>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <mass value="1.219"/>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <inertia ixx="0.111172755531" ixy="0.0" ixz="0.0" iyy="0.111172755531" iyz="0.0" izz="0.21942"/>
    </inertial>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <mass value="0.1879"/>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <inertia ixx="0.017136473145" ixy="0.0" ixz="0.0" iyy="0.017136473145" iyz="0.0" izz="0.033822"/>
    </inertial>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853" upper="6.2831853" effort="150.0" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.570796325 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2831853" upper="6.2831853" effort="150.0" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150.0" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.570796325 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2831853" upper="6.2831853" effort="28.0" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853" upper="6.2831853" effort="28.0" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2831853" upper="6.2831853" effort="28.0" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="ee_link"/>
    <origin xyz="0.0 0.0823 0.0" rpy="0.0 0.0 1.570796325"/>
  </joint>
  <link name="ee_link"/>
  <!-- ROS base_link to UR 'Base' coordinates -->
  <link name="base"/>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 -3.14159265"/>
    <parent link="base_link"/>
    <child link="base"/>
  </joint>
  <!-- Frame coincident with the all-zeros TCP on the UR controller -->
  <link name="tool0"/>
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <origin xyz="0 0.0823 0" rpy="-1.570796325 0 0"/>
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
  </joint>
</robot>
