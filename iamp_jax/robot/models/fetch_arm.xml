<!-- Fetch 7-DOF arm on its torso lift (held fixed at lift 0), authored for iamp-jax from
     the published kinematics (docs/design.md section 6): torso at (-0.086875, 0, 0.37743) from
     base_link; shoulder_pan at (0.119525, 0, 0.34858) on the torso; the next joints along
     x by 0.117 (z +0.06), 0.219, 0.133, 0.197, 0.1245, 0.1385; gripper at 0.16645.
     Axes z, y, x, y, x, y, x. Capsule collision geometry; the gripper frame carries a
     tool capsule (fingers and a carried object: 7 cm along x, radius 4.5 cm).
     Velocity and acceleration limits, in joint order shoulder_pan, shoulder_lift,
     upperarm_roll, elbow_flex, forearm_roll, wrist_flex, wrist_roll, are the MoveIt planning
     limits of fetch_moveit_config/config/joint_limits.yaml (ZebraDevs/fetch_ros;
     docs/design.md section 6):
     velocity 1.256 1.0 1.57 1.5 1.57 2.26 2.26 rad/s, acceleration 1.5 1.0 1.5 1.5 1.5 2.5
     2.5 rad/s^2. The URDF's hard velocity limits (1.256 1.454 1.571 1.521 1.571 2.268 2.268)
     are at or above them. -->
<mujoco model="fetch_arm">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <numeric name="velocity_limits" data="1.256 1.0 1.57 1.5 1.57 2.26 2.26"/>
    <numeric name="acceleration_limits" data="1.5 1.0 1.5 1.5 1.5 2.5 2.5"/>
  </custom>
  <default>
    <geom type="capsule" rgba="0.8 0.8 0.85 1" contype="1" conaffinity="1"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base_geom" type="cylinder" size="0.28 0.18" pos="0 0 0.18" rgba="0.3 0.3 0.3 1"/>
      <body name="torso" pos="-0.086875 0 0.37743">
        <geom name="torso_geom" fromto="0 0 0 0 0 0.35" size="0.12"/>
        <body name="shoulder_pan" pos="0.119525 0 0.34858">
          <joint name="shoulder_pan" type="hinge" axis="0 0 1" range="-1.6056 1.6056"/>
          <geom name="shoulder_pan_geom" fromto="0 0 0 0.117 0 0.06" size="0.06"/>
          <body name="shoulder_lift" pos="0.117 0 0.06">
            <joint name="shoulder_lift" type="hinge" axis="0 1 0" range="-1.221 1.518"/>
            <geom name="shoulder_lift_geom" fromto="0.02 0 0 0.2 0 0" size="0.06"/>
            <body name="upperarm_roll" pos="0.219 0 0">
              <joint name="upperarm_roll" type="hinge" axis="1 0 0" range="-6.2832 6.2832"/>
              <geom name="upperarm_roll_geom" fromto="0 0 0 0.133 0 0" size="0.055"/>
              <body name="elbow_flex" pos="0.133 0 0">
                <joint name="elbow_flex" type="hinge" axis="0 1 0" range="-2.251 2.251"/>
                <geom name="elbow_flex_geom" fromto="0.02 0 0 0.18 0 0" size="0.055"/>
                <body name="forearm_roll" pos="0.197 0 0">
                  <joint name="forearm_roll" type="hinge" axis="1 0 0" range="-6.2832 6.2832"/>
                  <geom name="forearm_roll_geom" fromto="0 0 0 0.1245 0 0" size="0.05"/>
                  <body name="wrist_flex" pos="0.1245 0 0">
                    <joint name="wrist_flex" type="hinge" axis="0 1 0" range="-2.16 2.16"/>
                    <geom name="wrist_flex_geom" fromto="0.01 0 0 0.12 0 0" size="0.05"/>
                    <body name="wrist_roll" pos="0.1385 0 0">
                      <joint name="wrist_roll" type="hinge" axis="1 0 0" range="-6.2832 6.2832"/>
                      <geom name="wrist_roll_geom" fromto="0 0 0 0.12 0 0" size="0.045"/>
                      <body name="gripper" pos="0.16645 0 0">
                        <!-- the fingers and a carried object, as one capsule along the tool axis -->
                        <geom name="tool_geom" fromto="0 0 0 0.07 0 0" size="0.045" rgba="0.35 0.35 0.4 1"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
