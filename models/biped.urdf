<?xml version="1.0"?>
<!-- phasewalk 9-DoF biped (paper Section 7). Numbers and their sources: models/README.md.
     The 6-DoF floating base is not in this file: phasewalk.model.load_biped adds it as a
     composite root joint (PX, PY, PZ, RZ, RY, RX). The trunk origin is the hip midpoint. -->
<robot name="phasewalk_biped">
  <link name="trunk">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="20.0"/>
      <inertia ixx="0.166667" ixy="0" ixz="0" iyy="0.0833333" iyz="0" izz="0.216667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.2 0.3 0.1"/></geometry>
    </visual>
  </link>

  <!-- left leg: hip roll (x), hip pitch (y), knee pitch (y); ankle point at the shank end -->
  <joint name="left_hip_roll" type="revolute">
    <parent link="trunk"/>
    <child link="left_hip"/>
    <origin xyz="0 0.1 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.6" upper="0.6" effort="150" velocity="12"/>
  </joint>
  <link name="left_hip"/>
  <joint name="left_hip_pitch" type="revolute">
    <parent link="left_hip"/>
    <child link="left_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.2" effort="250" velocity="12"/>
  </joint>
  <link name="left_thigh">
    <inertial>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.0541667" ixy="0" ixz="0" iyy="0.0541667" iyz="0" izz="0.00625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="left_knee" type="revolute">
    <parent link="left_thigh"/>
    <child link="left_shank"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.4" effort="250" velocity="14"/>
  </joint>
  <link name="left_shank">
    <inertial>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0424333" ixy="0" ixz="0" iyy="0.0424333" iyz="0" izz="0.0032"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="left_ankle_fixed" type="fixed">
    <parent link="left_shank"/>
    <child link="left_ankle"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
  </joint>
  <!-- the foot: 0.3 kg, a 0.2 x 0.12 x 0.01 m box sole whose bottom face holds the ankle
       point (so the ankle height above the ground is 0 in stance). Pinocchio merges it into
       the shank (no ankle joint); phasewalk's MuJoCo engine gives it ankle hinges. -->
  <link name="left_ankle">
    <inertial>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0003625" ixy="0" ixz="0" iyy="0.0010025" iyz="0" izz="0.00136"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.2 0.12 0.01"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.2 0.12 0.01"/></geometry>
    </collision>
  </link>

  <!-- right leg: hip roll (x), hip pitch (y), knee pitch (y); ankle point at the shank end -->
  <joint name="right_hip_roll" type="revolute">
    <parent link="trunk"/>
    <child link="right_hip"/>
    <origin xyz="0 -0.1 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.6" upper="0.6" effort="150" velocity="12"/>
  </joint>
  <link name="right_hip"/>
  <joint name="right_hip_pitch" type="revolute">
    <parent link="right_hip"/>
    <child link="right_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.2" effort="250" velocity="12"/>
  </joint>
  <link name="right_thigh">
    <inertial>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.0541667" ixy="0" ixz="0" iyy="0.0541667" iyz="0" izz="0.00625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="right_knee" type="revolute">
    <parent link="right_thigh"/>
    <child link="right_shank"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.4" effort="250" velocity="14"/>
  </joint>
  <link name="right_shank">
    <inertial>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0424333" ixy="0" ixz="0" iyy="0.0424333" iyz="0" izz="0.0032"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="right_ankle_fixed" type="fixed">
    <parent link="right_shank"/>
    <child link="right_ankle"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
  </joint>
  <!-- the foot: 0.3 kg, a 0.2 x 0.12 x 0.01 m box sole whose bottom face holds the ankle
       point (so the ankle height above the ground is 0 in stance). Pinocchio merges it into
       the shank (no ankle joint); phasewalk's MuJoCo engine gives it ankle hinges. -->
  <link name="right_ankle">
    <inertial>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0003625" ixy="0" ixz="0" iyy="0.0010025" iyz="0" izz="0.00136"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.2 0.12 0.01"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.2 0.12 0.01"/></geometry>
    </collision>
  </link>
</robot>
