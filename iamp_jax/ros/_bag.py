"""rosbag2 files of planned trajectories and skeleton frames (the pure-Python ``rosbags``
package, extra ``[ros]``; no ROS install needed).

Messages (ROS 2 Humble definitions, CDR, sqlite3 storage):

- planned trajectories: ``trajectory_msgs/msg/JointTrajectory`` on ``TRAJECTORY_TOPIC``
  (``JointTrajectory``'s fields; the bag time of each is its header stamp);
- skeleton frames: ``geometry_msgs/msg/PoseArray`` on ``SKELETON_TOPIC``, one message per
  frame. The convention:

  * ``poses[j].position`` is joint j in metres in the world frame, the joints in the
    skeleton's order (``Skeleton.joints``); a reader whose bag holds another order names
    it (``joint_order``: the bag's joint names, pose by pose);
  * an untracked joint has NaN coordinates and an all-zero orientation; a tracked one
    the identity orientation (w = 1);
  * ``header.frame_id`` is the world frame's name, ``header.stamp`` the frame's time
    (the frame rate is read from the stamps);
  * the frame's action label (an int, ``Demonstration.labels``) rides on
    ``<topic>/action`` as ``std_msgs/msg/Int32`` with the same stamp; a bag without that
    topic reads as label 0 throughout (recorded tracking to replay, not to train on).

``read_skeleton`` returns a ``Demonstration``, so ``human.load_database`` (and ``iamp
train`` / ``iamp evaluate``) read a rosbag2 folder as one demonstration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._trajectory import JointTrajectory, JointTrajectoryPoint, split_time

__all__ = [
    "write_bag",
    "read_trajectories",
    "read_skeleton",
    "bag_topics",
    "is_bag",
    "TRAJECTORY_TOPIC",
    "SKELETON_TOPIC",
]

TRAJECTORY_TOPIC = "/planned_trajectory"
"""The default topic of planned trajectories."""
SKELETON_TOPIC = "/skeleton"
"""The default topic of skeleton frames (``<topic>/action``: their labels)."""

_JT = "trajectory_msgs/msg/JointTrajectory"
_POSES = "geometry_msgs/msg/PoseArray"
_INT = "std_msgs/msg/Int32"


def _rosbags():
    try:
        from rosbags.rosbag2 import Reader, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:  # pragma: no cover - the extra is missing
        raise ImportError(
            "rosbag2 files need the rosbags package: pip install 'iamp-jax[ros]'."
        ) from e
    return Reader, Writer, get_typestore(Stores.ROS2_HUMBLE)


def is_bag(path) -> bool:
    """Whether ``path`` is a rosbag2 folder (it holds ``metadata.yaml``)."""
    p = Path(path)
    return p.is_dir() and (p / "metadata.yaml").is_file()


def _stamp_ns(sec: int, nanosec: int) -> int:
    return int(sec) * 10**9 + int(nanosec)


def _trajectory_msg(ts, traj: JointTrajectory):
    T = ts.types
    Time, Duration = T["builtin_interfaces/msg/Time"], T["builtin_interfaces/msg/Duration"]
    Point = T["trajectory_msgs/msg/JointTrajectoryPoint"]
    points = [
        Point(
            positions=np.asarray(p.positions, np.float64),
            velocities=np.asarray(p.velocities, np.float64),
            accelerations=np.asarray(p.accelerations, np.float64),
            effort=np.zeros(0, np.float64),
            time_from_start=Duration(sec=p.sec, nanosec=p.nanosec),
        )
        for p in traj.points
    ]
    header = T["std_msgs/msg/Header"](
        stamp=Time(sec=traj.stamp_sec, nanosec=traj.stamp_nanosec), frame_id=traj.frame_id
    )
    return T[_JT](header=header, joint_names=list(traj.joint_names), points=points)


def _skeleton_msgs(ts, demo, frame_id: str, t0_s: float):
    T = ts.types
    Pose, Point, Quat = (
        T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    )  # fmt: skip
    for t in range(demo.n_frames):
        sec, nanosec = split_time(t0_s + t / demo.fps)
        poses = []
        for j in range(demo.n_joints):
            ok = bool(demo.valid[t, j])
            x, y, z = (float(v) for v in demo.positions[t, j]) if ok else (np.nan,) * 3
            w = 1.0 if ok else 0.0
            poses.append(
                Pose(position=Point(x=x, y=y, z=z), orientation=Quat(x=0.0, y=0.0, z=0.0, w=w))
            )
        header = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
        )
        yield (
            _stamp_ns(sec, nanosec),
            T[_POSES](header=header, poses=poses),
            T[_INT](data=int(demo.labels[t])),
        )


def write_bag(
    path,
    trajectories=(),
    demonstration=None,
    *,
    trajectory_topic: str = TRAJECTORY_TOPIC,
    skeleton_topic: str = SKELETON_TOPIC,
    frame_id: str = "world",
    start_s: float = 0.0,
) -> Path:
    """Write a rosbag2 folder of planned trajectories and/or skeleton frames.

    Args:
      path: the bag folder to create (it must not exist).
      trajectories: ``JointTrajectory`` values, each written at its header stamp.
      demonstration: a ``human.Demonstration`` whose frames go to ``skeleton_topic`` (as
        ``PoseArray``, module docstring), frame t at ``start_s + t / fps`` s, with its
        labels on ``<skeleton_topic>/action``.
      trajectory_topic: the trajectories' topic.
      skeleton_topic: the skeleton frames' topic.
      frame_id: the skeleton frames' world frame.
      start_s: the time of the first skeleton frame, s.

    Returns:
      The folder.
    """
    _, Writer, ts = _rosbags()
    path = Path(path)
    if path.exists():
        raise ValueError(f"{path} exists; rosbag2 writes a new folder, so give a fresh path.")
    trajectories = list(trajectories)
    if not trajectories and demonstration is None:
        raise ValueError("nothing to write: give trajectories and/or a demonstration.")
    for tr in trajectories:
        if not isinstance(tr, JointTrajectory):
            raise ValueError(
                f"trajectories must be JointTrajectory values (PlanResult.to_joint_trajectory), "
                f"got {type(tr).__name__}."
            )
    with Writer(path, version=8) as w:
        if trajectories:
            conn = w.add_connection(trajectory_topic, _JT, typestore=ts)
            for tr in trajectories:
                raw = ts.serialize_cdr(_trajectory_msg(ts, tr), _JT)
                w.write(conn, _stamp_ns(tr.stamp_sec, tr.stamp_nanosec), raw)
        if demonstration is not None:
            c_pose = w.add_connection(skeleton_topic, _POSES, typestore=ts)
            c_lab = w.add_connection(f"{skeleton_topic}/action", _INT, typestore=ts)
            for ns, poses, label in _skeleton_msgs(ts, demonstration, frame_id, start_s):
                w.write(c_pose, ns, ts.serialize_cdr(poses, _POSES))
                w.write(c_lab, ns, ts.serialize_cdr(label, _INT))
    return path


def bag_topics(path) -> dict:
    """``{topic: message type}`` of a rosbag2 folder."""
    Reader, _, _ = _rosbags()
    path = _bag(path)
    with Reader(path) as r:
        return {c.topic: c.msgtype for c in r.connections}


def _bag(path) -> Path:
    path = Path(path)
    if not is_bag(path):
        raise ValueError(f"{path} is not a rosbag2 folder (no metadata.yaml in it).")
    return path


def _messages(path, topic: str, msgtype: str, required: bool = True):
    Reader, _, ts = _rosbags()
    path = _bag(path)
    with Reader(path) as r:
        conns = [c for c in r.connections if c.topic == topic]
        if not conns:
            if not required:
                return []
            topics = sorted({c.topic for c in r.connections})
            raise ValueError(
                f"{path} has no topic {topic!r}; it holds {topics}. Pass one of them as the topic."
            )
        if conns[0].msgtype != msgtype:
            raise ValueError(f"topic {topic!r} of {path} holds {conns[0].msgtype}, not {msgtype}.")
        return [(t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in r.messages(conns)]


def read_trajectories(path, topic: str = TRAJECTORY_TOPIC) -> list[JointTrajectory]:
    """The ``JointTrajectory`` values on ``topic`` of a rosbag2 folder, in bag order."""
    out = []
    for _, m in _messages(path, topic, _JT):
        points = tuple(
            JointTrajectoryPoint(
                tuple(map(float, p.positions)),
                tuple(map(float, p.velocities)),
                tuple(map(float, p.accelerations)),
                int(p.time_from_start.sec),
                int(p.time_from_start.nanosec),
            )  # fmt: skip
            for p in m.points
        )
        out.append(JointTrajectory(
            tuple(m.joint_names), points, m.header.frame_id,
            int(m.header.stamp.sec), int(m.header.stamp.nanosec),
        ))  # fmt: skip
    return out


def read_skeleton(
    path,
    skeleton,
    topic: str = SKELETON_TOPIC,
    joint_order=None,
    subject: str | None = None,
    fps: float | None = None,
):
    """One ``Demonstration`` from the skeleton frames on ``topic`` (module docstring).

    Args:
      path: the rosbag2 folder.
      skeleton: the ``human.Skeleton`` the predictor reads.
      topic: the ``PoseArray`` topic.
      joint_order: the bag's joint names, pose by pose (default: ``skeleton.joints``);
        every skeleton joint must be among them (extra ones are dropped).
      subject: the subject (default: the folder's name).
      fps: the frame rate, Hz (default: from the median spacing of the header stamps, to 6
        decimals; 15 for a single frame).
    """
    msgs = _messages(path, topic, _POSES)
    if not msgs:
        raise ValueError(f"topic {topic!r} of {path} holds no messages.")
    order = tuple(skeleton.joints if joint_order is None else joint_order)
    missing = [j for j in skeleton.joints if j not in order]
    if missing:
        raise ValueError(
            f"joint_order {list(order)} lacks the joints {missing} of skeleton {skeleton.name}; "
            "name the bag's joints pose by pose."
        )
    idx = [order.index(j) for j in skeleton.joints]
    stamps, times, pos, ok = [], [], [], []
    for t_bag, m in msgs:
        if len(m.poses) != len(order):
            raise ValueError(
                f"a frame on {topic!r} holds {len(m.poses)} poses but joint_order names "
                f"{len(order)} joints; give the bag's joint order."
            )
        stamps.append(_stamp_ns(m.header.stamp.sec, m.header.stamp.nanosec))
        times.append(t_bag)
        p = np.array([[q.position.x, q.position.y, q.position.z] for q in m.poses])[idx]
        v = np.array([q.orientation.w != 0.0 for q in m.poses])[idx] & np.all(np.isfinite(p), 1)
        pos.append(p)
        ok.append(v)
    # labels pair with frames by bag time (Int32 has no header)
    by_time = {t: int(m.data) for t, m in _messages(path, f"{topic}/action", _INT, False)}
    labels = np.array([by_time.get(t, 0) for t in times], np.int64)
    if fps is None:
        gaps = np.diff(np.array(stamps, np.int64)) * 1e-9
        gaps = gaps[gaps > 0]
        # the stamps are whole nanoseconds: 6 decimals of the rate are exact
        fps = round(1.0 / float(np.median(gaps)), 6) if gaps.size else 15.0
    from ..human import Demonstration

    name = Path(path).resolve().name if subject is None else subject
    return Demonstration(np.array(pos), labels, fps=float(fps), valid=np.array(ok), subject=name)
