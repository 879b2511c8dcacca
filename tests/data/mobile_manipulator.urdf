<?xml version="1.0"?>
<!-- A Fetch-like mobile manipulator for the from_urdf chain tests (tests/robot/test_urdf_chain.py),
     written for iamp-jax: a base with two continuous wheels, a prismatic torso lift, a head
     with pan / tilt on the torso, a 7-joint arm (three continuous rolls) and a two-finger
     gripper whose right finger mimics the left. Dimensions follow
     docs/design.md section 6 (Fetch arm).
     The meshes it names do not exist: the loader must fall back to primitives. -->
<robot name="mobile_manipulator">
  <link name="base_link">
    <visual><geometry><mesh filename="package://mm_description/meshes/base_link.dae"/></geometry></visual>
    <collision><origin xyz="-0.02 0 0.18"/><geometry><cylinder radius="0.28" length="0.36"/></geometry></collision>
  </link>
  <link name="r_wheel_link">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0613" length="0.0406"/></geometry></visual>
    <collision><geometry><mesh filename="package://mm_description/meshes/r_wheel_link_collision.STL"/></geometry></collision>
  </link>
  <link name="l_wheel_link">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0613" length="0.0406"/></geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0613" length="0.0406"/></geometry></collision>
  </link>
  <link name="torso_lift_link">
    <collision><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.14" length="0.36"/></geometry></collision>
  </link>
  <link name="head_pan_link">
    <collision><origin xyz="0.05 0 0.04"/><geometry><cylinder radius="0.08" length="0.08"/></geometry></collision>
  </link>
  <link name="head_tilt_link">
    <collision><origin xyz="0.08 0 0.02"/><geometry><box size="0.08 0.24 0.1"/></geometry></collision>
  </link>
  <link name="head_camera_link"/>
  <link name="shoulder_pan_link">
    <collision><origin xyz="0.06 0 0.03"/><geometry><sphere radius="0.07"/></geometry></collision>
  </link>
  <link name="shoulder_lift_link">
    <collision><origin xyz="0.11 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.06" length="0.18"/></geometry></collision>
  </link>
  <link name="upperarm_roll_link">
    <visual><origin xyz="0.066 0 0"/><geometry><box size="0.13 0.11 0.11"/></geometry></visual>
    <collision><geometry><mesh filename="package://mm_description/meshes/upperarm_roll_link_collision.STL"/></geometry></collision>
  </link>
  <link name="elbow_flex_link">
    <collision><origin xyz="0.1 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.055" length="0.16"/></geometry></collision>
  </link>
  <link name="forearm_roll_link">
    <collision><geometry><mesh filename="meshes/forearm_roll_link_collision.STL" scale="1 1 1"/></geometry></collision>
  </link>
  <link name="wrist_flex_link">
    <collision><origin xyz="0.065 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.05" length="0.11"/></geometry></collision>
  </link>
  <link name="wrist_roll_link">
    <collision><origin xyz="0.06 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.045" length="0.1"/></geometry></collision>
  </link>
  <link name="gripper_link">
    <collision><origin xyz="-0.07 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.04" length="0.12"/></geometry></collision>
  </link>
  <link name="l_gripper_finger_link">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <link name="r_gripper_finger_link">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>

  <joint name="r_wheel_joint" type="continuous">
    <origin xyz="0.0012 -0.187 0.055" rpy="-6.123E-17 0 0"/>
    <parent link="base_link"/><child link="r_wheel_link"/>
    <axis xyz="0 1 0"/><limit effort="8.85" velocity="17.4"/>
  </joint>
  <joint name="l_wheel_joint" type="continuous">
    <origin xyz="0.0012 0.187 0.055"/>
    <parent link="base_link"/><child link="l_wheel_link"/>
    <axis xyz="0 1 0"/><limit effort="8.85" velocity="17.4"/>
  </joint>
  <joint name="torso_lift_joint" type="prismatic">
    <origin xyz="-0.086875 0 0.37743" rpy="0 0 0.05"/>
    <parent link="base_link"/><child link="torso_lift_link"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.38615" effort="450" velocity="0.1"/>
  </joint>
  <joint name="head_pan_joint" type="revolute">
    <origin xyz="0.053125 0 0.603001"/>
    <parent link="torso_lift_link"/><child link="head_pan_link"/>
    <axis xyz="0 0 1"/><limit lower="-1.57" upper="1.57" effort="0.32" velocity="1.57"/>
  </joint>
  <joint name="head_tilt_joint" type="revolute">
    <origin xyz="0.14253 0 0.057999"/>
    <parent link="head_pan_link"/><child link="head_tilt_link"/>
    <axis xyz="0 1 0"/><limit lower="-0.76" upper="1.45" effort="0.68" velocity="1.57"/>
  </joint>
  <joint name="head_camera_joint" type="fixed">
    <origin xyz="0.055 0 0.0225"/>
    <parent link="head_tilt_link"/><child link="head_camera_link"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0.119525 0 0.34858"/>
    <parent link="torso_lift_link"/><child link="shoulder_pan_link"/>
    <axis xyz="0 0 1"/><limit lower="-1.6056" upper="1.6056" effort="33.82" velocity="1.256"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0.117 0 0.06"/>
    <parent link="shoulder_pan_link"/><child link="shoulder_lift_link"/>
    <axis xyz="0 1 0"/><limit lower="-1.221" upper="1.518" effort="131.76" velocity="1.454"/>
  </joint>
  <joint name="upperarm_roll_joint" type="continuous">
    <origin xyz="0.219 0 0"/>
    <parent link="shoulder_lift_link"/><child link="upperarm_roll_link"/>
    <axis xyz="1 0 0"/><limit effort="76.94" velocity="1.571"/>
  </joint>
  <joint name="elbow_flex_joint" type="revolute">
    <origin xyz="0.133 0 0" rpy="0.1 0 0"/>
    <parent link="upperarm_roll_link"/><child link="elbow_flex_link"/>
    <axis xyz="0 1 0"/><limit lower="-2.251" upper="2.251" effort="66.18" velocity="1.521"/>
  </joint>
  <joint name="forearm_roll_joint" type="continuous">
    <origin xyz="0.197 0 0"/>
    <parent link="elbow_flex_link"/><child link="forearm_roll_link"/>
    <axis xyz="1 0 0"/><limit effort="29.35" velocity="1.571"/>
  </joint>
  <joint name="wrist_flex_joint" type="revolute">
    <origin xyz="0.1245 0 0"/>
    <parent link="forearm_roll_link"/><child link="wrist_flex_link"/>
    <axis xyz="0 1 0"/><limit lower="-2.16" upper="2.16" effort="25.7" velocity="2.268"/>
  </joint>
  <joint name="wrist_roll_joint" type="continuous">
    <origin xyz="0.1385 0 0"/>
    <parent link="wrist_flex_link"/><child link="wrist_roll_link"/>
    <axis xyz="1 0 0"/><limit effort="7.36" velocity="2.268"/>
  </joint>
  <joint name="gripper_axis" type="fixed">
    <origin xyz="0.16645 0 0"/>
    <parent link="wrist_roll_link"/><child link="gripper_link"/>
  </joint>
  <joint name="l_gripper_finger_joint" type="prismatic">
    <origin xyz="0 0.015425 0"/>
    <parent link="gripper_link"/><child link="l_gripper_finger_link"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.05" effort="60" velocity="0.05"/>
  </joint>
  <joint name="r_gripper_finger_joint" type="prismatic">
    <origin xyz="0 -0.015425 0"/>
    <parent link="gripper_link"/><child link="r_gripper_finger_link"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.05" effort="60" velocity="0.05"/>
    <mimic joint="l_gripper_finger_joint" multiplier="1.0" offset="0.0"/>
  </joint>
</robot>
