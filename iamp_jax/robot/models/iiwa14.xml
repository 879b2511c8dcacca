<!-- KUKA LBR iiwa 14 R820, authored for iamp-jax from the published kinematics
     (docs/design.md section 6): joint frames on the axes, J2 at z 0.36, J4 +0.42, J6 +0.40, flange
     +0.126 past J7; axes z, y, z, -y, z, y, z. Capsule collision geometry; the flange
     carries a tool capsule (a gripper and the object it holds: 7 cm along the tool axis,
     radius 4.5 cm, so its tip is 11.5 cm past the flange). -->
<mujoco model="iiwa14">
  <compiler angle="degree" autolimits="true"/>
  <custom>
    <numeric name="velocity_limits" data="1.4835 1.4835 1.7453 1.3090 2.2689 2.3562 2.3562"/>
    <numeric name="acceleration_limits" data="8.57 8.57 8.74 11.36 12.23 15.72 15.72"/>
  </custom>
  <default>
    <geom type="capsule" rgba="0.9 0.5 0.1 1" contype="1" conaffinity="1"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base_geom" type="cylinder" size="0.1 0.05" pos="0 0 0.05" rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0 0 0">
        <joint name="a1" type="hinge" axis="0 0 1" range="-170 170"/>
        <geom name="link1_geom" fromto="0 0 0.12 0 0 0.30" size="0.075"/>
        <body name="link2" pos="0 0 0.36">
          <joint name="a2" type="hinge" axis="0 1 0" range="-120 120"/>
          <geom name="link2_geom" fromto="0 -0.03 0 0 0.03 0" size="0.08"/>
          <body name="link3" pos="0 0 0">
            <joint name="a3" type="hinge" axis="0 0 1" range="-170 170"/>
            <geom name="link3_geom" fromto="0 0 0.10 0 0 0.33" size="0.07"/>
            <body name="link4" pos="0 0 0.42">
              <joint name="a4" type="hinge" axis="0 -1 0" range="-120 120"/>
              <geom name="link4_geom" fromto="0 -0.03 0 0 0.03 0" size="0.075"/>
              <body name="link5" pos="0 0 0">
                <joint name="a5" type="hinge" axis="0 0 1" range="-170 170"/>
                <geom name="link5_geom" fromto="0 0 0.10 0 0 0.31" size="0.065"/>
                <body name="link6" pos="0 0 0.40">
                  <joint name="a6" type="hinge" axis="0 1 0" range="-120 120"/>
                  <geom name="link6_geom" fromto="0 -0.03 0 0 0.03 0" size="0.07"/>
                  <body name="link7" pos="0 0 0">
                    <joint name="a7" type="hinge" axis="0 0 1" range="-175 175"/>
                    <geom name="link7_geom" fromto="0 0 0.03 0 0 0.10" size="0.05"/>
                    <body name="flange" pos="0 0 0.126">
                      <!-- the gripper and a carried object, as one capsule along the tool axis -->
                      <geom name="tool_geom" fromto="0 0 0 0 0 0.07" size="0.045" rgba="0.35 0.35 0.4 1"/>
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
