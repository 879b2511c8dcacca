"""A ready-made planning problem: the iiwa sweeps across a table while a forearm blocks it.

Used by the README, the tests and the benchmarks. The robot moves its wrist from one side
of the table to the other (joint 1 from -1 to +1 rad). A person's forearm reaches in from
+x and rests, with Gaussian uncertainty, on the straight line's midpoint, so the straight
line is infeasible and the planner must go over or around the arm.
"""

from __future__ import annotations

import jax
import numpy as np

from ..robot import Robot, iiwa14
from ._human import HumanSpheres
from ._problem import CostWeights, PlanningProblem

__all__ = ["crossing_problem", "Q_LEFT", "Q_RIGHT"]

Q_LEFT = np.array([-1.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
Q_RIGHT = np.array([1.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


def crossing_problem(
    robot: Robot | None = None,
    *,
    n_waypoints: int = 24,
    duration: float = 3.0,
    delta: float = 0.95,
    sigma: float = 0.03,
    n_actions: int = 1,
    n_spheres: int = 5,
    seed: int = 0,
    weights: CostWeights | None = None,
) -> PlanningProblem:
    """The crossing problem.

    Args:
      robot: default the bundled iiwa14 (base at the origin, table top at z = 0).
      n_waypoints, duration: the trajectory.
      delta: confidence level.
      sigma: per-axis standard deviation of the forearm's sphere centres, m.
      n_actions: action hypotheses; hypothesis c shifts the forearm 8 cm along y per step
        away from the first (weights decrease geometrically), as a predictor would when
        unsure which object the person reaches for.
      n_spheres: spheres along the forearm (radius 6 cm).
      seed: random milestones.
    """
    robot = robot or iiwa14()
    line = np.linspace(Q_LEFT, Q_RIGHT, n_waypoints)
    mid = np.asarray(robot.flange(jax.numpy.asarray(line[n_waypoints // 2], np.float32)))[:3, 3]
    hand = mid - np.array([0.0, 0.0, 0.08])
    u = np.linspace(0.0, 1.0, n_spheres)[:, None]
    arm = hand + u * np.array([0.35, 0.0, -0.05])  # forearm from the hand towards the elbow
    w = 0.5 ** np.arange(n_actions)
    w = w / w.sum()
    means = np.stack([arm + [0.0, 0.08 * c, 0.0] for c in range(n_actions)])  # (A, H, 3)
    human = HumanSpheres(
        weights=w,
        means=np.broadcast_to(means[:, None], (n_actions, n_waypoints, n_spheres, 3)),
        covs=np.full((n_actions, n_waypoints, n_spheres, 3), sigma**2),
        radii=np.full(n_spheres, 0.06),
    )
    table_pose = np.eye(4)
    table_pose[:3, 3] = [0.45, 0.0, -0.01]  # top at z = 0
    table = (table_pose, [0.9, 0.9, 0.01])
    return PlanningProblem.create(
        robot,
        Q_LEFT,
        Q_RIGHT,
        n_waypoints=n_waypoints,
        duration=duration,
        human=human,
        delta=delta,
        boxes=[table],
        seed=seed,
        weights=weights,
    )
