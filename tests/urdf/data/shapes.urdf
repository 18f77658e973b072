<?xml version="1.0"?>
<!-- A hand-made tree exercising every conversion branch: rpy origins, arbitrary, antiparallel,
     near-parallel and default (x) axes, prismatic, fixed and continuous joints, a branch. -->
<robot name="shapes">
  <material name="teal"><color rgba="0 0.5 0.5 1"/></material>
  <link name="root">
    <visual><origin xyz="0 0 0.05"/><geometry><box size="0.2 0.2 0.1"/></geometry><material name="teal"/></visual>
  </link>
  <link name="a"><visual><geometry><cylinder radius="0.02" length="0.3"/></geometry>
    <material name="red"><color rgba="1 0 0 0.5"/></material></visual></link>
  <link name="b"/>
  <link name="c"/>
  <link name="d"/>
  <link name="e"/>
  <link name="f"/>
  <link name="g"/>
  <link name="h"/>
  <link name="k"><collision><origin xyz="0 0 0.1" rpy="0.3 0 0"/><geometry><box size="0.02 0.04 0.3"/></geometry></collision>
    <collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="j_rpy" type="revolute">
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.7 1.9"/>
    <parent link="root"/><child link="a"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1.5"/>
  </joint>
  <joint name="j_axis" type="revolute">
    <origin xyz="0.05 0.02 0.4" rpy="0 0 0"/>
    <parent link="a"/><child link="b"/>
    <axis xyz="0.3 -0.5 0.8"/>
    <limit lower="-1" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="j_anti" type="revolute">
    <origin xyz="0.2 0.1 0" rpy="0 0 0"/>
    <parent link="b"/><child link="c"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="j_default_axis" type="revolute">
    <origin xyz="0 0 0.25" rpy="0 0.2 0"/>
    <parent link="c"/><child link="d"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j_slide" type="prismatic">
    <origin xyz="0.1 0.3 -0.2" rpy="1 0.5 -0.25"/>
    <parent link="d"/><child link="e"/>
    <axis xyz="0.7071067811865476 0.7071067811865476 0"/>
    <limit lower="-0.1" upper="0.3" effort="1" velocity="0.2"/>
  </joint>
  <joint name="j_spin" type="continuous">
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <parent link="e"/><child link="f"/>
    <axis xyz="0 1e-7 1"/>
  </joint>
  <joint name="j_fixed" type="fixed">
    <origin xyz="0.01 0.02 0.03" rpy="2.5 0.4 -1.1"/>
    <parent link="f"/><child link="g"/>
  </joint>
  <joint name="j_branch" type="revolute">
    <origin xyz="-0.3 0 0.1" rpy="0 1.5707963267948966 0"/>
    <parent link="root"/><child link="h"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j_coaxial_slide" type="prismatic">
    <origin xyz="0 0 0.5" rpy="0 0 0.7"/>
    <parent link="h"/><child link="k"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.2" effort="1" velocity="0.1"/>
    <mimic joint="j_branch" multiplier="0.1" offset="0.05"/>
  </joint>
</robot>
