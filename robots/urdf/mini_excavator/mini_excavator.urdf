<?xml version="1.0"?>
<!-- 1.5 t mini excavator of chapter 5 of the thesis: boom, arm, bucket (serial chain, eq. 5.4).
     Plane: thesis (x, y) = world (x, z); a counter-clockwise thesis angle is a rotation about
     world -y, so every joint axis is 0 -1 0 and q is exactly the q of eq. 5.1 (relative angles,
     q1 measured from the horizontal). Link frames: x along the link (joint i to joint i+1),
     z = the thesis's link y, y = minus the thesis's link z. At q = 0 every link lies along +x.
     Every number and its source: README.md beside this file. -->
<robot name="mini_excavator">
  <material name="yellow"><color rgba="0.95 0.7 0.05 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.2 1"/></material>
  <material name="steel"><color rgba="0.55 0.55 0.6 1"/></material>

  <link name="base">
    <!-- fixed root (upper structure and undercarriage): no inertial, visuals only -->
    <visual>
      <origin xyz="-0.55 0 -0.25" rpy="0 0 0"/>
      <geometry><box size="1.1 0.9 0.6"/></geometry>
      <material name="yellow"/>
    </visual>
    <visual>
      <origin xyz="-0.75 0 0.35" rpy="0 0 0"/>
      <geometry><box size="0.7 0.8 0.7"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="-0.45 0 -0.85" rpy="0 0 0"/>
      <geometry><box size="1.6 1.0 0.35"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <joint name="boom" type="revolute">
    <parent link="base"/>
    <child link="boom"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.0471975511965976" upper="1.2217304763960306" effort="11000" velocity="1.5"/>
  </joint>

  <link name="boom">
    <inertial>
      <origin xyz="0.848173 -0.002615 0.213106" rpy="0 0 0"/>
      <mass value="36.863"/>
      <!-- iyy = J_z1 = 7306759.708 kg mm^2 (Table 5-1); ixx, izz assumed (README) -->
      <inertia ixx="0.7306759708" ixy="0" ixz="0" iyy="7.306759708" iyz="0" izz="7.306759708"/>
    </inertial>
    <visual>
      <origin xyz="0.425 0 0.15" rpy="0 -0.3393 0"/>
      <geometry><box size="0.90 0.14 0.16"/></geometry>
      <material name="yellow"/>
    </visual>
    <visual>
      <origin xyz="1.271 0 0.15" rpy="0 0.3416 0"/>
      <geometry><box size="0.894 0.14 0.16"/></geometry>
      <material name="yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder length="0.2" radius="0.05"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0.846 0 0.1" rpy="0 0 0"/>
      <geometry><box size="1.692 0.14 0.3"/></geometry>
    </collision>
  </link>

  <joint name="arm" type="revolute">
    <parent link="boom"/>
    <child link="arm"/>
    <origin xyz="1.692 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.792526803190927" upper="-0.2617993877991494" effort="12000" velocity="1.5"/>
  </joint>

  <link name="arm">
    <inertial>
      <origin xyz="0.336525 0 0.065798" rpy="0 0 0"/>
      <mass value="13.138"/>
      <!-- iyy = J_z2 = 1178748.843 kg mm^2 (Table 5-1); ixx, izz assumed (README) -->
      <inertia ixx="0.1178748843" ixy="0" ixz="0" iyy="1.178748843" iyz="0" izz="1.178748843"/>
    </inertial>
    <visual>
      <origin xyz="0.4255 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.851 0.12 0.12"/></geometry>
      <material name="yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder length="0.18" radius="0.045"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0.4255 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.851 0.12 0.12"/></geometry>
    </collision>
  </link>

  <joint name="bucket" type="revolute">
    <parent link="arm"/>
    <child link="bucket"/>
    <origin xyz="0.851 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="1.9198621771937625" upper="4.537856055185257" effort="5600" velocity="1.5"/>
  </joint>

  <link name="bucket">
    <inertial>
      <origin xyz="0.210471 -0.000082 0.154244" rpy="0 0 0"/>
      <mass value="9.008"/>
      <!-- iyy = J_z3 = 348927.380 kg mm^2 (Table 5-1); ixx, izz assumed (README) -->
      <inertia ixx="0.034892738" ixy="0" ixz="0" iyy="0.34892738" iyz="0" izz="0.34892738"/>
    </inertial>
    <!-- bucket: cutting plate along the pin-to-tip line, back plate and two side plates on the
         +z side (where Table 5-1 puts the centre of mass) -->
    <visual>
      <origin xyz="0.29 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.58 0.45 0.02"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0.12 0 0.18" rpy="0 -1.2 0"/>
      <geometry><box size="0.38 0.45 0.02"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0.22 0.22 0.12" rpy="0 0 0"/>
      <geometry><box size="0.44 0.02 0.24"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0.22 -0.22 0.12" rpy="0 0 0"/>
      <geometry><box size="0.44 0.02 0.24"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0.29 0 0.12" rpy="0 0 0"/>
      <geometry><box size="0.58 0.45 0.26"/></geometry>
    </collision>
  </link>

  <joint name="bucket_tip_joint" type="fixed">
    <parent link="bucket"/>
    <child link="bucket_tip"/>
    <origin xyz="0.58 0 0" rpy="0 0 0"/>
  </joint>

  <link name="bucket_tip">
    <!-- frame only (massless): the task point r = [x, y, phi] of eq. 5.1 -->
  </link>
</robot>
