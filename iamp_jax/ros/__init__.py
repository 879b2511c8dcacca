"""Trajectories out to ROS and skeleton frames in from it.

- ``JointTrajectory`` (``PlanResult.to_joint_trajectory(robot)``): the fields of
  ``trajectory_msgs/msg/JointTrajectory``, saved and loaded as JSON;
- ``write_bag`` / ``read_trajectories`` / ``read_skeleton``: rosbag2 folders of planned
  trajectories and skeleton frames (``geometry_msgs/msg/PoseArray``, the convention in
  ``_bag``), with the pure-Python ``rosbags`` package (``pip install 'iamp-jax[ros]'``).
"""

from ._bag import SKELETON_TOPIC as SKELETON_TOPIC
from ._bag import TRAJECTORY_TOPIC as TRAJECTORY_TOPIC
from ._bag import bag_topics as bag_topics
from ._bag import is_bag as is_bag
from ._bag import read_skeleton as read_skeleton
from ._bag import read_trajectories as read_trajectories
from ._bag import write_bag as write_bag
from ._trajectory import JointTrajectory as JointTrajectory
from ._trajectory import JointTrajectoryPoint as JointTrajectoryPoint

__all__ = [
    "JointTrajectory",
    "JointTrajectoryPoint",
    "write_bag",
    "read_trajectories",
    "read_skeleton",
    "bag_topics",
    "is_bag",
    "TRAJECTORY_TOPIC",
    "SKELETON_TOPIC",
]
