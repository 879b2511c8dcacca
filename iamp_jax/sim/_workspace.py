"""The shared table: where the robot picks objects up, where it delivers them, its poses.

World frame as in ``human.synthetic``: the table top is z = 0, the robot's side is near
the origin and the person sits at +x facing -x. The paper's simulated benchmark (VII):
the robot delivers objects "from one position that is far away from the human to target
position closer to the human"; the targets are the arrangement's positions (Fig. 4),
where the person takes them from. Pickups are two rows beside the robot, left of the
robot for grid columns 0-1 and right for columns 2-3, so that every delivery crosses the
space in front of the person.

Robots:
- ``"iiwa14"``: the KUKA LBR iiwa 14 on the table top at the origin (the paper's Table I);
- ``"fetch"``: the Fetch arm (Table II) standing at the table's robot-side edge, its base
  at ``FETCH_BASE`` (the scene's mount: a Fetch on the floor under a 0.74 m table with
  its torso lifted 0.254 m).

The table box the planner avoids is the scene's table top (``Table.for_robot``), so the
planner and MuJoCo see the same table.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .. import robot as robots
from ..human import synthetic
from ._scene import FETCH_BASE, Table

__all__ = ["Workspace", "workspace", "build_scene", "ROBOTS"]

ROBOTS = ("iiwa14", "fetch")

_PICKUP_Y = (-0.52, -0.42, 0.42, 0.52)
_PICKUP_X = (0.17, 0.05)


@dataclass(frozen=True)
class Workspace:
    """Robot, table and the configurations of every pick and place (rad, m)."""

    name: str
    robot: robots.Robot
    task: synthetic.TableTaskConfig
    pickups: np.ndarray
    """(A, 3) where each object starts (on the table top), in ``task.ids`` order."""
    targets: np.ndarray
    """(A, 3) where the robot delivers each object (the arrangement)."""
    q_home: np.ndarray
    """(dof,) the robot's rest configuration."""
    q_pick: np.ndarray
    """(A, dof) flange ``approach`` m above each pickup."""
    q_place: np.ndarray
    """(A, dof) flange ``place_height`` m above each target (the robot releases the object
    from there, clear of the person's resting hands)."""
    table: tuple[np.ndarray, np.ndarray]
    """(4, 4) pose and (3,) half extents of the table box."""
    approach: float
    """Flange height above an object at the pick, m."""
    place_height: float
    """Flange height above a target at the place, m."""

    @property
    def boxes(self):
        """Static obstacles for ``PlanningProblem.create(boxes=...)``."""
        return [self.table]


def _table(robot: str):
    t = Table.for_robot(robot)
    pose = np.eye(4)
    pose[:3, 3] = [np.mean(t.x), np.mean(t.y), -0.5 * t.thickness]
    half = np.array([0.5 * (t.x[1] - t.x[0]), 0.5 * (t.y[1] - t.y[0]), 0.5 * t.thickness])
    return pose, half


@functools.lru_cache(maxsize=16)
def workspace(
    task: synthetic.TableTaskConfig,
    robot: str = "iiwa14",
    approach: float = 0.15,
    place_height: float = 0.30,
) -> Workspace:
    """Build the table-task workspace for an arrangement and a robot (IK of every pose).

    Args:
      task: the synthetic task (its arrangement gives the objects).
      robot: "iiwa14" or "fetch".
      approach: flange height above an object at the pick, m.
      place_height: flange height above a target at the place, m: the targets lie 15-30
        cm in front of the person's resting hands, so a lower place pose would touch
        their spheres.

    Raises:
      ValueError: unknown robot, or a pose that IK cannot reach.
    """
    if robot not in ROBOTS:
        raise ValueError(f"robot must be one of {ROBOTS}, got {robot!r}.")
    if robot == "iiwa14":
        arm = robots.iiwa14()
        home_pos, seed_q = (0.35, 0.0, 0.40), [0, 0.9, 0, -1.4, 0, 0.8, 0]
    else:
        arm = robots.fetch_arm(FETCH_BASE)
        home_pos, seed_q = (0.15, 0.0, 0.35), [0, 0.3, 0, 1.2, 0, 1.0, 0]
    targets = synthetic.arrangement_positions(task)
    pickups = []
    for i in task.ids:
        row, col = divmod(i, 4)
        pickups.append([_PICKUP_X[row], _PICKUP_Y[col], 0.0])
    pickups = np.asarray(pickups)
    ups = {"pick": np.array([0.0, 0.0, approach]), "place": np.array([0.0, 0.0, place_height])}
    home = robots.ik(arm, np.asarray(home_pos), q_init=seed_q, n_seeds=32, iters=100)
    if not bool(home.success):
        raise ValueError(f"{robot}: IK cannot reach the home position {home_pos}.")
    q_home = np.asarray(home.q, np.float64)
    out = {}
    for name, pts in (("pick", pickups), ("place", targets)):
        up = ups[name]
        res = robots.ik(arm, pts + up, q_init=q_home, n_seeds=32, iters=100)
        bad = np.flatnonzero(~np.asarray(res.success))
        if bad.size:
            raise ValueError(
                f"{robot}: IK cannot reach the {name} pose of object {task.ids[bad[0]]} at "
                f"{(pts + up)[bad[0]].round(3).tolist()}; move the object or the robot."
            )
        out[name] = np.asarray(res.q, np.float64)
    return Workspace(
        name=robot,
        robot=arm,
        task=task,
        pickups=pickups,
        targets=targets,
        q_home=q_home,
        q_pick=out["pick"],
        q_place=out["place"],
        table=_table(robot),
        approach=approach,
        place_height=place_height,
    )


def build_scene(ws: Workspace, mode: str = "kinematic"):
    """The MuJoCo scene of a workspace: its robot, table, objects at the pickups and the
    delivery targets as markers."""
    from ._scene import Scene

    return Scene.build(robot=ws.name, objects=ws.pickups, targets=ws.targets, mode=mode)
