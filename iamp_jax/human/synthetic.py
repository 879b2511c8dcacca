"""Calibrated synthetic demonstrator: a seated person moving objects on a table.

This is the embedded default data of iamp-jax. A person sits across the table from the robot
(world frame = robot frame: robot base at the origin on the table top, z up, the person at
``+x`` facing ``-x``; their right is ``+y``). Object positions form the paper's Fig. 4
arrangements, numbered as a 2x4 grid. Ids 0-3 form the row nearer the person and ids 4-7
the far row. ``1x4`` uses ids 0-3, ``2x2`` uses 1, 2, 5, 6 and ``2x4`` uses all eight, so
task orders read as in Table I (``"(1,5)->(2,6)"`` for 2x2).

Action ``Take_i`` is one labelled segment with four phases:
1. the nearer hand reaches to object i (minimum jerk with a via-point bump);
2. it dwells to grasp;
3. it carries the object back to its rest position;
4. it idles.
The other hand idles throughout. Elbows follow from two-link inverse kinematics with a
natural swivel. The torso leans towards far objects.

Parameters and their sources (DESIGN.md 6):
- Body. Segment lengths are fractions of height H: upper arm 0.186, forearm 0.146, hand
  0.108, shoulder width 0.259, head 0.130 (Winter's anthropometric tables). H is drawn from
  ``height_range``, default 1.55-1.90 m.
- Seating. The seated shoulder sits 0.30 H / 1.75 above the table top (a 0.45 m seat and a
  0.74 m table).
- Reaches follow minimum jerk, ``x0 + D (10 t^3 - 15 t^4 + 6 t^5)``, with peak speed
  1.875 D / T. Reaches are 15-45 cm and take 0.8-1.2 s one way (times the subject's
  speed factor), so the peak hand speed matches the Kinect-recorded table-top reaches
  (20-35 cm, 0.44-0.60 m/s). Reach plus grasp spans 1.2-1.8 s, the recorded segment
  length.
- Path curvature comes from a lift of 4-8 cm and a lateral via-point bump with a
  per-subject scale (``curvature``).
- Personal order preference is a per-subject priority over actions, followed through a
  softmax with ``preference_strength``.
- Kinect v1 noise at 15 Hz, measured on MSR Action3D:
  - frame-to-frame jitter of 2-5 mm per axis on torso and arm joints, 6-11 mm on the hands
    (a per-subject level in those ranges);
  - depth noise ``0.0012 + 0.0019 (z - 0.4)^2`` m along the camera ray (the camera is at
    ``camera_position`` looking at the person);
  - a per-subject, per-joint bias with sigma ``bias_sigma`` (a few cm);
  - "inferred" joints, with extra noise of ``inferred_noise``, while a hand is within
    ``inferred_radius`` of the torso axis;
  - whole-skeleton dropouts covering 4.7% of frames, in runs of about 1 s (NaN, invalid).
Everything is deterministic per seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..task import TaskOrder
from ._data import Demonstration, MotionDatabase
from ._skeleton import KINECT_UPPER_10

__all__ = ["TableTaskConfig", "table_task", "arrangement_positions", "ARRANGEMENTS"]

ARRANGEMENTS = {"1x4": (0, 1, 2, 3), "2x2": (1, 2, 5, 6), "2x4": (0, 1, 2, 3, 4, 5, 6, 7)}
"""Object ids used by each arrangement of the paper's Fig. 4."""

DEFAULT_ORDERS = {"1x4": "(0,1)->(2,3)", "2x2": "(1,5)->(2,6)", "2x4": "(0,4)->(1,5)->(2,6)->(3,7)"}
"""The Table I "Different Arrangements" task orders."""

_J = {name: i for i, name in enumerate(KINECT_UPPER_10.joints)}


@dataclass(frozen=True)
class TableTaskConfig:
    """Parameters of the synthetic table task (see the module docstring for sources)."""

    arrangement: str = "1x4"
    order: str | None = None
    """Task order over object ids; default: the arrangement's Table I order."""
    n_subjects: int = 6
    demos_per_subject: int = 4
    fps: float = 15.0
    person_x: float = 0.95
    """Distance of the person's shoulder line from the robot base along x, m."""
    grid_x: tuple[float, float] = (0.40, 0.55)
    """Near and far object rows: distance in front of the person, m."""
    grid_y: tuple[float, float, float, float] = (-0.18, -0.06, 0.06, 0.18)
    height_range: tuple[float, float] = (1.55, 1.90)
    speed_range: tuple[float, float] = (0.85, 1.2)
    """Per-subject duration factor (larger is slower)."""
    reach_duration: tuple[float, float] = (0.8, 1.2)
    """One-way reach time, s: with 20-45 cm reaches it gives the recorded 0.44-0.60 m/s
    peak hand speed; with the grasp dwell, a reach-and-grasp segment spans 1.2-1.8 s."""
    grasp_dwell: tuple[float, float] = (0.3, 0.6)
    idle: tuple[float, float] = (0.4, 1.0)
    lift: tuple[float, float] = (0.04, 0.08)
    curvature: tuple[float, float] = (0.0, 0.05)
    """Range of the per-subject lateral via-point scale, m."""
    preference_strength: float = 2.0
    noise: bool = True
    jitter_body: tuple[float, float] = (0.002, 0.005)
    jitter_hand: tuple[float, float] = (0.006, 0.011)
    bias_sigma: float = 0.015
    dropout_fraction: float = 0.047
    dropout_run_s: float = 1.0
    camera_position: tuple[float, float, float] = (0.0, 0.0, 0.55)
    inferred_radius: float = 0.20
    inferred_noise: float = 0.015

    def __post_init__(self):
        if self.arrangement not in ARRANGEMENTS:
            raise ValueError(
                f"unknown arrangement {self.arrangement!r}; choose from {sorted(ARRANGEMENTS)}."
            )
        if self.n_subjects < 1 or self.demos_per_subject < 1:
            raise ValueError("n_subjects and demos_per_subject must be >= 1.")
        if not 0 <= self.dropout_fraction < 0.5:
            raise ValueError("dropout_fraction must lie in [0, 0.5).")

    @property
    def ids(self) -> tuple[int, ...]:
        return ARRANGEMENTS[self.arrangement]

    @property
    def task_order(self) -> TaskOrder:
        spec = self.order or DEFAULT_ORDERS[self.arrangement]
        return TaskOrder.parse(spec, actions=self.ids)


def arrangement_positions(config: TableTaskConfig) -> np.ndarray:
    """(A, 3) object positions (on the table top, z = 0) in the order of ``config.ids``."""
    out = []
    for i in config.ids:
        row, col = divmod(i, 4)
        out.append([config.person_x - config.grid_x[row], config.grid_y[col], 0.0])
    return np.array(out)


def _min_jerk(s):
    return s**3 * (10 - 15 * s + 6 * s * s)


def _move(p0, p1, n, lift, lateral):
    """n frames of a minimum-jerk move with a vertical lift and a lateral bump."""
    tau = (np.arange(n) + 1) / n
    s = _min_jerk(tau)[:, None]
    bump = 4 * s * (1 - s)  # 0 at the ends, 1 at mid-course
    d = p1 - p0
    side = np.array([-d[1], d[0], 0.0])
    side = side / (np.linalg.norm(side) + 1e-12)
    return p0 + s * d + bump * (lift * np.array([0.0, 0.0, 1.0]) + lateral * side)


def _idle(p, n, rng, amp=0.004):
    t = np.arange(n) / 15.0
    ph = rng.uniform(0, 2 * np.pi, 3)
    return p + amp * np.sin(2 * np.pi * 0.3 * t[:, None] + ph)


def _elbow(shoulder, wrist, L1, L2, outward):
    """Two-link IK: elbow positions (T, 3) for shoulder/wrist (T, 3), arm lengths L1, L2."""
    d = wrist - shoulder
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    dist_c = np.clip(dist, abs(L1 - L2) + 1e-4, L1 + L2 - 1e-4)
    u = d / np.maximum(dist, 1e-9)
    a = (L1**2 - L2**2 + dist_c**2) / (2 * dist_c)  # along u from the shoulder
    h = np.sqrt(np.maximum(L1**2 - a**2, 0.0))
    pole = np.array([0.0, outward * 0.6, -1.0])
    pole = pole - (u @ pole)[:, None] * u
    pole /= np.linalg.norm(pole, axis=1, keepdims=True) + 1e-12
    return shoulder + a * u + h * pole


def _subject(rng, config: TableTaskConfig, k: int) -> dict:
    J = KINECT_UPPER_10.n_joints
    hands = {_J["hand_left"], _J["hand_right"], _J["wrist_left"], _J["wrist_right"]}
    jitter = np.array(
        [rng.uniform(*(config.jitter_hand if j in hands else config.jitter_body)) for j in range(J)]
    )
    return dict(
        name=f"s{k:02d}",
        height=rng.uniform(*config.height_range),
        speed=rng.uniform(*config.speed_range),
        curvature=rng.uniform(*config.curvature),
        priority={a: float(rng.normal()) for a in config.ids},
        bias=rng.normal(0, config.bias_sigma, (J, 3)),
        jitter=jitter,
        seat_y=rng.normal(0, 0.02),
    )


def _pose_sequence(hand_r, hand_l, subj, config):
    """Full KINECT_UPPER_10 poses (T, 10, 3) from both hand trajectories."""
    H = subj["height"]
    T = len(hand_r)
    sh_h = 0.30 * H / 1.75
    rest_x = config.person_x - 0.25
    reach = np.maximum(rest_x - np.minimum(hand_r[:, 0], hand_l[:, 0]) - 0.1, 0.0)
    lean = -0.35 * reach  # lean towards far objects
    center = np.stack([config.person_x + lean, np.full(T, subj["seat_y"]), np.full(T, sh_h)], 1)
    half = 0.259 * H / 2
    sh_l = center + np.array([0.0, -half, -0.02])
    sh_r = center + np.array([0.0, half, -0.02])
    head = center + np.stack([0.2 * lean, np.zeros(T), np.full(T, 0.13 * H + 0.05)], 1)
    L1, L2, Lh = 0.186 * H, 0.146 * H, 0.108 * H
    out = np.zeros((T, 10, 3))
    out[:, _J["head"]] = head
    out[:, _J["shoulder_center"]] = center
    out[:, _J["shoulder_left"]] = sh_l
    out[:, _J["shoulder_right"]] = sh_r
    for side, hand, sh, outward in (("left", hand_l, sh_l, -1.0), ("right", hand_r, sh_r, 1.0)):
        to_hand = hand - sh
        u = to_hand / np.linalg.norm(to_hand, axis=1, keepdims=True)
        wrist = hand - 0.5 * Lh * u
        elbow = _elbow(sh, wrist, L1, L2, outward)
        # keep the chain consistent when the target is beyond reach
        fore = wrist - elbow
        wrist = elbow + fore / np.linalg.norm(fore, axis=1, keepdims=True) * L2
        out[:, _J[f"elbow_{side}"]] = elbow
        out[:, _J[f"wrist_{side}"]] = wrist
        out[:, _J[f"hand_{side}"]] = wrist + 0.5 * Lh * (wrist - elbow) / L2
    return out


def _demonstration(
    rng, subj, config: TableTaskConfig, objects, order
) -> tuple[np.ndarray, np.ndarray]:
    fps = config.fps
    rest = {
        "right": np.array([config.person_x - 0.25, 0.15 + subj["seat_y"], 0.03]),
        "left": np.array([config.person_x - 0.25, -0.15 + subj["seat_y"], 0.03]),
    }
    frames = {"right": [], "left": []}
    labels = []
    ids = list(config.ids)

    def nframes(lo_hi, scale=1.0):
        return max(2, int(round(rng.uniform(*lo_hi) * scale * fps)))

    for obj_id in order:
        a = ids.index(obj_id)
        target = objects[a] + np.array([0.0, 0.0, 0.03])
        side = "right" if target[1] >= subj["seat_y"] else "left"
        other = "left" if side == "right" else "right"
        speed = subj["speed"]
        lateral = rng.normal(0, 1) * subj["curvature"]
        seq = [
            _idle(rest[side], nframes(config.idle, speed), rng),
            _move(
                rest[side],
                target,
                nframes(config.reach_duration, speed),
                rng.uniform(*config.lift),
                lateral,
            ),
        ]
        seq.append(_idle(target, nframes(config.grasp_dwell, speed), rng, amp=0.002))
        seq.append(
            _move(
                target,
                rest[side],
                nframes(config.reach_duration, speed),
                rng.uniform(*config.lift),
                -0.5 * lateral,
            )
        )
        hand_seq = np.concatenate(seq)
        frames[side].append(hand_seq)
        frames[other].append(_idle(rest[other], len(hand_seq), rng))
        labels.append(np.full(len(hand_seq), a))
    tail = nframes(config.idle)
    for s in ("right", "left"):
        frames[s].append(_idle(rest[s], tail, rng))
    labels.append(np.full(tail, labels[-1][-1]))
    poses = _pose_sequence(
        np.concatenate(frames["right"]), np.concatenate(frames["left"]), subj, config
    )
    return poses, np.concatenate(labels)


def _observe(rng, truth, subj, config: TableTaskConfig):
    """Kinect v1 observation model: bias, jitter, depth noise, inferred joints, dropouts."""
    T, J, _ = truth.shape
    obs = truth + subj["bias"][None]
    obs = obs + rng.normal(size=(T, J, 3)) * subj["jitter"][None, :, None]
    cam = np.asarray(config.camera_position)
    ray = obs - cam
    depth = np.linalg.norm(ray, axis=-1, keepdims=True)
    sigma_z = 0.0012 + 0.0019 * (depth - 0.4) ** 2
    obs = obs + ray / depth * rng.normal(size=(T, J, 1)) * sigma_z
    # inferred hands near the torso axis
    center = truth[:, _J["shoulder_center"], :2]
    inferred = np.zeros((T, J), bool)
    for j in (_J["hand_left"], _J["hand_right"], _J["wrist_left"], _J["wrist_right"]):
        near = np.linalg.norm(truth[:, j, :2] - center, axis=1) < config.inferred_radius
        inferred[:, j] = near
        obs[near, j] += rng.normal(0, config.inferred_noise, (near.sum(), 3))
    # whole-skeleton dropouts: a two-state Markov chain with mean run dropout_run_s
    valid = np.ones((T, J), bool)
    if config.dropout_fraction > 0:
        p_end = 1.0 / max(config.dropout_run_s * config.fps, 1.0)
        f = config.dropout_fraction
        p_start = f * p_end / (1 - f)
        state = rng.random() < f
        for t in range(T):
            state = (rng.random() >= p_end) if state else (rng.random() < p_start)
            if state:
                valid[t] = False
    obs[~valid] = np.nan
    return obs, valid, inferred & valid


def table_task(config: TableTaskConfig | None = None, seed: int = 0, **overrides) -> MotionDatabase:
    """Generate the synthetic table-task database (the paper's simulated benchmark).

    Args:
      config: a TableTaskConfig (default: 1x4, order "(0,1)->(2,3)", 6 subjects x 4 demos).
      seed: random seed; the output is a deterministic function of (config, seed).
      **overrides: fields of TableTaskConfig to change, e.g. ``arrangement="2x2"``.

    Returns:
      A MotionDatabase on ``KINECT_UPPER_10`` with ``action_names`` "take_<id>". Each
      demonstration carries its objects and its noise-free ``truth``.

    Example:
      >>> from iamp_jax.human import synthetic
      >>> db = synthetic.table_task(n_subjects=2, demos_per_subject=1, seed=0)
      >>> db.action_names
      ('take_0', 'take_1', 'take_2', 'take_3')
    """
    config = dataclasses.replace(config or TableTaskConfig(), **overrides)
    order = config.task_order
    rng = np.random.default_rng(seed)
    objects = arrangement_positions(config)
    demos = []
    for k in range(config.n_subjects):
        srng = np.random.default_rng(rng.integers(2**63))
        subj = _subject(srng, config, k)
        for _ in range(config.demos_per_subject):
            seq = order.sample(srng, subj["priority"], config.preference_strength)
            truth, labels = _demonstration(srng, subj, config, objects, seq)
            if config.noise:
                obs, valid, inferred = _observe(srng, truth, subj, config)
            else:
                obs, valid, inferred = truth.copy(), np.ones(truth.shape[:2], bool), None
            demos.append(
                Demonstration(
                    obs,
                    labels,
                    fps=config.fps,
                    valid=valid,
                    inferred=inferred,
                    objects=objects,
                    truth=truth,
                    subject=subj["name"],
                )
            )
    meta = dict(
        generator="iamp_jax.human.synthetic.table_task",
        seed=seed,
        config={k: v for k, v in dataclasses.asdict(config).items()},
        order=str(order),
    )
    names = tuple(f"take_{i}" for i in config.ids)
    return MotionDatabase(tuple(demos), KINECT_UPPER_10, names, meta)
