<?xml version="1.0"?>
<!-- The bundled iiwa14 kinematics (docs/design.md section 6) as a URDF, for the from_urdf
     vs from_mjcf agreement test: J2 at z 0.36, J4 +0.42, J6 +0.40, flange +0.126; axes z y z -y z y z.
     Collision geometry as cylinders and spheres. -->
<robot name="iiwa14_urdf">
  <link name="base"><collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.1" length="0.1"/></geometry></collision></link>
  <link name="link1"><collision><origin xyz="0 0 0.21"/><geometry><cylinder radius="0.075" length="0.18"/></geometry></collision></link>
  <link name="link2"><collision><geometry><sphere radius="0.08"/></geometry></collision></link>
  <link name="link3"><collision><origin xyz="0 0 0.215"/><geometry><cylinder radius="0.07" length="0.23"/></geometry></collision></link>
  <link name="link4"><collision><geometry><sphere radius="0.075"/></geometry></collision></link>
  <link name="link5"><collision><origin xyz="0 0 0.205"/><geometry><box size="0.12 0.12 0.21"/></geometry></collision></link>
  <link name="link6"><collision><geometry><sphere radius="0.07"/></geometry></collision></link>
  <link name="link7"><collision><origin xyz="0 0 0.065"/><geometry><cylinder radius="0.05" length="0.07"/></geometry></collision></link>
  <link name="flange"/>
  <joint name="a1" type="revolute"><parent link="base"/><child link="link1"/><axis xyz="0 0 1"/><limit lower="-2.9671" upper="2.9671" velocity="1.4835" effort="300"/></joint>
  <joint name="a2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0.36"/><axis xyz="0 1 0"/><limit lower="-2.0944" upper="2.0944" velocity="1.4835" effort="300"/></joint>
  <joint name="a3" type="revolute"><parent link="link2"/><child link="link3"/><axis xyz="0 0 1"/><limit lower="-2.9671" upper="2.9671" velocity="1.7453" effort="300"/></joint>
  <joint name="a4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0 0 0.42"/><axis xyz="0 -1 0"/><limit lower="-2.0944" upper="2.0944" velocity="1.3090" effort="300"/></joint>
  <joint name="a5" type="revolute"><parent link="link4"/><child link="link5"/><axis xyz="0 0 1"/><limit lower="-2.9671" upper="2.9671" velocity="2.2689" effort="300"/></joint>
  <joint name="a6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="0 0 0.40"/><axis xyz="0 1 0"/><limit lower="-2.0944" upper="2.0944" velocity="2.3562" effort="300"/></joint>
  <joint name="a7" type="revolute"><parent link="link6"/><child link="link7"/><axis xyz="0 0 1"/><limit lower="-3.0543" upper="3.0543" velocity="2.3562" effort="300"/></joint>
  <joint name="flange_joint" type="fixed"><parent link="link7"/><child link="flange"/><origin xyz="0 0 0.126"/></joint>
</robot>
