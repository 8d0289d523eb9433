<?xml version="1.0" ?>
<!--
Human model for guidedog: 12 DOF (6 floating torso + per leg hip roll, hip pitch, knee), two
identical legs, point feet.  75 kg, 1.75 m adult male.

Source of every number: ../shared/reference/human_anthropometry.md, section 3 (Dempster's
cadaver data as tabulated by Winter, "Biomechanics and Motor Control of Human Movement",
Table 4.1 and Fig. 4.1; H = 1.75 m, M = 75 kg):
  torso (HAT: head, arms, trunk; floating base, frame at mid-hip): 0.678 M = 50.85 kg,
        COM 0.3155 m above mid-hip, Ixx 3.70 (roll), Iyy 3.178 (pitch), Izz 0.66 (yaw) kg m^2
  thigh: 0.100 M = 7.50 kg, length 0.245 H = 0.42875 m, COM 0.1856 m below the hip,
        Ixx = Iyy = 0.1438, Izz 0.0295 kg m^2
  shank + foot (lumped, Winter's "foot and leg" row): 0.061 M = 4.575 kg, knee to sole
        0.285 H = 0.49875 m (keeps the standing hip height 0.53 H = 0.9275 m), COM 0.2609 m
        below the knee, Ixx = Iyy = 0.1467, Izz 0.017 kg m^2
  hip joint centres at (0, +-0.09, 0) in the torso frame (assumption of the reference note:
        typical 0.18 m adult hip-joint-centre spacing).
Hip roll and hip pitch axes intersect at the hip joint centre; the link between them is a
massless intermediate link (explicit zero inertial).

Joint conventions: hip roll about +x for both legs (right-hand rule: positive moves
the foot to the left, i.e. abducts the left leg and adducts the right), hip pitch about -y
(positive = flexion, thigh swings forward), knee about +y (positive = flexion, foot swings backward); all zero = upright with
straight legs.

Joint ranges (typical adult active range of motion, e.g. the AAOS / Roaas & Andersson
tables; rounded, and wider than walking needs so that limits only catch nonsense):
  hip roll (ab/adduction): -0.50 .. 0.50 rad (about +-30 deg)
  hip pitch: extension 0.35 rad (20 deg) .. flexion 2.10 rad (120 deg) -> [-0.35, 2.10]
  knee: 0 (straight; no hyperextension) .. 2.40 rad (about 140 deg)
Effort limits: peak voluntary isometric joint moments of healthy young men are roughly
150 N m for hip abduction, 200-300 N m for hip extension/flexion and 200-250 N m for knee
extension (e.g. Anderson, Madigan, Nussbaum 2007, J. Biomech. 40:3105, max. voluntary
torque vs angle and velocity), while level walking needs about 1-1.5 N m/kg (75-110 N m).
We use 150 (hip roll), 250 (hip pitch) and 250 (knee) N m.  Velocity limits 12 rad/s (well
above the 4-6 rad/s peak joint speeds of walking).

Named points: <side>_foot (point foot at the sole), <side>_hip (hip joint centre, the CBF
critical point), hand (the leash attachment of eq. coupled_dyn: a fixed point on the torso
on the sagittal midline, 0.25 m in front of mid-hip at hip height, 0.93 m when standing, i.e.
the paper's "hip" option: a harness handle held in front of the pelvis) and torso.
Why on the midline: the model has point feet and no hip-yaw actuator, so it is neutral in yaw
and any forward pull on a point off the midline is a yaw moment it never resists (measured:
0.25 m to the left, a steady 3 N pull turned the heading by -24 deg and felled the walker
within 4 s).  In front of the hip on the midline the pull acts like a tow bar: it aligns the
heading with the leash (DESIGN section 7; tests/test_leash.py).

Visual shapes (for the animation, runtime/animate.py; they change no inertial, joint or frame):
boxes, cylinders and spheres with segment lengths from the same table: trunk box from just below
the hip joint centres to the shoulders (0.818 H - 0.530 H = 0.50 m), head sphere (radius 0.11 m,
centre 0.71 m above mid-hip, between chin 0.870 H and crown 1.0 H), thigh cylinder hip to knee,
shank cylinder knee to ankle (ankle 0.039 H above the sole), foot box (0.152 H long) on the
sole, a small sphere at the hand point.
-->
<robot name="human">
  <material name="shirt">
    <color rgba="0.95 0.55 0.1 1"/>
  </material>
  <material name="skin">
    <color rgba="0.87 0.72 0.6 1"/>
  </material>
  <material name="trousers">
    <color rgba="0.45 0.42 0.3 1"/>
  </material>
  <material name="shoes">
    <color rgba="0.15 0.1 0.08 1"/>
  </material>
  <link name="torso">
    <visual>
      <origin xyz="0 0 0.225"/>
      <geometry>
        <box size="0.2 0.36 0.55"/>
      </geometry>
      <material name="shirt"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.71"/>
      <geometry>
        <sphere radius="0.11"/>
      </geometry>
      <material name="skin"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.3155"/>
      <mass value="50.85"/>
      <inertia ixx="3.70" ixy="0" ixz="0" iyy="3.178" iyz="0" izz="0.66"/>
    </inertial>
  </link>
  <link name="hand">
    <visual>
      <geometry>
        <sphere radius="0.045"/>
      </geometry>
      <material name="skin"/>
    </visual>
  </link>
  <joint name="hand_fixed" type="fixed">
    <parent link="torso"/>
    <child link="hand"/>
    <origin xyz="0.25 0 0"/>
  </joint>
  <!-- R leg -->
  <link name="R_hip"/>
  <joint name="R_hip_fixed" type="fixed">
    <parent link="torso"/>
    <child link="R_hip"/>
    <origin xyz="0 -0.09 0"/>
  </joint>
  <link name="R_hip_roll_link">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="R_hip_roll" type="revolute">
    <parent link="torso"/>
    <child link="R_hip_roll_link"/>
    <origin xyz="0 -0.09 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="150" lower="-0.5" upper="0.5" velocity="12"/>
  </joint>
  <link name="R_thigh">
    <visual>
      <origin xyz="0 0 -0.214375"/>
      <geometry>
        <cylinder length="0.42875" radius="0.07"/>
      </geometry>
      <material name="trousers"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.1856"/>
      <mass value="7.5"/>
      <inertia ixx="0.1438" ixy="0" ixz="0" iyy="0.1438" iyz="0" izz="0.0295"/>
    </inertial>
  </link>
  <joint name="R_hip_pitch" type="revolute">
    <parent link="R_hip_roll_link"/>
    <child link="R_thigh"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="250" lower="-0.35" upper="2.10" velocity="12"/>
  </joint>
  <link name="R_shank">
    <visual>
      <origin xyz="0 0 -0.2155"/>
      <geometry>
        <cylinder length="0.431" radius="0.05"/>
      </geometry>
      <material name="trousers"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.2609"/>
      <mass value="4.575"/>
      <inertia ixx="0.1467" ixy="0" ixz="0" iyy="0.1467" iyz="0" izz="0.017"/>
    </inertial>
  </link>
  <joint name="R_knee" type="revolute">
    <parent link="R_thigh"/>
    <child link="R_shank"/>
    <origin xyz="0 0 -0.42875"/>
    <axis xyz="0 1 0"/>
    <limit effort="250" lower="0" upper="2.40" velocity="12"/>
  </joint>
  <link name="R_foot">
    <visual>
      <origin xyz="0.075 0 0.035"/>
      <geometry>
        <box size="0.266 0.09 0.07"/>
      </geometry>
      <material name="shoes"/>
    </visual>
  </link>
  <joint name="R_foot_fixed" type="fixed">
    <parent link="R_shank"/>
    <child link="R_foot"/>
    <origin xyz="0 0 -0.49875"/>
  </joint>
  <!-- L leg -->
  <link name="L_hip"/>
  <joint name="L_hip_fixed" type="fixed">
    <parent link="torso"/>
    <child link="L_hip"/>
    <origin xyz="0 0.09 0"/>
  </joint>
  <link name="L_hip_roll_link">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="L_hip_roll" type="revolute">
    <parent link="torso"/>
    <child link="L_hip_roll_link"/>
    <origin xyz="0 0.09 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="150" lower="-0.5" upper="0.5" velocity="12"/>
  </joint>
  <link name="L_thigh">
    <visual>
      <origin xyz="0 0 -0.214375"/>
      <geometry>
        <cylinder length="0.42875" radius="0.07"/>
      </geometry>
      <material name="trousers"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.1856"/>
      <mass value="7.5"/>
      <inertia ixx="0.1438" ixy="0" ixz="0" iyy="0.1438" iyz="0" izz="0.0295"/>
    </inertial>
  </link>
  <joint name="L_hip_pitch" type="revolute">
    <parent link="L_hip_roll_link"/>
    <child link="L_thigh"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="250" lower="-0.35" upper="2.10" velocity="12"/>
  </joint>
  <link name="L_shank">
    <visual>
      <origin xyz="0 0 -0.2155"/>
      <geometry>
        <cylinder length="0.431" radius="0.05"/>
      </geometry>
      <material name="trousers"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.2609"/>
      <mass value="4.575"/>
      <inertia ixx="0.1467" ixy="0" ixz="0" iyy="0.1467" iyz="0" izz="0.017"/>
    </inertial>
  </link>
  <joint name="L_knee" type="revolute">
    <parent link="L_thigh"/>
    <child link="L_shank"/>
    <origin xyz="0 0 -0.42875"/>
    <axis xyz="0 1 0"/>
    <limit effort="250" lower="0" upper="2.40" velocity="12"/>
  </joint>
  <link name="L_foot">
    <visual>
      <origin xyz="0.075 0 0.035"/>
      <geometry>
        <box size="0.266 0.09 0.07"/>
      </geometry>
      <material name="shoes"/>
    </visual>
  </link>
  <joint name="L_foot_fixed" type="fixed">
    <parent link="L_shank"/>
    <child link="L_foot"/>
    <origin xyz="0 0 -0.49875"/>
  </joint>
</robot>
