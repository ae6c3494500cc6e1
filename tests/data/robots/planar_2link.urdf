<?xml version="1.0"?>
<!-- A 2-joint planar arm (links 0.30 m and 0.25 m, rotation about z), written for hsmmgmr's
     tests and the worked example in docs/own_data.md. Public domain (CC0). -->
<robot name="planar_2link">
  <link name="base"/>
  <link name="upper">
    <inertial>
      <origin xyz="0.15 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.009" iyz="0" izz="0.009"/>
    </inertial>
  </link>
  <link name="fore">
    <inertial>
      <origin xyz="0.125 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0042" iyz="0" izz="0.0042"/>
    </inertial>
  </link>
  <link name="hand"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/>
    <child link="fore"/>
    <origin xyz="0.30 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="30" velocity="3"/>
  </joint>
  <joint name="wrist_fixed" type="fixed">
    <parent link="fore"/>
    <child link="hand"/>
    <origin xyz="0.25 0 0"/>
  </joint>
</robot>
