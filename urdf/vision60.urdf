<?xml version="1.0" ?>
<!-- 
MIT License (modified)

Copyright (c) 2018 Ghost Robotics
Authors:
Avik De <avik@ghostrobotics.io>
Tom Jacobs <tom.jacobs@ghostrobotics.io>

Permission is hereby granted, free of charge, to any person obtaining a copy
of this **file** (the "Software"), to deal
in the Software without restriction, including without limitation the rights
to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
copies of the Software, and to permit persons to whom the Software is
furnished to do so, subject to the following conditions:

The above copyright notice and this permission notice shall be included in all
copies or substantial portions of the Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR
IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY,
FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE
AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER
LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM,
OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE
SOFTWARE. 
-->
<!--
guidedog modifications of the file above (Ghost Robotics "ngr" = early Vision 60), made for
the guidedog project (see ../shared/reference/vision60_source.md for provenance):
  1. Names: joints and links renamed by leg (FL, FR, HL, HR = front/hind, left/right; y is
     left) and the legs reordered FL, FR, HL, HR so that the coordinate order is readable.
     Source joint names -> new:  8,0,1 -> FL_roll,FL_pitch,FL_knee;  10,4,5 -> FR_...;
     9,2,3 -> HL_...;  11,6,7 -> HR_...  Source links hipN/upperN/lowerN/toeN ->
     <leg>_abad/<leg>_thigh/<leg>_shank/<leg>_toe.
  2. Thigh inertial: the source has no <origin>, i.e. the centre of mass on the hip-pitch axis.
     The thigh is the 0.25 m box from the hip (0,0,0) to the knee (-0.25,0,0), so the COM is
     put mid-segment at (-0.125, 0, 0). The source tensor (long axis x) is already right.
  3. Shank inertial: the source has no <origin> (COM on the knee axis) and its tensor
     ixx=iyy=0.00131075, izz=0.0001 treats the shank as a rod along z, though the shank is
     the 0.28 m cylinder along x centred at (0.14, 0, -0.0355) (its own visual).  The COM is
     moved to that centre and the tensor rotated to the rod's axes: ixx=0.0001 (long axis),
     iyy=izz=0.00131075 (= m L^2/12 + m r^2/4 for m=0.2, L=0.28, r=0.011).
  4. Added massless fixed frames: head (leash attachment, front face of the 0.88 m body box,
     (0.44,0,0)) and one <leg>_hip point per leg at the ab/ad joint centre (the CBF critical
     points).  The point foot (ground contact point) is the toe-sphere centre offset by the
     toe radius 0.03 m straight down in the world frame; it is declared in
     codegen/robots/vision60.toml, not here, because a world-frame offset is not a link.
  Masses, all other inertias, joint origins, axes and limits are unchanged: total 26.9 kg.
-->
<robot name="vision60">
  <!-- Define materials -->
  <material name="gray">
    <color rgba="0.5 0.5 0.5 0.7"/>
  </material>
  <material name="darkgray">
    <color rgba="0.3 0.3 0.3 1.0"/>
  </material>
  <material name="blue">
    <color rgba="0 0 0.8 1"/>
  </material>
  <material name="black">
    <color rgba="0 0 0 1"/>
  </material>
  <material name="purple">
    <color rgba="0.5 0.0 0.5 1.0"/>
  </material>
  <material name="red">
    <color rgba="0.8 0.0 0.2 1.0"/>
  </material>
  <!-- Body -->
  <link name="body">
    <visual>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry>
        <box size="0.88 0.25 0.19"/>
      </geometry>
      <material name="gray"/>
    </visual>
    <inertial>
      <mass value="12"/>
      <!-- Uniform box -->
      <inertia ixx="0.0986" ixy="0" ixz="0" iyy="0.8105" iyz="0" izz="0.8369"/>
    </inertial>
    <!-- Just copy geometry for collision -->
    <collision>
      <geometry>
        <box size="0.05 0.25 0.19"/>
      </geometry>
    </collision>
  </link>
  <link name="head"/>
  <joint name="head_fixed" type="fixed">
    <parent link="body"/>
    <child link="head"/>
    <origin xyz="0.44 0 0"/>
  </joint>
  <!-- FL leg -->
  <link name="FL_hip"/>
  <joint name="FL_hip_fixed" type="fixed">
    <parent link="body"/>
    <child link="FL_hip"/>
    <origin xyz="0.325 0.1575 0"/>
  </joint>
  <link name="FL_abad">
    <visual>
      <origin rpy="1.5707963268 0 0" xyz="0.0 -0.039 0"/>
      <geometry>
        <box size="0.195 0.1 0.17"/>
      </geometry>
      <material name="red"/>
    </visual>
    <inertial>
      <mass value="2.75"/>
      <inertia ixx="0.00891458" ixy="0" ixz="0" iyy="0.0100573" iyz="0" izz="0.01533698"/>
    </inertial>
  </link>
  <joint name="FL_roll" type="revolute">
    <parent link="body"/>
    <child link="FL_abad"/>
    <axis xyz="1 0 0"/>
    <origin xyz="0.325 0.1575 0"/>
    <limit effort="375" lower="-0.43" upper="0.43" velocity="8.6"/>
  </joint>
  <link name="FL_thigh">
    <visual>
      <origin rpy="0 0 0" xyz="-0.125 0 0"/>
      <geometry>
        <box size="0.25 0.044 0.06"/>
      </geometry>
      <material name="blue"/>
    </visual>
    <inertial>
      <origin xyz="-0.125 0 0"/>
      <mass value="0.625"/>
      <inertia ixx="0.0003125" ixy="0" ixz="0" iyy="0.0040625" iyz="0" izz="0.0040625"/>
    </inertial>
  </link>
  <joint name="FL_pitch" type="revolute">
    <parent link="FL_abad"/>
    <child link="FL_thigh"/>
    <axis xyz="0 -1 0"/>
    <origin xyz="0 0.068 0"/>
    <limit effort="87.5" lower="-3.14159265359" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="FL_shank">
    <visual>
      <origin rpy="0 1.5707963268 0" xyz="0.14 0 -0.0355"/>
      <geometry>
        <cylinder length="0.28" radius="0.011"/>
      </geometry>
      <material name="black"/>
    </visual>
    <inertial>
      <origin xyz="0.14 0 -0.0355"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00131075" iyz="0" izz="0.00131075"/>
    </inertial>
  </link>
  <joint name="FL_knee" type="revolute">
    <parent link="FL_thigh"/>
    <child link="FL_shank"/>
    <axis xyz="0 1 0"/>
    <origin xyz="-0.25 0 0"/>
    <limit effort="87.5" lower="0" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="FL_toe">
    <visual>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
      <material name="darkgray"/>
    </visual>
    <collision>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
    </collision>
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="0.000025" ixy="0" ixz="0" iyy="0.000025" iyz="0" izz="0.000025"/>
    </inertial>
  </link>
  <joint name="FL_toe_fixed" type="fixed">
    <parent link="FL_shank"/>
    <child link="FL_toe"/>
    <origin xyz="0.28 0 -0.0461"/>
  </joint>
  <!-- FR leg -->
  <link name="FR_hip"/>
  <joint name="FR_hip_fixed" type="fixed">
    <parent link="body"/>
    <child link="FR_hip"/>
    <origin xyz="0.325 -0.1575 0"/>
  </joint>
  <link name="FR_abad">
    <visual>
      <origin rpy="1.5707963268 0 0" xyz="0.0 0.039 0"/>
      <geometry>
        <box size="0.195 0.1 0.17"/>
      </geometry>
      <material name="red"/>
    </visual>
    <inertial>
      <mass value="2.75"/>
      <inertia ixx="0.00891458" ixy="0" ixz="0" iyy="0.0100573" iyz="0" izz="0.01533698"/>
    </inertial>
  </link>
  <joint name="FR_roll" type="revolute">
    <parent link="body"/>
    <child link="FR_abad"/>
    <axis xyz="1 0 0"/>
    <origin xyz="0.325 -0.1575 0"/>
    <limit effort="375" lower="-0.43" upper="0.43" velocity="8.6"/>
  </joint>
  <link name="FR_thigh">
    <visual>
      <origin rpy="0 0 0" xyz="-0.125 0 0"/>
      <geometry>
        <box size="0.25 0.044 0.06"/>
      </geometry>
      <material name="blue"/>
    </visual>
    <inertial>
      <origin xyz="-0.125 0 0"/>
      <mass value="0.625"/>
      <inertia ixx="0.0003125" ixy="0" ixz="0" iyy="0.0040625" iyz="0" izz="0.0040625"/>
    </inertial>
  </link>
  <joint name="FR_pitch" type="revolute">
    <parent link="FR_abad"/>
    <child link="FR_thigh"/>
    <axis xyz="0 -1 0"/>
    <origin xyz="0 -0.068 0"/>
    <limit effort="87.5" lower="-3.14159265359" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="FR_shank">
    <visual>
      <origin rpy="0 1.5707963268 0" xyz="0.14 0 -0.0355"/>
      <geometry>
        <cylinder length="0.28" radius="0.011"/>
      </geometry>
      <material name="black"/>
    </visual>
    <inertial>
      <origin xyz="0.14 0 -0.0355"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00131075" iyz="0" izz="0.00131075"/>
    </inertial>
  </link>
  <joint name="FR_knee" type="revolute">
    <parent link="FR_thigh"/>
    <child link="FR_shank"/>
    <axis xyz="0 1 0"/>
    <origin xyz="-0.25 0 0"/>
    <limit effort="87.5" lower="0" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="FR_toe">
    <visual>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
      <material name="darkgray"/>
    </visual>
    <collision>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
    </collision>
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="0.000025" ixy="0" ixz="0" iyy="0.000025" iyz="0" izz="0.000025"/>
    </inertial>
  </link>
  <joint name="FR_toe_fixed" type="fixed">
    <parent link="FR_shank"/>
    <child link="FR_toe"/>
    <origin xyz="0.28 0 -0.0461"/>
  </joint>
  <!-- HL leg -->
  <link name="HL_hip"/>
  <joint name="HL_hip_fixed" type="fixed">
    <parent link="body"/>
    <child link="HL_hip"/>
    <origin xyz="-0.325 0.1575 0"/>
  </joint>
  <link name="HL_abad">
    <visual>
      <origin rpy="1.5707963268 0 0" xyz="0.0 -0.039 0"/>
      <geometry>
        <box size="0.195 0.1 0.17"/>
      </geometry>
      <material name="purple"/>
    </visual>
    <inertial>
      <mass value="2.75"/>
      <inertia ixx="0.00891458" ixy="0" ixz="0" iyy="0.0100573" iyz="0" izz="0.01533698"/>
    </inertial>
  </link>
  <joint name="HL_roll" type="revolute">
    <parent link="body"/>
    <child link="HL_abad"/>
    <axis xyz="1 0 0"/>
    <origin xyz="-0.325 0.1575 0"/>
    <limit effort="375" lower="-0.43" upper="0.43" velocity="8.6"/>
  </joint>
  <link name="HL_thigh">
    <visual>
      <origin rpy="0 0 0" xyz="-0.125 0 0"/>
      <geometry>
        <box size="0.25 0.044 0.06"/>
      </geometry>
      <material name="blue"/>
    </visual>
    <inertial>
      <origin xyz="-0.125 0 0"/>
      <mass value="0.625"/>
      <inertia ixx="0.0003125" ixy="0" ixz="0" iyy="0.0040625" iyz="0" izz="0.0040625"/>
    </inertial>
  </link>
  <joint name="HL_pitch" type="revolute">
    <parent link="HL_abad"/>
    <child link="HL_thigh"/>
    <axis xyz="0 -1 0"/>
    <origin xyz="0 0.068 0"/>
    <limit effort="87.5" lower="-3.14159265359" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="HL_shank">
    <visual>
      <origin rpy="0 1.5707963268 0" xyz="0.14 0 -0.0355"/>
      <geometry>
        <cylinder length="0.28" radius="0.011"/>
      </geometry>
      <material name="black"/>
    </visual>
    <inertial>
      <origin xyz="0.14 0 -0.0355"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00131075" iyz="0" izz="0.00131075"/>
    </inertial>
  </link>
  <joint name="HL_knee" type="revolute">
    <parent link="HL_thigh"/>
    <child link="HL_shank"/>
    <axis xyz="0 1 0"/>
    <origin xyz="-0.25 0 0"/>
    <limit effort="87.5" lower="0" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="HL_toe">
    <visual>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
      <material name="darkgray"/>
    </visual>
    <collision>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
    </collision>
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="0.000025" ixy="0" ixz="0" iyy="0.000025" iyz="0" izz="0.000025"/>
    </inertial>
  </link>
  <joint name="HL_toe_fixed" type="fixed">
    <parent link="HL_shank"/>
    <child link="HL_toe"/>
    <origin xyz="0.28 0 -0.0461"/>
  </joint>
  <!-- HR leg -->
  <link name="HR_hip"/>
  <joint name="HR_hip_fixed" type="fixed">
    <parent link="body"/>
    <child link="HR_hip"/>
    <origin xyz="-0.325 -0.1575 0"/>
  </joint>
  <link name="HR_abad">
    <visual>
      <origin rpy="1.5707963268 0 0" xyz="0.0 0.039 0"/>
      <geometry>
        <box size="0.195 0.1 0.17"/>
      </geometry>
      <material name="purple"/>
    </visual>
    <inertial>
      <mass value="2.75"/>
      <inertia ixx="0.00891458" ixy="0" ixz="0" iyy="0.0100573" iyz="0" izz="0.01533698"/>
    </inertial>
  </link>
  <joint name="HR_roll" type="revolute">
    <parent link="body"/>
    <child link="HR_abad"/>
    <axis xyz="1 0 0"/>
    <origin xyz="-0.325 -0.1575 0"/>
    <limit effort="375" lower="-0.43" upper="0.43" velocity="8.6"/>
  </joint>
  <link name="HR_thigh">
    <visual>
      <origin rpy="0 0 0" xyz="-0.125 0 0"/>
      <geometry>
        <box size="0.25 0.044 0.06"/>
      </geometry>
      <material name="blue"/>
    </visual>
    <inertial>
      <origin xyz="-0.125 0 0"/>
      <mass value="0.625"/>
      <inertia ixx="0.0003125" ixy="0" ixz="0" iyy="0.0040625" iyz="0" izz="0.0040625"/>
    </inertial>
  </link>
  <joint name="HR_pitch" type="revolute">
    <parent link="HR_abad"/>
    <child link="HR_thigh"/>
    <axis xyz="0 -1 0"/>
    <origin xyz="0 -0.068 0"/>
    <limit effort="87.5" lower="-3.14159265359" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="HR_shank">
    <visual>
      <origin rpy="0 1.5707963268 0" xyz="0.14 0 -0.0355"/>
      <geometry>
        <cylinder length="0.28" radius="0.011"/>
      </geometry>
      <material name="black"/>
    </visual>
    <inertial>
      <origin xyz="0.14 0 -0.0355"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00131075" iyz="0" izz="0.00131075"/>
    </inertial>
  </link>
  <joint name="HR_knee" type="revolute">
    <parent link="HR_thigh"/>
    <child link="HR_shank"/>
    <axis xyz="0 1 0"/>
    <origin xyz="-0.25 0 0"/>
    <limit effort="87.5" lower="0" upper="3.14159265359" velocity="30"/>
  </joint>
  <link name="HR_toe">
    <visual>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
      <material name="darkgray"/>
    </visual>
    <collision>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
    </collision>
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="0.000025" ixy="0" ixz="0" iyy="0.000025" iyz="0" izz="0.000025"/>
    </inertial>
  </link>
  <joint name="HR_toe_fixed" type="fixed">
    <parent link="HR_shank"/>
    <child link="HR_toe"/>
    <origin xyz="0.28 0 -0.0461"/>
  </joint>
</robot>
