"""Calibrated synthetic demonstrator: a seated person moving objects on a table.

This is the embedded default data of iamp-jax. A person sits across the table from the robot
(world frame = robot frame: robot base at the origin on the table top, z up, the person at
``+x`` facing ``-x``; their right is ``+y``). Object positions form the paper's Fig. 4
arrangements, numbered as a 2x4 grid. Ids 0-3 form the row nearer the person and ids 4-7
the far row. ``1x4`` uses ids 0-3, ``2x2`` uses 1, 2, 5, 6 and ``2x4`` uses all eight, so
task orders read as in Table I (``"(1,5)->(2,6)"`` for 2x2).

Action ``Take_i`` is one labelled segment: after a short idle (the reaction time) one
hand reaches to object i (minimum jerk with a via-point bump, perhaps a hesitation),
dwells to grasp, carries the object sideways to the bin on its side of the body
(``TableTaskConfig.bins``: the carry crosses the robot's delivery lanes), dwells to let
go and returns to rest (the narrow preset: carries it back to rest).
The other hand idles throughout. Elbows follow from two-link inverse kinematics with a
natural swivel. The torso leans towards far objects.

Parameters and their sources (docs/design.md §6):
- Body. Segment lengths are fractions of height H: upper arm 0.186, forearm 0.146, hand
  0.108, shoulder width 0.259, head 0.130 (Winter's anthropometric tables). H is drawn from
  ``height_range``, default 1.55-1.90 m.
- Seating. The seated shoulder sits 0.30 H / 1.75 above the table top (a 0.45 m seat and a
  0.74 m table), plus a per-subject offset in ``shoulder_offset`` (default +-5 cm: seat
  and posture), and the body sits at a lateral offset ``seat_y`` ~ N(0, 2 cm).
- Reaches follow minimum jerk, ``x0 + D (10 t^3 - 15 t^4 + 6 t^5)``, with peak speed
  1.875 D / T. One-way moves take ``reach_duration`` (0.8-1.2 s) times the subject's
  duration factor ``speed_range`` (default 0.7-1.4; larger is slower), so at factor 1 the
  peak hand speed matches the Kinect-recorded table-top reaches (20-35 cm,
  0.44-0.60 m/s). Measured on the noise-free hand joints of 30 default subjects (seed 0):
  reaches of 13-34 cm (median 20) in 1x4 and 11-47 cm (median 30) in 2x4; peak hand speed
  normalised to factor 1 at p10/p50/p90 = 0.39/0.56/0.74 m/s in 1x4 (0.35/0.53/0.86 as
  generated, over all factors; the narrow preset: 0.37/0.44/0.52, 15-20 cm reaches).
  Reach plus grasp spans 1.2-1.8 s at factor 1, the recorded segment length.
- Speed-profile shape. Each subject has a time of peak speed ``peak_time`` (default
  0.35-0.65 of every move instead of 0.5): the min-jerk polynomial is evaluated at the
  monotone warp ``w(tau) = tau + k tau (1 - tau)`` of normalised time, with k solved so
  that the speed peaks at that time (``|k| <= 0.47`` over the default range; ``|k| < 1``
  keeps the warp monotone). Velocity and acceleration stay zero at both ends; the peak
  speed grows by up to 12 % at the ends of the default range.
- Start posture. Each hand rests at a per-subject offset from the default rest
  (0.25 m in front of the shoulders, 0.15 m either side of the body, 3 cm above the
  table): ``rest_dx`` and ``rest_dy`` (default +-5 cm each) and ``rest_dz`` (default
  0-8 cm above).
- Path curvature comes from a lift and a lateral via-point bump. The lift of each move is
  drawn from ``lift`` (4-8 cm) times a per-subject ``lift_scale`` (default 0.5-1.6, so
  subject lift ranges run from 2-4 cm to 6-13 cm); the lateral bump is N(0, 1) times a
  per-subject scale drawn from ``curvature`` (default 0-0.10 m).
- Handedness. A subject is left-handed with probability ``left_handed`` (default 0.2).
  The dominant hand takes every object on its own side of the body midline and those up
  to a per-subject ``crossover`` distance (default 0-0.12 m) across it; the other hand
  takes the rest.
- Hesitation. Each subject has a probability ``hesitation`` (default 0-0.3) that a reach
  to an object hesitates: a pause or slowdown that adds ``hesitation_s`` (0.2-0.5 s) at
  ``hesitation_at`` (30-60 %) of the reach. The progress rate dips by ``hesitation_depth``
  (0.5-1.0; 1 is a full stop) over a window with 0.2 s cosine ramps, so the speed stays
  continuous.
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

``TableTaskConfig.narrow()`` gives the earlier, narrower population (duration factor
0.85-1.2, curvature 0-0.05 m, right-handed without crossover, no hesitation, no posture,
height or lift offsets, peak speed at mid-move); for a given seed it reproduces the earlier
generator's data exactly. The drawn parameters of every subject are in
``db.meta["subjects"]``. Everything is deterministic per seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..task import TaskOrder
from ._data import Demonstration, MotionDatabase
from ._skeleton import KINECT_UPPER_10

__all__ = [
    "TableTaskConfig",
    "table_task",
    "arrangement_positions",
    "ARRANGEMENTS",
    "draw_subject",
    "subject_summary",
    "rest_positions",
    "action_motion",
    "bin_position",
    "body_poses",
    "observe",
    "BEHAVIOURS",
    "blend_from",
    "idle_motion",
    "wave_path",
    "sway",
]

ARRANGEMENTS = {"1x4": (0, 1, 2, 3), "2x2": (1, 2, 5, 6), "2x4": (0, 1, 2, 3, 4, 5, 6, 7)}
"""Object ids used by each arrangement of the paper's Fig. 4."""

DEFAULT_ORDERS = {"1x4": "(0,1)->(2,3)", "2x2": "(1,5)->(2,6)", "2x4": "(0,4)->(1,5)->(2,6)->(3,7)"}
"""The Table I "Different Arrangements" task orders."""

_J = {name: i for i, name in enumerate(KINECT_UPPER_10.joints)}

_NARROW = dict(
    idle=(0.4, 1.0),
    bins=None,
    speed_range=(0.85, 1.2),
    curvature=(0.0, 0.05),
    rest_dx=(0.0, 0.0),
    rest_dy=(0.0, 0.0),
    rest_dz=(0.0, 0.0),
    shoulder_offset=(0.0, 0.0),
    lift_scale=(1.0, 1.0),
    peak_time=(0.5, 0.5),
    left_handed=0.0,
    crossover=(0.0, 0.0),
    hesitation=(0.0, 0.0),
)

_RAMP_S = 0.2
"""Cosine ramp of a hesitation's slowdown window, s."""


BEHAVIOURS = ("normal", "blocking", "waving")
"""What a person does besides plain takes: Table II's blocking and waving persons
(``TableTaskConfig.behaviour``; the closed loop's ``SimulatedPerson``)."""


@dataclass(frozen=True)
class TableTaskConfig:
    """Parameters of the synthetic table task (see the module docstring for sources).

    Every ``(lo, hi)`` range is sampled uniformly, once per subject unless said otherwise.
    The defaults give a wide population of subjects; ``TableTaskConfig.narrow()`` gives
    the earlier, narrow one.
    """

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
    """Body height H, m."""
    speed_range: tuple[float, float] = (0.7, 1.4)
    """Per-subject duration factor (larger is slower); narrow: 0.85-1.2."""
    reach_duration: tuple[float, float] = (0.8, 1.2)
    """One-way move time at duration factor 1 (per move), s: with 20-45 cm reaches it gives
    the recorded 0.44-0.60 m/s peak hand speed; with the grasp dwell, a reach-and-grasp
    segment spans 1.2-1.8 s."""
    grasp_dwell: tuple[float, float] = (0.3, 0.6)
    """Grasp dwell at the object (per reach, times the duration factor), s."""
    idle: tuple[float, float] = (0.3, 0.6)
    """Idle time before each reach (times the duration factor), s: in the closed loop,
    the person's reaction time from the robot's release to the start of the reach (the
    task has them take what the robot delivers); narrow: 0.4-1.0."""
    bins: tuple[tuple[float, float, float], tuple[float, float, float]] | None = (
        (0.50, -0.38, 0.06),
        (0.50, 0.38, 0.06),
    )
    """Where the person drops what they took: (left, right) bins as (distance in front of
    the shoulder line, lateral y, height above the table), m. An object goes to the bin
    on its side of the body midline, so the carry runs sideways across the robot's
    delivery lanes (the robot brings objects in from pickups beside it); then the hand
    returns to rest. None: carry the object back to the rest position (narrow)."""
    drop_dwell: tuple[float, float] = (0.2, 0.4)
    """Dwell at the bin to let go (per take, times the duration factor), s."""
    lift: tuple[float, float] = (0.04, 0.08)
    """Vertical lift of the path at mid-move (per move, times ``lift_scale``), m."""
    lift_scale: tuple[float, float] = (0.5, 1.6)
    """Per-subject factor on ``lift`` (the subject's lift range); narrow: 1."""
    curvature: tuple[float, float] = (0.0, 0.10)
    """Range of the per-subject lateral via-point scale, m; narrow: 0-0.05."""
    peak_time: tuple[float, float] = (0.35, 0.65)
    """Per-subject time of peak speed as a fraction of each move (0.5: symmetric min-jerk);
    within [0.3, 0.7]. Narrow: 0.5."""
    rest_dx: tuple[float, float] = (-0.05, 0.05)
    """Per-subject, per-hand offset of the rest position along x (towards the person), m."""
    rest_dy: tuple[float, float] = (-0.05, 0.05)
    """Per-subject, per-hand offset of the rest position along y, m."""
    rest_dz: tuple[float, float] = (0.0, 0.08)
    """Per-subject, per-hand height of the rest position above the default 3 cm, m."""
    shoulder_offset: tuple[float, float] = (-0.05, 0.05)
    """Per-subject offset of the seated shoulder height (seat and posture), m."""
    left_handed: float = 0.2
    """Probability that a subject is left-handed; narrow: 0."""
    crossover: tuple[float, float] = (0.0, 0.12)
    """Per-subject distance across the body midline up to which the dominant hand still
    takes an object, m; narrow: 0."""
    hesitation: tuple[float, float] = (0.0, 0.3)
    """Range of the per-subject probability that a reach hesitates; narrow: 0."""
    hesitation_s: tuple[float, float] = (0.2, 0.5)
    """Time a hesitation adds to its reach (per hesitation), s."""
    hesitation_at: tuple[float, float] = (0.3, 0.6)
    """Where in the reach a hesitation happens, as a fraction of the un-hesitated reach."""
    hesitation_depth: tuple[float, float] = (0.5, 1.0)
    """How far the progress rate dips during a hesitation (1: a full stop)."""
    preference_strength: float = 2.0
    behaviour: str = "normal"
    """What every second demonstration shows besides plain takes (Table II's
    persons, ``BEHAVIOURS``): "normal" (nothing else), "waving" (each take's lead-in is a
    wave of both hands over the table, ``wave_path``, for ``wave_s``) or "blocking"
    (each take reaches at once, through a point ``block_height`` above another object's
    target, where the robot would deliver)."""
    wave_s: tuple[float, float] = (1.0, 3.0)
    """How long a waving demonstration waves before each take, s."""
    block_height: float = 0.2
    """Height of a blocking reach's mid-course point above the target it crosses, m."""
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
        for name in (
            "height_range", "speed_range", "reach_duration", "grasp_dwell", "idle", "lift",
            "lift_scale", "curvature", "peak_time", "rest_dx", "rest_dy", "rest_dz",
            "shoulder_offset", "crossover", "hesitation", "hesitation_s", "hesitation_at",
            "hesitation_depth", "drop_dwell",
        ):  # fmt: skip
            v = getattr(self, name)
            if len(v) != 2 or not v[0] <= v[1]:
                raise ValueError(f"{name} must be a (lo, hi) range with lo <= hi, got {v}.")
        if self.bins is not None:
            b = np.asarray(self.bins, np.float64)
            if b.shape != (2, 3) or not np.all(np.isfinite(b)) or not b[0, 1] < b[1, 1]:
                raise ValueError(
                    "bins must be None or ((dx, y, z) left, (dx, y, z) right) with the left "
                    f"bin at the smaller y, got {self.bins}."
                )
        if self.behaviour not in BEHAVIOURS:
            raise ValueError(
                f"behaviour must be one of {BEHAVIOURS} (what the demonstrations show), got "
                f"{self.behaviour!r}."
            )
        if len(self.wave_s) != 2 or not 0 < self.wave_s[0] <= self.wave_s[1]:
            raise ValueError(
                f"wave_s must be a (lo, hi) range with 0 < lo <= hi, got {self.wave_s}."
            )
        if not (np.isfinite(self.block_height) and self.block_height >= 0):
            raise ValueError(f"block_height must be a height >= 0 in m, got {self.block_height}.")
        if not (0.3 <= self.peak_time[0] and self.peak_time[1] <= 0.7):
            raise ValueError(f"peak_time must lie within [0.3, 0.7], got {self.peak_time}.")
        if not 0 <= self.left_handed <= 1:
            raise ValueError(f"left_handed is a probability in [0, 1], got {self.left_handed}.")
        if not (0 <= self.hesitation[0] and self.hesitation[1] <= 1):
            raise ValueError(f"hesitation is a probability range in [0, 1], got {self.hesitation}.")
        if not (0 < self.hesitation_at[0] and self.hesitation_at[1] < 1):
            raise ValueError(f"hesitation_at must lie within (0, 1), got {self.hesitation_at}.")
        if not (0 < self.hesitation_depth[0] and self.hesitation_depth[1] <= 1):
            raise ValueError(
                f"hesitation_depth must lie within (0, 1], got {self.hesitation_depth}."
            )
        for name in ("speed_range", "lift_scale", "hesitation_s", "crossover"):
            if getattr(self, name)[0] < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}.")

    @classmethod
    def narrow(cls, **overrides) -> TableTaskConfig:
        """The earlier, narrow population of subjects.

        Duration factor 0.85-1.2, curvature 0-0.05 m, right-handed without crossover, no
        hesitation, no rest-posture, shoulder-height or lift offsets, speed peaking at
        mid-move. For a given seed ``table_task`` then returns exactly the data of the
        generator before the wide defaults.

        Args:
          **overrides: other fields to set, e.g. ``arrangement="2x2"``.
        """
        return cls(**{**_NARROW, **overrides})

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


def _warp_coefficient(peak_time: float) -> float:
    """k of the warp ``w = tau + k tau (1 - tau)`` whose min-jerk speed peaks at peak_time.

    The speed ``s'(w(tau)) w'(tau)`` peaks later as k falls (0.5 at k = 0); bisection on a
    fine grid of tau.
    """
    if peak_time == 0.5:
        return 0.0
    tau = np.linspace(0.0, 1.0, 8001)

    def peak(k):
        w = tau + k * tau * (1 - tau)
        return tau[np.argmax(w**2 * (1 - w) ** 2 * (1 + k * (1 - 2 * tau)))]

    lo, hi = -0.95, 0.95  # peak(lo) > peak_time > peak(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak(mid) > peak_time else (lo, mid)
    return 0.5 * (lo + hi)


def _progress(n, warp=0.0, pause=None):
    """(n,) min-jerk progress s in (0, 1] at the frames k = 1..n of a move.

    Args:
      n: frames of the move (a hesitation's frames included).
      warp: k of the time warp ``tau + k tau (1 - tau)`` (0: symmetric min-jerk).
      pause: None, or ``(at, extra, depth, ramp)``, all but depth as fractions of the
        move's time: the progress rate dips by ``depth`` over a window with cosine ramps
        of ``ramp`` whose area adds ``extra``, centred where the un-hesitated move is at
        fraction ``at`` of its own time.
    """
    tau = (np.arange(n) + 1) / n
    if pause is not None:
        at, extra, depth, ramp = pause
        ramp = min(ramp, extra / depth)
        plateau = extra / depth - ramp
        centre = at * (1.0 - extra) + 0.5 * extra
        t = np.linspace(0.0, 1.0, 64 * n + 1)
        x = np.abs(t - centre) - 0.5 * plateau  # <= 0 on the plateau
        edge = 0.5 * (1 + np.cos(np.pi * np.clip(x, 0.0, ramp) / ramp))
        rate = 1.0 - depth * np.where(x <= 0, 1.0, np.where(x < ramp, edge, 0.0))
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]))])
        tau = np.interp(tau, t, cum / cum[-1])
    if warp:
        tau = tau + warp * tau * (1 - tau)
    return _min_jerk(tau)


def _move(p0, p1, n, lift, lateral, warp=0.0, pause=None, via=None):
    """n frames of a minimum-jerk move with a vertical lift and a lateral bump, or through
    ``via`` (3,) at mid-course instead."""
    s = _progress(n, warp, pause)[:, None]
    bump = 4 * s * (1 - s)  # 0 at the ends, 1 at mid-course
    d = p1 - p0
    if via is not None:
        return p0 + s * d + bump * (np.asarray(via, np.float64) - 0.5 * (p0 + p1))
    side = np.array([-d[1], d[0], 0.0])
    side = side / (np.linalg.norm(side) + 1e-12)
    return p0 + s * d + bump * (lift * np.array([0.0, 0.0, 1.0]) + lateral * side)


def sway(k, phases, amp=0.004, fps=15.0):
    """(len(k), 3) an idle hand's offset at frames ``k``: a 0.3 Hz sway of ``amp`` m per
    axis with ``phases`` (3,) rad. Frames that continue ``k`` continue the sway."""
    phases = np.asarray(phases, np.float64)
    if phases.shape != (3,) or not np.all(np.isfinite(phases)):
        raise ValueError(f"phases must be 3 finite angles (one per axis), got {phases!r}.")
    t = np.atleast_1d(np.asarray(k, np.float64)) / fps
    return amp * np.sin(2 * np.pi * 0.3 * t[:, None] + phases[None])


def wave_path(rest, t, phase: float = 0.0):
    """(len(t), 3) a waving hand at times ``t`` (s): a 0.5 Hz lateral sweep of +-15 cm,
    17.5 +- 7.5 cm in front of its ``rest`` position (3,) and 8 cm above it (Table II's
    waving person; both hands wave half a period apart, ``phase`` 0 and pi)."""
    r = np.asarray(rest, np.float64)
    t = np.atleast_1d(np.asarray(t, np.float64))
    if r.shape != (3,) or not np.all(np.isfinite(r)):
        raise ValueError(f"rest must be a finite (3,) hand position in m, got {rest!r}.")
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError("t must be a 1-D sequence of finite times in s.")
    return np.stack([
        r[0] - 0.175 - 0.075 * np.sin(2 * np.pi * 0.25 * t),
        r[1] + 0.15 * np.sin(2 * np.pi * 0.5 * t + phase),
        np.full(t.shape, r[2] + 0.08),
    ], axis=1)  # fmt: skip


def blend_from(seq, start, fps: float, s: float = 0.6) -> np.ndarray:
    """(n, 3) ``seq`` started from ``start`` (3,): the gap to ``seq[0]`` fades out over
    ``s`` seconds with a cosine, instead of a jump in the first frame."""
    seq = np.asarray(seq, np.float64)
    start = np.asarray(start, np.float64)
    if seq.ndim != 2 or seq.shape[1] != 3 or len(seq) == 0 or start.shape != (3,):
        raise ValueError(
            f"seq must be (n >= 1, 3) positions and start (3,), got {seq.shape} and {start.shape}."
        )
    if not (np.isfinite(fps) and fps > 0 and np.isfinite(s) and s > 0):
        raise ValueError(f"fps and s must be positive, got {fps} and {s}.")
    gap = start - seq[0]
    w = np.clip((np.arange(len(seq)) + 1) / (s * fps), 0, 1)
    return seq + (0.5 * (1 + np.cos(np.pi * w)))[:, None] * gap


def idle_motion(p, n, rng, amp=0.004):
    """(n, 3) an idle hand at p: a 0.3 Hz sway of ``amp`` m per axis with random phases."""
    return p + sway(np.arange(n), rng.uniform(0, 2 * np.pi, 3), amp)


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


def _subject(rng, xrng, config: TableTaskConfig, k: int) -> dict:
    """One subject's parameters.

    ``rng`` draws the parameters of the narrow generator, in its order (it then goes on to
    draw the demonstrations); ``xrng`` draws the wide axes and the hesitations, so that the
    narrow preset reproduces the earlier data exactly.
    """
    J = KINECT_UPPER_10.n_joints
    hands = {_J["hand_left"], _J["hand_right"], _J["wrist_left"], _J["wrist_right"]}
    jitter = np.array(
        [rng.uniform(*(config.jitter_hand if j in hands else config.jitter_body)) for j in range(J)]
    )
    subj = dict(
        name=f"s{k:02d}",
        height=rng.uniform(*config.height_range),
        speed=rng.uniform(*config.speed_range),
        curvature=rng.uniform(*config.curvature),
        priority={a: float(rng.normal()) for a in config.ids},
        bias=rng.normal(0, config.bias_sigma, (J, 3)),
        jitter=jitter,
        seat_y=rng.normal(0, 0.02),
    )
    dominant = "left" if xrng.random() < config.left_handed else "right"
    rest = {
        side: np.array([xrng.uniform(*r) for r in (config.rest_dx, config.rest_dy, config.rest_dz)])
        for side in ("right", "left")
    }
    peak_time = float(xrng.uniform(*config.peak_time))
    subj.update(
        dominant=dominant,
        crossover=xrng.uniform(*config.crossover),
        rest_offset=rest,
        shoulder_offset=xrng.uniform(*config.shoulder_offset),
        lift_scale=xrng.uniform(*config.lift_scale),
        peak_time=peak_time,
        warp=_warp_coefficient(peak_time),
        hesitation=xrng.uniform(*config.hesitation),
        xrng=xrng,
    )
    return subj


def _subject_meta(subj) -> dict:
    """The drawn parameters of a subject, JSON-ready (``db.meta["subjects"]``)."""
    keys = ("height", "speed", "curvature", "seat_y", "crossover", "shoulder_offset")
    out = {k: float(subj[k]) for k in keys + ("lift_scale", "peak_time", "hesitation")}
    out["dominant"] = subj["dominant"]
    out["rest_offset"] = {s: [float(v) for v in o] for s, o in subj["rest_offset"].items()}
    return out


def body_poses(hand_r, hand_l, subj, config):
    """Full KINECT_UPPER_10 poses (T, 10, 3) from both hands' trajectories (T, 3), m."""
    H = subj["height"]
    T = len(hand_r)
    sh_h = 0.30 * H / 1.75 + subj["shoulder_offset"]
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


def _hand_for(target_y: float, subj) -> str:
    """The hand that takes an object at lateral position target_y (handedness rule)."""
    mid, cross = subj["seat_y"], subj["crossover"]
    if subj["dominant"] == "right":
        return "right" if target_y >= mid - cross else "left"
    return "left" if target_y <= mid + cross else "right"


def rest_positions(subject: dict, config: TableTaskConfig) -> dict[str, np.ndarray]:
    """Rest position (3,) of each hand ("right", "left") of a subject, m."""
    rest = {
        "right": np.array([config.person_x - 0.25, 0.15 + subject["seat_y"], 0.03]),
        "left": np.array([config.person_x - 0.25, -0.15 + subject["seat_y"], 0.03]),
    }
    return {s: p + subject["rest_offset"][s] for s, p in rest.items()}


def action_motion(
    rng, subject: dict, config: TableTaskConfig, rest, target, lead_in=True, reach_via=None
):
    """One ``Take`` action's hand motion at ``config.fps``: idle, reach, grasp, carry to the
    bin, let go and return to rest (without bins: carry back to rest).

    The hand is chosen by the subject's handedness rule; the other hand idles. Shared by
    ``table_task`` and the closed loop's simulated person (``iamp_jax.sim``).

    Args:
      rng: numpy Generator (the draws are those of ``table_task``).
      subject: a subject from ``draw_subject``.
      config: the task configuration.
      rest: {"right", "left"} rest positions (3,), m (``rest_positions``).
      target: (3,) hand position at the grasp, m.
      lead_in: start with the idle before the reach (False: reach at once, drawing no
        idle; the closed loop's "blocking" person).
      reach_via: (3,) a point the reach passes through at mid-course, m, instead of its
        drawn lift and lateral bump (the closed loop's blocking person puts the hand
        into the robot's path). The draws are made either way, so the rest of the
        motion is the same.

    Returns:
      ``(side, hand (n, 3), other (n, 3), phases)``: the moving hand's name, both hands'
      positions, and the frame index where the reach starts, the grasp starts, the carry
      starts and the hand lets go of the object (over its bin; without bins, the end).
    """
    fps = config.fps
    xrng, warp = subject["xrng"], subject["warp"]

    def nframes(lo_hi, scale=1.0):
        return max(2, int(round(rng.uniform(*lo_hi) * scale * fps)))

    def lift():
        return rng.uniform(*config.lift) * subject["lift_scale"]

    target = np.asarray(target, np.float64)
    side = _hand_for(target[1], subject)
    other = "left" if side == "right" else "right"
    speed = subject["speed"]
    lateral = rng.normal(0, 1) * subject["curvature"]
    seq = [idle_motion(rest[side], nframes(config.idle, speed), rng)] if lead_in else []
    n_reach, pause = nframes(config.reach_duration, speed), None
    if xrng.random() < subject["hesitation"]:
        at = xrng.uniform(*config.hesitation_at)
        extra = max(1, int(round(xrng.uniform(*config.hesitation_s) * fps)))
        depth = xrng.uniform(*config.hesitation_depth)
        n_total = n_reach + extra
        pause = (at, extra / n_total, depth, _RAMP_S * fps / n_total)
        n_reach = n_total
    reach_at = sum(len(x) for x in seq)
    seq.append(_move(rest[side], target, n_reach, lift(), lateral, warp, pause, reach_via))
    grasp_at = reach_at + len(seq[-1])
    seq.append(idle_motion(target, nframes(config.grasp_dwell, speed), rng, amp=0.002))
    carry_at = grasp_at + len(seq[-1])
    bin_at = bin_position(config, target)
    away = rest[side] if bin_at is None else bin_at
    # a move to or from the bin lasts in proportion to its length against the reach's, so
    # that it keeps the reach's peak speed (min-jerk: 1.875 D / T)
    reach_d = max(float(np.linalg.norm(target - rest[side])), 0.1)
    slower = lambda a, b: max(1.0, float(np.linalg.norm(b - a)) / reach_d)  # noqa: E731
    k = speed if bin_at is None else speed * slower(target, away)
    seq.append(_move(target, away, nframes(config.reach_duration, k), lift(), -0.5 * lateral, warp))
    if bin_at is not None:  # let go over the bin, then back to rest
        seq.append(idle_motion(bin_at, nframes(config.drop_dwell, speed), rng, amp=0.002))
        drop_at = sum(len(x) for x in seq)
        k = speed * slower(bin_at, rest[side])
        seq.append(_move(bin_at, rest[side], nframes(config.reach_duration, k), lift(), 0.0, warp))
    hand_seq = np.concatenate(seq)
    if bin_at is None:
        drop_at = len(hand_seq)
    other_seq = idle_motion(rest[other], len(hand_seq), rng)
    return side, hand_seq, other_seq, (reach_at, grasp_at, carry_at, drop_at)


def bin_position(config: TableTaskConfig, target) -> np.ndarray | None:
    """(3,) the bin (``TableTaskConfig.bins``) an object taken at ``target`` (3,) goes to:
    the one on its side of the body midline (y = 0), m; None without bins."""
    if config.bins is None:
        return None
    dx, y, z = config.bins[0] if float(np.asarray(target)[1]) < 0 else config.bins[1]
    return np.array([config.person_x - dx, y, z], np.float64)


def _demonstration(
    rng, subj, config: TableTaskConfig, objects, order, behaviour: str = "normal"
) -> tuple[np.ndarray, np.ndarray]:
    rest = rest_positions(subj, config)
    frames = {"right": [], "left": []}
    labels = []
    ids = list(config.ids)
    fps = config.fps
    for obj_id in order:
        a = ids.index(obj_id)
        target = objects[a] + np.array([0.0, 0.0, 0.03])
        lead_in, via = True, None
        if behaviour == "waving":  # the take's lead-in: a wave from where the hands are
            t = np.arange(max(2, int(round(rng.uniform(*config.wave_s) * fps)))) / fps
            for s, phase in (("right", 0.0), ("left", np.pi)):
                start = frames[s][-1][-1] if frames[s] else rest[s]
                frames[s].append(blend_from(wave_path(rest[s], t, phase), start, fps, 0.5))
            labels.append(np.full(len(t), a))
        elif behaviour == "blocking":  # at once, over another object's target
            others = [j for j in range(len(ids)) if j != a] or [a]
            cross = objects[others[int(rng.integers(len(others)))]]
            lead_in, via = False, cross + np.array([0.0, 0.0, config.block_height])
        side, hand_seq, other_seq, _ = action_motion(
            rng, subj, config, rest, target, lead_in=lead_in, reach_via=via
        )
        other = "left" if side == "right" else "right"
        if behaviour != "normal":  # continue from where the last motion left the hands
            for s, seq in ((side, hand_seq), (other, other_seq)):
                if frames[s]:
                    seq[:] = blend_from(seq, frames[s][-1][-1], fps)
        frames[side].append(hand_seq)
        frames[other].append(other_seq)
        labels.append(np.full(len(hand_seq), a))
    tail = max(2, int(round(rng.uniform(*config.idle) * config.fps)))
    for s in ("right", "left"):
        frames[s].append(idle_motion(rest[s], tail, rng))
    labels.append(np.full(tail, labels[-1][-1]))
    poses = body_poses(
        np.concatenate(frames["right"]), np.concatenate(frames["left"]), subj, config
    )
    return poses, np.concatenate(labels)


def observe(rng, truth, subject: dict, config: TableTaskConfig, dropout=None):
    """Kinect v1 observation model: bias, jitter, depth noise, inferred joints, dropouts.

    Shared by ``table_task`` (whole demonstrations) and the closed loop's online sensor
    (``iamp_jax.sim``, one frame at a time: pass the returned dropout state back in).

    Args:
      rng: numpy Generator.
      truth: (T, J, 3) noise-free joint positions, m.
      subject: a subject from ``draw_subject`` (its bias and jitter levels).
      config: the noise parameters.
      dropout: None (start the dropout chain from its stationary distribution) or the
        chain's state (bool: in a dropout) after the previous frame.

    Returns:
      ``(obs (T, J, 3) with NaN where untracked, valid (T, J), inferred (T, J), state)``.
    """
    T, J, _ = truth.shape
    obs = truth + subject["bias"][None]
    obs = obs + rng.normal(size=(T, J, 3)) * subject["jitter"][None, :, None]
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
    state = bool(dropout) if dropout is not None else False
    if config.dropout_fraction > 0:
        p_end = 1.0 / max(config.dropout_run_s * config.fps, 1.0)
        f = config.dropout_fraction
        p_start = f * p_end / (1 - f)
        if dropout is None:
            state = rng.random() < f
        for t in range(T):
            state = (rng.random() >= p_end) if state else (rng.random() < p_start)
            if state:
                valid[t] = False
    obs[~valid] = np.nan
    return obs, valid, inferred & valid, bool(state)


def draw_subject(config: TableTaskConfig | None = None, seed: int = 0, name: str = "sim"):
    """One subject's parameters, drawn as ``table_task`` draws its subjects.

    A seed that no training database used gives a person the predictor never saw (the
    closed loop's simulated person). The returned dict is what ``action_motion``,
    ``body_poses`` and ``observe`` take; its JSON-ready summary is ``subject_summary``.
    """
    config = config or TableTaskConfig()
    srng, xrng = np.random.default_rng(seed), np.random.default_rng([seed, 1])
    subj = _subject(srng, xrng, config, 0)
    subj["name"] = name
    subj["rng"] = srng
    return subj


def subject_summary(subject: dict) -> dict:
    """The drawn parameters of a subject, JSON-ready (as in ``db.meta["subjects"]``)."""
    return _subject_meta(subject)


def table_task(config: TableTaskConfig | None = None, seed: int = 0, **overrides) -> MotionDatabase:
    """Generate the synthetic table-task database (the paper's simulated benchmark).

    Args:
      config: a TableTaskConfig (default: 1x4, order "(0,1)->(2,3)", 6 subjects x 4 demos).
      seed: random seed; the output is a deterministic function of (config, seed).
      **overrides: fields of TableTaskConfig to change, e.g. ``arrangement="2x2"``.

    Returns:
      A MotionDatabase on ``KINECT_UPPER_10`` with ``action_names`` "take_<id>". Each
      demonstration carries its objects and its noise-free ``truth``; ``meta["subjects"]``
      maps each subject id to its drawn parameters (height, duration factor ``speed``,
      ``curvature``, ``seat_y``, ``dominant`` hand, ``crossover``, ``shoulder_offset``,
      ``lift_scale``, ``peak_time``, ``hesitation`` probability, per-hand
      ``rest_offset``; m, s and fractions as in ``TableTaskConfig``).

    Examples:
      >>> from iamp_jax.human import synthetic
      >>> db = synthetic.table_task(n_subjects=2, demos_per_subject=1, seed=0)
      >>> db.action_names
      ('take_0', 'take_1', 'take_2', 'take_3')
      >>> narrow = synthetic.table_task(synthetic.TableTaskConfig.narrow(), n_subjects=2)
      >>> narrow.meta["subjects"]["s00"]["dominant"]
      'right'
    """
    config = dataclasses.replace(config or TableTaskConfig(), **overrides)
    order = config.task_order
    rng = np.random.default_rng(seed)
    objects = arrangement_positions(config)
    demos, subjects = [], {}
    for k in range(config.n_subjects):
        sseed = int(rng.integers(2**63))
        srng, xrng = np.random.default_rng(sseed), np.random.default_rng([sseed, 1])
        subj = _subject(srng, xrng, config, k)
        subjects[subj["name"]] = _subject_meta(subj)
        for _ in range(config.demos_per_subject):
            seq = order.sample(srng, subj["priority"], config.preference_strength)
            shows = config.behaviour if len(demos) % 2 else "normal"
            truth, labels = _demonstration(srng, subj, config, objects, seq, shows)
            if config.noise:
                obs, valid, inferred, _ = observe(srng, truth, subj, config)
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
        subjects=subjects,
    )
    names = tuple(f"take_{i}" for i in config.ids)
    return MotionDatabase(tuple(demos), KINECT_UPPER_10, names, meta)
