"""Robot models: kinematics compiled from MJCF into unrolled JAX (DESIGN.md 5.8).

Bundled models: ``iiwa14()`` (KUKA LBR iiwa 14 R820) and ``fetch_arm()`` (Fetch 7-DOF arm).
Collision spheres, URDF loading and IK arrive with the planner issue.
"""

from ._robot import Robot as Robot
from ._robot import fetch_arm as fetch_arm
from ._robot import iiwa14 as iiwa14

__all__ = ["Robot", "iiwa14", "fetch_arm"]
