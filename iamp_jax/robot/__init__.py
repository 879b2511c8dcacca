"""Robot models: kinematics compiled from MJCF or URDF into unrolled JAX (docs/design.md §5.8).

Bundled models: ``iiwa14()`` (KUKA LBR iiwa 14 R820) and ``fetch_arm()`` (Fetch 7-DOF arm).
Collision spheres come from the model's geometry (``_spheres``: exact chains for capsules
and cylinders, a medial-axis cover for boxes and meshes); ``ik`` is batched multi-seed IK.
"""

from ._ik import IKResult as IKResult
from ._ik import ik as ik
from ._robot import Robot as Robot
from ._robot import fetch_arm as fetch_arm
from ._robot import iiwa14 as iiwa14
from ._spheres import Shape as Shape
from ._spheres import chain_cover as chain_cover
from ._spheres import coverage_report as coverage_report
from ._spheres import medial_cover as medial_cover

__all__ = [
    "Robot",
    "iiwa14",
    "fetch_arm",
    "ik",
    "IKResult",
    "Shape",
    "chain_cover",
    "medial_cover",
    "coverage_report",
]
