<?xml version="1.0"?>
<!-- KUKA LWR IV. Kinematics: standard Denavit-Hartenberg parameters of the real arm
     (all a_i = 0; d = 0.310, 0, 0.400, 0, 0.390, 0, 0.078 m; alpha = +-pi/2 alternating).
     Link i is the body moved by joint i; its frame sits on joint i's axis (z).
     Inertial parameters and collision shapes are APPROXIMATIONS: no exact public set exists.
     Masses sum to about 16 kg; each link is a solid cylinder for its inertia; collision
     geometry is cylinders of 0.045-0.07 m radius; the spherical housings of joints 2, 4
     and 6 belong to the links they move (2, 4, 6), as on the real arm. -->
<robot name="lwr4">
  <material name="lwr_orange"><color rgba="1.0 0.45 0.0 1"/></material>
  <material name="lwr_grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <link name="lwr_link_0">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00446667" ixy="0" ixz="0" iyy="0.00446667" iyz="0" izz="0.0049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0550" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1100"/></geometry>
      <material name="lwr_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0550" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1100"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_1">
    <inertial>
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.0123075" ixy="0" ixz="0" iyy="0.0123075" iyz="0" izz="0.006615"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1900" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1600"/></geometry>
      <material name="lwr_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1900" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1600"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_1" type="revolute">
    <parent link="lwr_link_0"/>
    <child link="lwr_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="1.9198621772" effort="176"/>
  </joint>
  <link name="lwr_link_2">
    <inertial>
      <origin xyz="0 0.1 0" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.0158119" ixy="0" ixz="0" iyy="0.00570375" iyz="0" izz="0.0158119"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0.1200 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2400"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.1200 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2400"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_2" type="revolute">
    <parent link="lwr_link_1"/>
    <child link="lwr_link_2"/>
    <origin xyz="0 0 0.31" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="1.9198621772" effort="176"/>
  </joint>
  <link name="lwr_link_3">
    <inertial>
      <origin xyz="0 0 0.32" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.00797396" ixy="0" ixz="0" iyy="0.00797396" iyz="0" izz="0.00528125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.3000" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1200"/></geometry>
      <material name="lwr_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.3000" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1200"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_3" type="revolute">
    <parent link="lwr_link_2"/>
    <child link="lwr_link_3"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="2.2340214426" effort="100"/>
  </joint>
  <link name="lwr_link_4">
    <inertial>
      <origin xyz="0 0.1 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0146406" ixy="0" ixz="0" iyy="0.00528125" iyz="0" izz="0.0146406"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0.1200 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2400"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.1200 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2400"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_4" type="revolute">
    <parent link="lwr_link_3"/>
    <child link="lwr_link_4"/>
    <origin xyz="0 0 0.4" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="2.2340214426" effort="100"/>
  </joint>
  <link name="lwr_link_5">
    <inertial>
      <origin xyz="0 0 0.31" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.004995" ixy="0" ixz="0" iyy="0.004995" iyz="0" izz="0.00324"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2950" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1100"/></geometry>
      <material name="lwr_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2950" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1100"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_5" type="revolute">
    <parent link="lwr_link_4"/>
    <child link="lwr_link_5"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="3.5604716741" effort="100"/>
  </joint>
  <link name="lwr_link_6">
    <inertial>
      <origin xyz="0 0.01 0" rpy="0 0 0"/>
      <mass value="1.4"/>
      <inertia ixx="0.00200667" ixy="0" ixz="0" iyy="0.00252" iyz="0" izz="0.00200667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0.0250 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.0500"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.0250 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.0500"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_6" type="revolute">
    <parent link="lwr_link_5"/>
    <child link="lwr_link_6"/>
    <origin xyz="0 0 0.39" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="3.2114058237" effort="38"/>
  </joint>
  <link name="lwr_link_7">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0004053" ixy="0" ixz="0" iyy="0.0004053" iyz="0" izz="0.000405"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0390" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0780"/></geometry>
      <material name="lwr_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0390" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0780"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_7" type="revolute">
    <parent link="lwr_link_6"/>
    <child link="lwr_link_7"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="3.2114058237" effort="38"/>
  </joint>
  <link name="lwr_flange"/>
  <joint name="lwr_flange_joint" type="fixed">
    <parent link="lwr_link_7"/>
    <child link="lwr_flange"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
  </joint>
</robot>
