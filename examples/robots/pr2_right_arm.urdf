<?xml version="1.0"?>
<!--
  The right arm of the Willow Garage PR2, from the base to the gripper tool frame:
  kinematics only (no meshes, no inertia, no collision geometry), for robomem.kinematics.

  Written by hand for robomem from the PR2's published kinematic dimensions, as given in
  the PR2 user manual and in the joint definitions of Willow Garage's pr2_description
  package (arm, shoulder, upper arm, forearm and wrist macros), BSD licence; this file
  is not a copy of either:

    torso lift      base_link -> torso_lift_link at (-0.05, 0, 0.739675) m, prismatic
                    along z, 0 .. 0.33 m (the software limits are 0.0115 .. 0.325)
    shoulder        0.188 m to the right of the torso centre (shoulders 0.376 m apart)
    shoulder pan    about z; the right arm's range is pi/4 +- 1.5 rad mirrored:
                    -2.2854 .. 0.7146 rad
    shoulder lift   0.1 m in front of the pan axis, about y: -0.5236 .. 1.3963 rad
                    (-30 .. 80 deg; positive turns the arm down)
    upper arm roll  about x, on the lift axis: -3.9 .. 0.8 rad (right arm)
    elbow flex      0.4 m along the upper arm, about y: -2.3213 .. 0 rad
    forearm roll    about x, on the elbow axis, continuous
    wrist flex      0.321 m along the forearm, about y: -2.18 .. 0 rad
    wrist roll      about x, on the wrist flex axis, continuous
    gripper palm    at the wrist roll frame; the tool frame (between the fingertips)
                    0.18 m further along x

  Efforts (N m, N) and velocities (rad/s, m/s) are the nominal ones of the same sources;
  robomem reads only the positions. Joint frames follow the PR2 convention: x along the
  arm, y to the left, z up, with every joint at zero giving an arm stretched forwards.
-->
<robot name="pr2_right_arm">
  <link name="base_link"/>
  <link name="torso_lift_link"/>
  <link name="r_shoulder_pan_link"/>
  <link name="r_shoulder_lift_link"/>
  <link name="r_upper_arm_roll_link"/>
  <link name="r_upper_arm_link"/>
  <link name="r_elbow_flex_link"/>
  <link name="r_forearm_roll_link"/>
  <link name="r_forearm_link"/>
  <link name="r_wrist_flex_link"/>
  <link name="r_wrist_roll_link"/>
  <link name="r_gripper_palm_link"/>
  <link name="r_gripper_tool_frame"/>

  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.05 0 0.739675" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.33" effort="10000" velocity="0.013"/>
  </joint>

  <joint name="r_shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="r_shoulder_pan_link"/>
    <origin xyz="0 -0.188 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.2853981634" upper="0.714601836603" effort="30" velocity="2.088"/>
  </joint>

  <joint name="r_shoulder_lift_joint" type="revolute">
    <parent link="r_shoulder_pan_link"/>
    <child link="r_shoulder_lift_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
  </joint>

  <joint name="r_upper_arm_roll_joint" type="revolute">
    <parent link="r_shoulder_lift_link"/>
    <child link="r_upper_arm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.9" upper="0.8" effort="30" velocity="3.27"/>
  </joint>

  <joint name="r_upper_arm_joint" type="fixed">
    <parent link="r_upper_arm_roll_link"/>
    <child link="r_upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="r_elbow_flex_joint" type="revolute">
    <parent link="r_upper_arm_link"/>
    <child link="r_elbow_flex_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
  </joint>

  <joint name="r_forearm_roll_joint" type="continuous">
    <parent link="r_elbow_flex_link"/>
    <child link="r_forearm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>

  <joint name="r_forearm_joint" type="fixed">
    <parent link="r_forearm_roll_link"/>
    <child link="r_forearm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="r_wrist_flex_joint" type="revolute">
    <parent link="r_forearm_link"/>
    <child link="r_wrist_flex_link"/>
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.18" upper="0.0" effort="10" velocity="3.078"/>
  </joint>

  <joint name="r_wrist_roll_joint" type="continuous">
    <parent link="r_wrist_flex_link"/>
    <child link="r_wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
  </joint>

  <joint name="r_gripper_palm_joint" type="fixed">
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_palm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="r_gripper_tool_joint" type="fixed">
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_tool_frame"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
</robot>
