"""A planned trajectory as the fields of ROS ``trajectory_msgs/msg/JointTrajectory``.

``JointTrajectory.from_plan(result, robot)`` (or ``PlanResult.to_joint_trajectory``) takes
the plan's waypoints and gives, per waypoint, the positions (rad), velocities (rad/s) and
accelerations (rad/s^2) of the motion the closed loop executes through them: the C^4
quintic spline of ``sim._track`` from the given start velocity and acceleration (default:
from rest) to rest at the last waypoint. ``time_from_start`` counts from the first
waypoint, whose time is the header stamp (``stamp_sec``, ``stamp_nanosec``).

The dataclasses hold plain Python tuples and numbers, so they compare exactly, save to
JSON (``save``/``load``, ``to_json``/``from_json``) without loss, and need no ROS
install; ``iamp_jax.ros.write_bag`` writes them into a rosbag2.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["JointTrajectory", "JointTrajectoryPoint", "split_time", "join_time"]

FORMAT = "iamp-jax/JointTrajectory/1"
"""The ``format`` entry of the JSON file ``JointTrajectory.save`` writes."""


def split_time(t_s: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time ``t_s`` >= 0 in seconds (ROS ``builtin_interfaces``
    Duration/Time), rounded to the nanosecond."""
    if not np.isfinite(t_s) or t_s < 0:
        raise ValueError(f"a ROS time must be finite and >= 0 s, got {t_s}.")
    sec, nanosec = divmod(int(round(float(t_s) * 1e9)), 10**9)
    return int(sec), int(nanosec)


def join_time(sec: int, nanosec: int) -> float:
    """Seconds of a ``(sec, nanosec)`` pair."""
    return sec + nanosec * 1e-9


@dataclass(frozen=True)
class JointTrajectoryPoint:
    """One ``trajectory_msgs/msg/JointTrajectoryPoint`` (no ``effort``: the planner gives
    none)."""

    positions: tuple[float, ...]
    """(dof,) joint positions, rad (m for prismatic joints)."""
    velocities: tuple[float, ...]
    """(dof,) joint velocities, rad/s."""
    accelerations: tuple[float, ...]
    """(dof,) joint accelerations, rad/s^2."""
    sec: int
    """``time_from_start.sec``: whole seconds since the first point."""
    nanosec: int
    """``time_from_start.nanosec``: the rest, ns (0 <= nanosec < 1e9)."""

    @property
    def time_from_start(self) -> float:
        """Seconds since the first point."""
        return join_time(self.sec, self.nanosec)


@dataclass(frozen=True)
class JointTrajectory:
    """The fields of ``trajectory_msgs/msg/JointTrajectory``."""

    joint_names: tuple[str, ...]
    """The robot's joint names, in the order of every point's values."""
    points: tuple[JointTrajectoryPoint, ...]
    """The waypoints, ``time_from_start`` increasing."""
    frame_id: str = ""
    """``header.frame_id`` (ROS leaves it empty for joint trajectories)."""
    stamp_sec: int = 0
    """``header.stamp.sec``: the plan time of the first point, whole seconds."""
    stamp_nanosec: int = 0
    """``header.stamp.nanosec``."""

    def __post_init__(self):
        dof = len(self.joint_names)
        if not dof:
            raise ValueError("a joint trajectory needs joint names (the robot's joint_names).")
        for i, p in enumerate(self.points):
            for name in ("positions", "velocities", "accelerations"):
                if len(getattr(p, name)) != dof:
                    raise ValueError(
                        f"point {i} holds {len(getattr(p, name))} {name} for {dof} joints."
                    )

    @classmethod
    def from_plan(
        cls, result, robot, start_velocity=None, start_acceleration=None, frame_id: str = ""
    ) -> JointTrajectory:
        """The trajectory of one plan (module docstring).

        Args:
          result: a ``planner.PlanResult`` of one problem (``trajectory`` (T, dof) rad,
            ``times`` (T,) s).
          robot: the ``robot.Robot`` it was planned for (its ``joint_names``).
          start_velocity: (dof,) rad/s at the first waypoint (default 0: from rest).
          start_acceleration: (dof,) rad/s^2 at the first waypoint (default 0).
          frame_id: the header's frame.
        """
        from ..sim._track import quintic_spline

        q = np.asarray(result.trajectory, np.float64)
        t = np.asarray(result.times, np.float64)
        names = tuple(robot.joint_names)
        if q.ndim != 2:
            raise ValueError(
                f"to_joint_trajectory takes the result of one problem (trajectory (T, dof)), "
                f"got shape {q.shape}; index a batched result first."
            )
        if q.shape[1] != len(names):
            raise ValueError(
                f"the plan has {q.shape[1]} joints but robot {getattr(robot, 'name', '')!r} "
                f"names {len(names)}; pass the robot the plan was made for."
            )
        if t.shape != (len(q),) or len(q) < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("the plan's times must be (T,), T >= 2, strictly increasing.")
        zeros = np.zeros(q.shape[1])
        qd0 = zeros if start_velocity is None else np.asarray(start_velocity, np.float64)
        qdd0 = zeros if start_acceleration is None else np.asarray(start_acceleration, np.float64)
        spline = quintic_spline(t, q, qd0, qdd0)
        # the knots are the pieces' starts (and the last one's end): each piece at its own
        # start, the first waypoint exactly its start state, the last at rest
        qd = np.vstack([qd0[None], spline.coeffs[1:, 1], zeros[None]])
        qdd = np.vstack([qdd0[None], 2.0 * spline.coeffs[1:, 2], zeros[None]])
        points = tuple(
            JointTrajectoryPoint(
                tuple(map(float, q[i])),
                tuple(map(float, qd[i])),
                tuple(map(float, qdd[i])),
                *split_time(t[i] - t[0]),
            )  # fmt: skip
            for i in range(len(q))
        )
        return cls(names, points, frame_id, *split_time(max(float(t[0]), 0.0)))

    @property
    def times(self) -> np.ndarray:
        """(T,) ``time_from_start`` of every point, s."""
        return np.array([p.time_from_start for p in self.points])

    def array(self, field: str = "positions") -> np.ndarray:
        """(T, dof) one field of every point ("positions", "velocities" or
        "accelerations")."""
        if field not in ("positions", "velocities", "accelerations"):
            raise ValueError(
                f"field must be 'positions', 'velocities' or 'accelerations', got {field!r}."
            )
        return np.array([getattr(p, field) for p in self.points], np.float64)

    def to_json(self) -> dict:
        """A JSON-ready dict, the ROS message's layout."""
        return dict(
            format=FORMAT,
            header=dict(frame_id=self.frame_id,
                        stamp=dict(sec=self.stamp_sec, nanosec=self.stamp_nanosec)),
            joint_names=list(self.joint_names),
            points=[
                dict(positions=list(p.positions), velocities=list(p.velocities),
                     accelerations=list(p.accelerations), effort=[],
                     time_from_start=dict(sec=p.sec, nanosec=p.nanosec))
                for p in self.points
            ],
        )  # fmt: skip

    @classmethod
    def from_json(cls, d: dict) -> JointTrajectory:
        """The inverse of ``to_json``."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(
                f"not a joint trajectory written by JointTrajectory.to_json (format {FORMAT!r})."
            )
        points = tuple(
            JointTrajectoryPoint(
                tuple(map(float, p["positions"])),
                tuple(map(float, p["velocities"])),
                tuple(map(float, p["accelerations"])),
                int(p["time_from_start"]["sec"]),
                int(p["time_from_start"]["nanosec"]),
            )  # fmt: skip
            for p in d["points"]
        )
        h = d["header"]
        return cls(
            tuple(d["joint_names"]), points, str(h["frame_id"]),
            int(h["stamp"]["sec"]), int(h["stamp"]["nanosec"]),
        )  # fmt: skip

    def save(self, path) -> Path:
        """Write ``to_json`` to the file ``path`` (floats as their shortest exact repr)."""
        path = Path(path)
        path.write_text(json.dumps(self.to_json(), indent=1))
        return path

    @classmethod
    def load(cls, path) -> JointTrajectory:
        """Read a file written by ``save``."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no such file: {path}")
        try:
            d = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{path} is not JSON ({e}).") from None
        return cls.from_json(d)
