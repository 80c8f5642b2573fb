<?xml version="1.0"?>
<!-- Planar 3R arm of the paper's Fig. 3: three revolute joints about z, unit link lengths,
     links along their local x axis, 1 kg each with the centre of mass at mid-length.
     The plane of motion is horizontal, so gravity does no work on the joints. -->
<robot name="planar3r">
  <material name="grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <link name="base"/>
  <link name="link_1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00125" ixy="0" ixz="0" iyy="0.0839583" iyz="0" izz="0.0839583"/>
    </inertial>
    <visual>
      <origin xyz="0.5000 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.5000 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" velocity="3.0" effort="100"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00125" ixy="0" ixz="0" iyy="0.0839583" iyz="0" izz="0.0839583"/>
    </inertial>
    <visual>
      <origin xyz="0.5000 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.5000 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" velocity="3.0" effort="100"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00125" ixy="0" ixz="0" iyy="0.0839583" iyz="0" izz="0.0839583"/>
    </inertial>
    <visual>
      <origin xyz="0.5000 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.5000 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" velocity="3.0" effort="100"/>
  </joint>
  <link name="tip"/>
  <joint name="tip_joint" type="fixed">
    <parent link="link_3"/>
    <child link="tip"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
</robot>
