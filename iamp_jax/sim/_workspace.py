"""The shared table: where the robot picks objects up, where it delivers them, its poses.

World frame as in ``human.synthetic``: the table top is z = 0, the robot's side is near
the origin and the person sits at +x facing -x. The paper's simulated benchmark (VII):
the robot delivers objects "from one position that is far away from the human to target
position closer to the human"; the targets are the arrangement's positions (Fig. 4),
where the person takes them from. Pickups are two rows beside the robot, left of the
robot for grid columns 0-1 and right for columns 2-3, so that every delivery comes in
across the space where the person carries what they took to their bin
(``human.synthetic.TableTaskConfig.bins``). They lie close enough (``PICKUP_X``,
``PICKUP_Y``) for a fetch to take about 4.5 s, so the robot's next delivery arrives
while the person still carries the last one (docs/closed-loop.md, "The scene").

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

import jax
import jax.numpy as jnp
import numpy as np

from .. import robot as robots
from ..human import synthetic
from ._scene import FETCH_BASE, Table

__all__ = ["Workspace", "workspace", "build_scene", "ROBOTS", "TOOL_DOWN"]

ROBOTS = ("iiwa14", "fetch")

TOOL_DOWN = {"iiwa14": np.diag([-1.0, 1.0, -1.0]), "fetch": None}
"""Flange orientation at picks and places (before the yaw towards the pose): the iiwa's
tool axis (the flange's z) pointing straight down. The Fetch, reaching from the table's
edge, cannot point its gripper straight down over the targets (its wrist would have to
be 0.93 m out, past the 0.79 m it reaches), so its picks and places fix the position
only (the tool then points forward and some 55 degrees down)."""

PICKUP_Y = (-0.32, -0.26, 0.26, 0.32)
"""m: the pickups' y for grid columns 0-3 (left of the robot for columns 0-1)."""
PICKUP_X = (0.32, 0.26)
"""m: the pickups' x for grid rows 0-1. Pickups further out (x 0.05-0.17, y +-0.42-0.52)
turned the base 1.0-1.3 rad per move, and the next delivery came after the person had
carried the last one away (docs/closed-loop.md, "The scene")."""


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


def _ik(arm, robot: str, points, q_init):
    """IK of flange ``points`` (N, 3): with the tool pointing down (``TOOL_DOWN``) where
    the robot has such a pose, position only (near ``q_init``) otherwise.

    Tool-down poses start from ``_planar_seeds``, the elbow-up arm in the vertical plane
    through the point, and are turned about the vertical to face away from the base, or
    by a half or quarter turn more where the seven joints' limits leave that yaw out of
    reach. Random IK seeds would solve them too, but on other branches: a flipped
    shoulder that takes 10 s to reach from the next pose."""
    if TOOL_DOWN[robot] is None:
        return robots.ik(arm, points, q_init=q_init, n_seeds=32, iters=100)
    base = np.asarray(arm.base, np.float64)[:3, 3]
    yaw = np.arctan2(points[:, 1] - base[1], points[:, 0] - base[0])
    seeds = _planar_seeds(arm, points, yaw)
    best = None
    for turn in (0.0, np.pi, 0.5 * np.pi, -0.5 * np.pi):
        rot = _tilted(arm, points, _rz(yaw + turn) @ TOOL_DOWN[robot])
        res = [robots.ik(arm, p, R, q_init=q, n_seeds=1, iters=200)
               for p, R, q in zip(points, rot, seeds)]  # fmt: skip
        res = jax.tree_util.tree_map(lambda *x: np.stack(x), *res)
        if best is None:
            best = res
        else:  # keep the solved targets, take this turn's where it solves the rest
            take = np.asarray(res.success) & ~np.asarray(best.success)
            best = jax.tree_util.tree_map(functools.partial(_where, take), best, res)
        if bool(np.all(best.success)):
            break
    return best


def _where(take, a, b):
    """Rows of b where ``take`` (N,), of a elsewhere."""
    return np.where(take.reshape((-1,) + (1,) * (np.ndim(a) - 1)), b, a)


def _rz(a):
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _ry(a):
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2
    )


SHOULDER_TO_WRIST_MIN = 0.44
"""m: the least shoulder (J2) to wrist (J6) distance of a tool-down pose. With a4 at its
120 degree limit the iiwa's shoulder-to-wrist distance cannot fall below 0.41 m; 2x4's
back row (0.40 m from the base) asks for 0.409 m with the tool vertical."""


def _tilted(arm, points, rot) -> np.ndarray:
    """(N, 3, 3): the tool-down flange orientations ``rot`` (N, 3, 3) over ``points``
    (N, 3), each turned about its flange's y axis by the least angle (2.5 degree steps,
    up to 30, either way) that puts the wrist ``SHOULDER_TO_WRIST_MIN`` from the
    shoulder (J2): a tool tilted towards the base holds the wrist further out."""
    local = np.asarray(arm.local, np.float64)
    shoulder_z = float(local[2, 2, 3])  # J2's height above the base
    flange = float(np.linalg.norm(local[-1, :3, 3]))  # J6/J7 to the flange
    out = rot.copy()
    for i, (p, R) in enumerate(zip(points, rot)):
        for a in np.deg2rad(np.arange(0.0, 30.1, 2.5)):
            cands = [R @ _ry(np.asarray(x)) for x in (a, -a)]
            dist = []
            for Rt in cands:
                wrist = p - flange * Rt[:, 2]
                dist.append(np.hypot(np.hypot(wrist[0], wrist[1]), wrist[2] - shoulder_z))
            if max(dist) >= SHOULDER_TO_WRIST_MIN:
                out[i] = cands[int(np.argmax(dist))]
                break
    return out


def _planar_seeds(arm, points, yaw) -> np.ndarray:
    """(N, dof) IK seeds for tool-down flange ``points`` (N, 3) of an iiwa-like arm: the
    base joint at ``yaw`` (N,), the three roll joints at 0, and the three pitch joints
    from a grid (0.1 rad within the limits), the one whose flange lies nearest the point
    with the tool axis nearest straight down."""
    lo, hi = np.asarray(arm.q_limits, np.float64).T
    g = [np.arange(lo[j] + 0.05, hi[j], 0.1) for j in (1, 3, 5)]
    a2, a4, a6 = (x.ravel() for x in np.meshgrid(*g, indexing="ij"))
    out = []
    for p, y in zip(points, yaw):
        q = np.zeros((a2.size, arm.dof))
        q[:, 0], q[:, 1], q[:, 3], q[:, 5] = y, a2, a4, a6
        F = np.asarray(arm.fk(jnp.asarray(q, jnp.float32))[:, -1])
        err = np.linalg.norm(F[:, :3, 3] - p, axis=1) + 0.3 * (1.0 + F[:, 2, 2])
        out.append(q[int(np.argmin(err))])
    return np.asarray(out)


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
    place_height: float = 0.15,
) -> Workspace:
    """Build the table-task workspace for an arrangement and a robot (IK of every pose).

    Args:
      task: the synthetic task (its arrangement gives the objects).
      robot: "iiwa14" or "fetch".
      approach: flange height above an object at the pick, m.
      place_height: flange height above a target at the place, m: the robot delivers at
        the table (the tool capsule's tip, 11.5 cm past the flange, 3.5 cm above the
        table top), where the person will reach for the object (paper VII).

    The iiwa's picks and places hold the tool axis vertical, pointing down
    (``TOOL_DOWN``), so the tool capsule (gripper and carried object) hangs below the
    flange there.

    Raises:
      ValueError: unknown robot, or a pose that IK cannot reach.
    """
    if robot not in ROBOTS:
        raise ValueError(f"robot must be one of {ROBOTS}, got {robot!r}.")
    if robot == "iiwa14":
        arm = robots.iiwa14()
        home_pos, seed_q = (0.30, 0.0, 0.60), [0, 0.4, 0, -1.7, 0, 1.0, 0]
    else:
        arm = robots.fetch_arm(FETCH_BASE)
        home_pos, seed_q = (0.15, 0.0, 0.35), [0, 0.3, 0, 1.2, 0, 1.0, 0]
    targets = synthetic.arrangement_positions(task)
    pickups = []
    for i in task.ids:
        row, col = divmod(i, 4)
        pickups.append([PICKUP_X[row], PICKUP_Y[col], 0.0])
    pickups = np.asarray(pickups)
    ups = {"pick": np.array([0.0, 0.0, approach]), "place": np.array([0.0, 0.0, place_height])}
    home = _ik(arm, robot, np.asarray(home_pos)[None], seed_q)
    if not bool(home.success[0]):
        raise ValueError(f"{robot}: IK cannot reach the home position {home_pos}.")
    q_home = np.asarray(home.q[0], np.float64)
    out = {}
    for name, pts in (("pick", pickups), ("place", targets)):
        res = _ik(arm, robot, pts + ups[name], q_home)
        bad = np.flatnonzero(~np.asarray(res.success))
        if bad.size:
            raise ValueError(
                f"{robot}: IK cannot reach the {name} pose of object {task.ids[bad[0]]} at "
                f"{(pts + ups[name])[bad[0]].round(3).tolist()}; move the object or the robot."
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
