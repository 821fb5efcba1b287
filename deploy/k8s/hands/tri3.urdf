<?xml version="1.0"?>
<!-- tri3: a simple three-finger demo hand written for graspplan (no third-party model).
     Modelled on the built-in BH-3 (core/include/grasp/builtin_hands.h): three identical fingers,
     each a lateral root joint and two parallel flexion joints; finger roots on a circle of
     radius 0.028 m in the palm plane y = 0 (thumb at azimuth 90 deg, index 235, middle 305, from +x
     towards +z); straight fingers point along palm +y; proximal link 0.05 m, distal 0.04 m;
     lateral range +-25 deg, flexion +-85 deg. The palm link frame is the palm frame (the centre of
     the finger roots). Kinematics only: no inertia or meshes. -->
<robot name="tri3">
  <link name="palm"/>

  <link name="thumb_knuckle"/>
  <link name="thumb_proximal"/>
  <link name="thumb_distal"/>
  <link name="thumb_tip"/>
  <joint name="thumb_lateral" type="revolute">
    <parent link="palm"/><child link="thumb_knuckle"/>
    <origin xyz="0.000000 0 0.028000" rpy="0 -1.570796327 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.436332313" upper="0.436332313" effort="2" velocity="2"/>
  </joint>
  <joint name="thumb_flex1" type="revolute">
    <parent link="thumb_knuckle"/><child link="thumb_proximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.483529864" upper="1.483529864" effort="2" velocity="2"/>
  </joint>
  <joint name="thumb_flex2" type="revolute">
    <parent link="thumb_proximal"/><child link="thumb_distal"/>
    <origin xyz="0 0.05 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.483529864" upper="1.483529864" effort="2" velocity="2"/>
  </joint>
  <joint name="thumb_tip_fixed" type="fixed">
    <parent link="thumb_distal"/><child link="thumb_tip"/>
    <origin xyz="0 0.04 0" rpy="0 0 0"/>
  </joint>

  <link name="index_knuckle"/>
  <link name="index_proximal"/>
  <link name="index_distal"/>
  <link name="index_tip"/>
  <joint name="index_lateral" type="revolute">
    <parent link="palm"/><child link="index_knuckle"/>
    <origin xyz="-0.016060 0 -0.022936" rpy="0 -4.101523742 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.436332313" upper="0.436332313" effort="2" velocity="2"/>
  </joint>
  <joint name="index_flex1" type="revolute">
    <parent link="index_knuckle"/><child link="index_proximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.483529864" upper="1.483529864" effort="2" velocity="2"/>
  </joint>
  <joint name="index_flex2" type="revolute">
    <parent link="index_proximal"/><child link="index_distal"/>
    <origin xyz="0 0.05 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.483529864" upper="1.483529864" effort="2" velocity="2"/>
  </joint>
  <joint name="index_tip_fixed" type="fixed">
    <parent link="index_distal"/><child link="index_tip"/>
    <origin xyz="0 0.04 0" rpy="0 0 0"/>
  </joint>

  <link name="middle_knuckle"/>
  <link name="middle_proximal"/>
  <link name="middle_distal"/>
  <link name="middle_tip"/>
  <joint name="middle_lateral" type="revolute">
    <parent link="palm"/><child link="middle_knuckle"/>
    <origin xyz="0.016060 0 -0.022936" rpy="0 -5.323254219 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.436332313" upper="0.436332313" effort="2" velocity="2"/>
  </joint>
  <joint name="middle_flex1" type="revolute">
    <parent link="middle_knuckle"/><child link="middle_proximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.483529864" upper="1.483529864" effort="2" velocity="2"/>
  </joint>
  <joint name="middle_flex2" type="revolute">
    <parent link="middle_proximal"/><child link="middle_distal"/>
    <origin xyz="0 0.05 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.483529864" upper="1.483529864" effort="2" velocity="2"/>
  </joint>
  <joint name="middle_tip_fixed" type="fixed">
    <parent link="middle_distal"/><child link="middle_tip"/>
    <origin xyz="0 0.04 0" rpy="0 0 0"/>
  </joint>
</robot>
