<?xml version="1.0"?>
<robot name="all">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><mass value="1"/><inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
  <link name="b"><inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial><visual><geometry><box size="1 1 1"/></geometry></visual></link>
  <link name="c"><inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="d"><inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="e"/>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.5" rpy="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="0.1" friction="0.2"/></joint>
  <joint name="jb" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/></joint>
  <joint name="jc" type="continuous"><parent link="b"/><child link="c"/><mimic joint="ja"/></joint>
  <joint name="jd" type="planar"><parent link="c"/><child link="d"/><axis xyz="0 0 1"/></joint>
  <joint name="je" type="fixed"><parent link="d"/><child link="e"/></joint>
  <transmission name="t"/>
</robot>
