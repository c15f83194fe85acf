<?xml version="1.0"?>
<!-- Reduced HyQ leg of chapters 3-4 of the thesis: hip fixed, two revolute joints (HFE, KFE)
     moving in the world x-z plane (thesis plane: x forward, y up = world z).
     Every number and its source: README.md beside this file. Link frames are world-aligned at
     q = 0 (leg straight down along -z); both joint axes are world +y, the HyQ hind-leg sense
     (positive knee). The planar inertia is iyy (about the COM). -->
<robot name="hyq_leg">
  <link name="hip">
    <!-- fixed root: no inertial. Visual: HyQ right-hind hip assembly, resolved from the
         installed example-robot-data package. -->
    <visual>
      <origin xyz="0 0 0.08" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hyq_description/meshes/leg/hipassembly.dae" scale="1 1 1"/>
      </geometry>
    </visual>
  </link>

  <joint name="hfe" type="revolute">
    <parent link="hip"/>
    <child link="upper_leg"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2217304763960306" upper="0.8726646259971648" effort="150" velocity="12"/>
  </joint>

  <link name="upper_leg">
    <inertial>
      <origin xyz="0 0 -0.164" rpy="0 0 0"/>
      <mass value="1.77"/>
      <!-- iyy = 0.0704 - 1.77 * 0.164^2 (about the COM); ixx, izz assumed (README) -->
      <inertia ixx="0.022048" ixy="0" ixz="0" iyy="0.02279408" iyz="0" izz="0.002984"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 1.5707963267948966 0"/>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hyq_description/meshes/leg/upperleg.dae" scale="1 1 1"/>
      </geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <geometry>
        <cylinder length="0.35" radius="0.03"/>
      </geometry>
    </collision>
  </link>

  <joint name="kfe" type="revolute">
    <parent link="upper_leg"/>
    <child link="lower_leg"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.3490658503988659" upper="2.443460952792061" effort="150" velocity="12"/>
  </joint>

  <link name="lower_leg">
    <inertial>
      <origin xyz="0 0 -0.122" rpy="0 0 0"/>
      <mass value="1.48"/>
      <!-- iyy = 0.0486 - 1.48 * 0.122^2 (about the COM); ixx, izz assumed (README) -->
      <inertia ixx="0.027067" ixy="0" ixz="0" iyy="0.02657168" iyz="0" izz="0.001013"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 1.5707963267948966 0"/>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hyq_description/meshes/leg/lowerleg.dae" scale="1 1 1"/>
      </geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <geometry>
        <cylinder length="0.35" radius="0.02"/>
      </geometry>
    </collision>
  </link>

  <joint name="foot_joint" type="fixed">
    <parent link="lower_leg"/>
    <child link="foot"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
  </joint>

  <link name="foot">
    <!-- frame only (massless): the task point of chapters 3-4 -->
    <visual>
      <geometry>
        <sphere radius="0.02175"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <sphere radius="0.02175"/>
      </geometry>
    </collision>
  </link>
</robot>
