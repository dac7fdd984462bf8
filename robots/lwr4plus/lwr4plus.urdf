<?xml version="1.0"?>
<!-- KUKA LWR 4+ robot description for invqp. Written from the sources of robots/lwr4plus/README.md.
     Kinematics and limits: S1 = CentroEPiaggio/kuka-lwr @ f9b638a3, lwr_description/model/kuka_lwr.urdf.xacro.
     Inertials: S3 = kuka-isir/rtt_lwr @ b832697b, lwr_description/urdf/lwr.urdf.xacro, corrected (see README.md).
     Collision/visual: S1 primitives; each link capsule written as cylinder + two end spheres (no meshes).
     At q = 0 ("candle", singular) all link frames are parallel to the base frame, z up along the arm.
     Units: m, rad, kg, kg*m^2, N*m, rad/s. -->
<robot name="lwr4plus">
  <!-- MuJoCo import options (ignored by Pinocchio/urdfdom): keep lwr_ee as its own body, keep the given inertias. -->
  <mujoco>
    <compiler fusestatic="false" balanceinertia="false" discardvisual="true" inertiafromgeom="false" angle="radian"/>
  </mujoco>

  <link name="lwr_base_link">
    <!-- inertial: S3 CAD inertial, tensor /10 and products sign-flipped -->
    <inertial>
      <origin xyz="-0.00064 1e-05 0.04823" rpy="0 0 0"/>
      <mass value="1.2103"/>
      <inertia ixx="0.0026256" ixy="5.3e-08" ixz="-3.779e-06" iyy="0.0028072" iyz="0.0" izz="0.00307"/>
    </inertial>
    <!-- collision + visual: S1 cylinder r=0.07 length=0.11 -->
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.11"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.11"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_1 = KUKA axis A1: origin, axis and limits from S1 -->
  <joint name="lwr_joint_1" type="revolute">
    <parent link="lwr_base_link"/>
    <child link="lwr_link_1"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="1.919862" effort="176"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_1">
    <!-- inertial: S3 CAD inertial, tensor /10, products sign-flipped, COM z -0.008 -->
    <inertial>
      <origin xyz="0 0.02333 0.11015" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.0156081" ixy="-6e-09" ixz="1.6e-08" iyy="0.0153468" iyz="-0.0031917" izz="0.0044074"/>
    </inertial>
    <!-- collision + visual: S1 capsule r=0.07 from (0 0 0) to (0 0.06 0.2), written as cylinder + 2 end spheres -->
    <visual>
      <origin xyz="0 0.03 0.1" rpy="-0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0.06 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.03 0.1" rpy="-0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.06 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_2 = KUKA axis A2: origin, axis and limits from S1 -->
  <joint name="lwr_joint_2" type="revolute">
    <parent link="lwr_link_1"/>
    <child link="lwr_link_2"/>
    <origin xyz="0 0 0.2005" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.919862" effort="176"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_2">
    <!-- inertial: S3 CAD inertial, products sign-flipped -->
    <inertial>
      <origin xyz="0 -0.03275 0.07366" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.0142349" ixy="3.7e-08" ixz="-1.71e-07" iyy="0.014132" iyz="-0.0022809" izz="0.0042479"/>
    </inertial>
    <!-- collision + visual: S1 capsule r=0.07 from (0 -0.06 0) to (0 0 0.2), written as cylinder + 2 end spheres -->
    <visual>
      <origin xyz="0 -0.03 0.1" rpy="-0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 -0.06 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.03 0.1" rpy="-0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.06 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_3 = KUKA axis E1: origin, axis and limits from S1 -->
  <joint name="lwr_joint_3" type="revolute">
    <parent link="lwr_link_2"/>
    <child link="lwr_link_3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="2.234021" effort="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_3">
    <!-- inertial: S3 CAD inertial, products sign-flipped, COM z -0.008 -->
    <inertial>
      <origin xyz="0 -0.02333 0.10965" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.0156098" ixy="-4.8e-08" ixz="-1.18e-07" iyy="0.0153477" iyz="0.0031922" izz="0.0044071"/>
    </inertial>
    <!-- collision + visual: S1 capsule r=0.07 from (0 0 0) to (0 -0.06 0.2), written as cylinder + 2 end spheres -->
    <visual>
      <origin xyz="0 -0.03 0.1" rpy="0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 -0.06 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.03 0.1" rpy="0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.06 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_4 = KUKA axis A3: origin, axis and limits from S1 -->
  <joint name="lwr_joint_4" type="revolute">
    <parent link="lwr_link_3"/>
    <child link="lwr_link_4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="2.234021" effort="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_4">
    <!-- inertial: S3 CAD inertial, products sign-flipped -->
    <inertial>
      <origin xyz="0 0.03274 0.07366" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.0142337" ixy="5.9e-08" ixz="1.57e-07" iyy="0.0141316" iyz="0.0022806" izz="0.0042482"/>
    </inertial>
    <!-- collision + visual: S1 capsule r=0.07 from (0 0.06 0) to (0 0 0.2), written as cylinder + 2 end spheres -->
    <visual>
      <origin xyz="0 0.03 0.1" rpy="0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0.06 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.03 0.1" rpy="0.2915 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2088"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.06 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_5 = KUKA axis A4: origin, axis and limits from S1 -->
  <joint name="lwr_joint_5" type="revolute">
    <parent link="lwr_link_4"/>
    <child link="lwr_link_5"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="3.560472" effort="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_5">
    <!-- inertial: S3 CAD inertial, products sign-flipped, COM z -0.008 -->
    <inertial>
      <origin xyz="0 0.02078 0.07771" rpy="0 0 0"/>
      <mass value="1.6006"/>
      <inertia ixx="0.0088081" ixy="-1.23e-07" ixz="5.7e-08" iyy="0.0081352" iyz="-0.0026144" izz="0.0035971"/>
    </inertial>
    <!-- collision + visual: S1 capsule r=0.07 from (0 0 0) to (0 0.04 0.19), written as cylinder + 2 end spheres -->
    <visual>
      <origin xyz="0 0.02 0.095" rpy="-0.2075 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1942"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0.04 0.19" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.02 0.095" rpy="-0.2075 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1942"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.04 0.19" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_6 = KUKA axis A5: origin, axis and limits from S1 -->
  <joint name="lwr_joint_6" type="revolute">
    <parent link="lwr_link_5"/>
    <child link="lwr_link_6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="3.211406" effort="38"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_6">
    <!-- inertial: S3 CAD inertial, tensor /10, products sign-flipped -->
    <inertial>
      <origin xyz="0 -0.00452 -0.00295" rpy="0 0 0"/>
      <mass value="1.493"/>
      <inertia ixx="0.0029854" ixy="0.0" ixz="0.0" iyy="0.0029983" iyz="2.5e-06" izz="0.0032363"/>
    </inertial>
    <!-- collision + visual: S1 sphere r=0.08 -->
    <visual>
      <origin xyz="0 -0.01 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.01 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
    </collision>
  </link>

  <!-- lwr_joint_7 = KUKA axis A6: origin, axis and limits from S1 -->
  <joint name="lwr_joint_7" type="revolute">
    <parent link="lwr_link_6"/>
    <child link="lwr_link_7"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="3.211406" effort="38"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <link name="lwr_link_7">
    <!-- inertial: S3 CAD mass and COM; tensor = solid-cylinder estimate r=0.04 h=0.03 (S3 tensor implausible) -->
    <inertial>
      <origin xyz="0 0 -0.01581" rpy="0 0 0"/>
      <mass value="0.1087"/>
      <inertia ixx="5.16e-05" ixy="0.0" ixz="0.0" iyy="5.16e-05" iyz="0.0" izz="8.7e-05"/>
    </inertial>
    <!-- collision + visual: S1 cylinder r=0.04 length=0.05 -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
    </collision>
  </link>

  <!-- End-effector frame = mechanical flange (lwr_link_7 frame, z out of the flange), zero offset.
       A tool is added as another fixed child of lwr_link_7 (or of lwr_ee) with its own transform. -->
  <joint name="lwr_joint_ee" type="fixed">
    <parent link="lwr_link_7"/>
    <child link="lwr_ee"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- massless frame: no inertial, no geometry -->
  <link name="lwr_ee"/>
</robot>
