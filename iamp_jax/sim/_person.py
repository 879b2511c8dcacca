"""The reactive simulated person and their Kinect sensor (paper VII; issue 6/8 item 3).

The person is an online agent stepped with the scene, not a recorded sequence. They sit
across the table (the synthetic demonstrator's world frame) and perform the task order
with the demonstrator's motion model (``human.synthetic.action_motion``) and a subject
drawn from a seed that no training database used. At every action boundary they decide
what to do next from what is on the table now:

- an action ``Take_i`` can start only once the robot has delivered object ``i`` (the
  paper: "the human waits till the robot delivers the object"); among the allowed next
  actions whose objects are there, they pick by their personal preference (softmax of
  their priorities, as ``TaskOrder.sample``); with none there, they wait at rest in steps
  of ``wait_s`` and the waiting time is recorded;
- ``behaviour="blocking"`` (paper VII.B: the person "intentionally starts moving his arm
  to a soda can at a target location, blocking the robot's initially planned
  trajectory, when the robot is delivering another can"): with a delivered object ready,
  they hold off until the robot, delivering another one, comes within ``block_within``
  of its destination, then reach at once (no idle lead-in) for the delivered object
  nearest that destination, through the robot's path: at mid-reach the hand passes
  ``block_height`` m above the destination, under the robot's flange (it places from
  30 cm above the table);
- ``behaviour="waving"`` (Table II): while they wait they wave both hands over the table
  in front of them (a 0.5 Hz lateral sweep, +-15 cm, 10-25 cm forward), which covers the
  delivery targets; they make room for the robot: while its flange is within
  ``room_within`` of a delivery target (horizontally), their hands settle back to rest;
- every idle person makes a little room while the gripper is over the targets: their
  resting hands settle ``room_back`` towards them.

Once an action starts, its whole motion is committed (reach, grasp, carry to the bin,
return); the object travels with the hand from the grasp until it is let go over the bin.
Motion is generated at the sensor rate (15 Hz) and interpolated linearly in between, so
MuJoCo can query the true pose at its physics rate.
"""

from __future__ import annotations

import numpy as np

from ..human import synthetic
from ..task import TaskOrder

__all__ = ["SimulatedPerson", "KinectSensor", "BEHAVIOURS"]

BEHAVIOURS = synthetic.BEHAVIOURS


class SimulatedPerson:
    """A reactive person performing ``order`` at the table.

    Args:
      task: the synthetic task configuration (arrangement, body and noise models).
      subject: a subject from ``synthetic.draw_subject`` (held out from training).
      order: the partial-order task (object ids of ``task.ids``).
      behaviour: "normal", "blocking" or "waving" (module docstring).
      wait_s: re-check period while waiting for a delivery, s (default 0.2).
      seed: random seed of the motion draws (default 0).
      block_height: height of the blocking reach's mid-course point above the robot's
        destination, m (default 0.2).
      block_within: the blocking person reaches once the robot's flange is this close
        to its destination (horizontally), m (default 0.30; > 0).
      room_within: the waving person rests their hands while the robot's flange is this
        close to a delivery target (horizontally), m (default 0.35; > 0).
      room_back: while the flange is within ``room_within`` of a delivery target, an idle
        person's hands also settle this far back from their rest positions (towards
        them), m (default 0.08): people give a robot that comes to deliver a little room.

    Why these defaults, as measured: docs/closed-loop.md, "The simulated person's
    defaults".
    """

    def __init__(
        self,
        task: synthetic.TableTaskConfig,
        subject: dict,
        order: TaskOrder,
        behaviour: str = "normal",
        wait_s: float = 0.2,
        seed: int = 0,
        block_height: float = 0.2,
        block_within: float = 0.30,
        room_within: float = 0.35,
        room_back: float = 0.08,
    ):
        if behaviour not in BEHAVIOURS:
            raise ValueError(f"behaviour must be one of {BEHAVIOURS}, got {behaviour!r}.")
        for name, v in (("block_within", block_within), ("room_within", room_within)):
            if not v > 0:
                raise ValueError(f"{name} must be > 0 m, got {v}.")
        if set(order.actions) != set(task.ids):
            raise ValueError(
                f"the task order uses objects {sorted(order.actions)} but the arrangement "
                f"{task.arrangement} has {sorted(task.ids)}."
            )
        self.task, self.subject, self.order, self.behaviour = task, subject, order, behaviour
        self.fps = float(task.fps)
        self.ids = tuple(task.ids)
        self.targets = synthetic.arrangement_positions(task)
        """(A, 3) where the robot delivers each object (the arrangement), m."""
        self.rest = synthetic.rest_positions(subject, task)
        self.block_height, self.block_within = float(block_height), float(block_within)
        self.room_within = float(room_within)
        if not room_back >= 0:
            raise ValueError(f"room_back must be >= 0 m, got {room_back}.")
        self.room_back = float(room_back)
        self._room = False  # the robot is over the targets: the person makes room
        self._idle_room = False  # whether the current idle motion makes room
        self._rng = np.random.default_rng(seed)
        self._wait_frames = max(1, int(round(wait_s * self.fps)))
        self._hands = {"right": [], "left": []}
        self._labels: list[int] = []
        self._poses = np.zeros((0, 10, 3))
        self._events: list[tuple[int, str, int]] = []  # (frame, "grasp"|"drop"|"done", id)
        self.done_actions: list[int] = []
        """Object ids taken so far, in order."""
        self.waiting_s = 0.0
        """Time spent waiting for a delivery, s."""
        self._wave_k = 0
        self._wave_start: dict = {}
        self._idle_k = 0  # frames into the current run of idle chunks
        self._idle_start: dict = {}
        self._idle_phase: dict = {}
        self._carry: dict = {}

    # ---- time ------------------------------------------------------------------------

    @property
    def n_frames(self) -> int:
        return len(self._labels)

    def advance(
        self, t: float, delivered, robot_delivering: bool = False, robot_goal=None, robot_at=None
    ):
        """Generate the motion up to time ``t`` (s), deciding at each action boundary.

        Args:
          t: time to cover, s.
          delivered: object ids the robot has delivered to their targets so far.
          robot_delivering: the robot is moving to deliver an object now.
          robot_goal: (3,) the table point it delivers that object to, m; the blocking
            person reaches for the delivered object nearest it (None: by preference).
          robot_at: (3,) the robot's flange now, m (None: the blocking person reaches as
            soon as the robot sets off, and the waving person never makes room).
        """
        delivered = set(int(i) for i in delivered)
        goal = None if robot_goal is None else np.asarray(robot_goal, np.float64)
        at = None if robot_at is None else np.asarray(robot_at, np.float64)[:2]
        if robot_delivering and goal is not None and at is not None:
            robot_delivering = bool(np.linalg.norm(at - goal[:2]) <= self.block_within)
        # the waving person makes room while the gripper is over the delivery targets
        near = np.inf if at is None else np.linalg.norm(self.targets[:, :2] - at, axis=1).min()
        self._room = bool(near <= self.room_within)
        need = int(np.floor(t * self.fps)) + 2  # frames k with k / fps <= t, plus one
        while self.n_frames < need:
            self._decide(delivered, robot_delivering, goal)

    def _decide(self, delivered, robot_delivering, goal=None):
        done = [i for i in self.done_actions]
        options = [a for a in self.order.allowed_next(done) if a in delivered]
        if not self.order.allowed_next(done):
            self._idle(self._wait_frames, waiting=False)
            return
        if options and self.behaviour == "blocking":
            # reach while the robot delivers another object, if it still will
            more = len(delivered) < len(self.ids)
            if more and not robot_delivering:
                self._idle(self._wait_frames, waiting=True)
                return
        if not options:
            self._idle(self._wait_frames, waiting=True)
            return
        block = self.behaviour == "blocking" and robot_delivering
        if block and goal is not None:  # into the robot's path, on purpose
            near = [np.linalg.norm(self.targets[self.ids.index(a)][:2] - goal[:2]) for a in options]
            pick = options[int(np.argmin(near))]
        else:
            pick = self._choose(options)
        via = None if goal is None or not block else goal + [0.0, 0.0, self.block_height]
        self._take(pick, lead_in=not block, via=via)

    def _choose(self, options):
        if len(options) == 1:
            return options[0]
        s = np.array([self.subject["priority"][a] for a in options]) * self.task.preference_strength
        p = np.exp(s - s.max())
        return options[self._rng.choice(len(options), p=p / p.sum())]

    def _append(self, right, left, label):
        k0 = self.n_frames
        self._hands["right"].extend(right)
        self._hands["left"].extend(left)
        self._labels.extend([label] * len(right))
        poses = synthetic.body_poses(np.asarray(right), np.asarray(left), self.subject, self.task)
        self._poses = np.concatenate([self._poses, poses])
        return k0

    def _idle(self, n, waiting):
        if waiting:
            self.waiting_s += n / self.fps
        k = self.n_frames + np.arange(n)
        if self.behaviour == "waving" and waiting and not self._room:
            if self._wave_k == 0:
                self._wave_start = {
                    s: np.asarray(h[-1]) if h else self.rest[s] for s, h in self._hands.items()
                }
            t = k / self.fps
            w = np.clip((self._wave_k + np.arange(n) + 1) / (0.5 * self.fps), 0, 1)[:, None]
            out = {}
            for side, phase in (("right", 0.0), ("left", np.pi)):
                path = synthetic.wave_path(self.rest[side], t, phase)
                start = self._wave_start[side]
                out[side] = (start + w * (path - start)).tolist()
            self._wave_k += n
            self._idle_k = 0
            self._append(out["right"], out["left"], -1)
            return
        self._wave_k = 0
        if self._idle_k == 0:  # a new run of idle chunks: where the hands are, sway phases
            self._idle_start = {
                s: np.asarray(h[-1]) if h else self.rest[s] for s, h in self._hands.items()
            }
            self._idle_phase = {s: self._rng.uniform(0, 2 * np.pi, 3) for s in self._hands}
        # one continuous motion over the whole run, however many chunks it takes: settle
        # back to rest (if the hand is elsewhere, after waving) and sway there
        kk = self._idle_k + np.arange(n)
        w = np.clip((kk + 1) / (0.6 * self.fps), 0, 1)[:, None]
        back = np.array([self.room_back if self._room else 0.0, 0.0, 0.0])
        if self._room != self._idle_room:  # the gripper came or went: settle anew
            self._idle_room = self._room
            if self._idle_k > 0:
                self._idle_start = {s: np.asarray(h[-1]) for s, h in self._hands.items()}
                self._idle_k, kk = 0, np.arange(n)
                w = np.clip((kk + 1) / (0.6 * self.fps), 0, 1)[:, None]
        out = {}
        for side in ("right", "left"):
            start = self._idle_start[side]
            rest = self.rest[side] + back
            goal = rest + synthetic.sway(kk, self._idle_phase[side], fps=self.fps)
            out[side] = (start + w * (goal - start)).tolist()
        self._idle_k += n
        self._append(out["right"], out["left"], -1)

    def _continue_from(self, seq, side):
        """(n, 3) ``seq`` started where the hand is: the gap between the hand's last
        position and ``seq[0]`` (a waving hand, or the idle sway's phase) fades out over
        0.6 s with a cosine, instead of a jump in the first frame."""
        if not self._hands[side]:
            return np.asarray(seq, np.float64)
        return synthetic.blend_from(seq, self._hands[side][-1], self.fps)

    def _take(self, obj, lead_in=True, via=None):
        a = self.ids.index(obj)
        target = self.targets[a] + np.array([0.0, 0.0, 0.03])
        side, hand, other, (reach, grasp, carry, drop) = synthetic.action_motion(
            self._rng, self.subject, self.task, self.rest, target, lead_in=lead_in,
            reach_via=via,
        )  # fmt: skip
        right, left = (hand, other) if side == "right" else (other, hand)
        right, left = self._continue_from(right, "right"), self._continue_from(left, "left")
        self._idle_k = 0
        k0 = self._append(list(right), list(left), a)
        self._events.append((k0 + carry, "grasp", obj))
        self._events.append((k0 + drop, "drop", obj))
        self._events.append((k0 + len(hand), "done", obj))
        self._carry[obj] = (k0 + carry, k0 + drop, side)
        self.done_actions.append(obj)  # decided: the next decision follows this motion

    # ---- queries at any time ------------------------------------------------------------

    def _frame(self, t):
        x = t * self.fps
        k = int(np.floor(x))
        if k + 1 >= self.n_frames:
            raise ValueError(
                f"the person's motion covers {self.n_frames / self.fps:.2f} s; call "
                f"advance({t:.2f}, ...) first."
            )
        return k, x - k

    def pose(self, t: float) -> np.ndarray:
        """(J, 3) true joint positions at time t (linear between frames), m."""
        k, w = self._frame(t)
        return (1 - w) * self._poses[k] + w * self._poses[k + 1]

    def frame_pose(self, k: int) -> np.ndarray:
        """(J, 3) true pose at frame k (time k / fps)."""
        return self._poses[k]

    def label(self, k: int) -> int:
        """Action index performed at frame k (-1 while waiting or idle)."""
        return self._labels[k]

    def progress(self, t: float) -> np.ndarray:
        """(A,) counts of actions completed by time t (the predictor's progress state)."""
        out = np.zeros(len(self.ids), np.int64)
        for k, kind, obj in self._events:
            if kind == "done" and k <= t * self.fps:
                out[self.ids.index(obj)] += 1
        return out

    def last_done_frame(self, k: int) -> int:
        """The frame at which the latest action finished by frame k ended (at rest), or
        -1 if none had."""
        ends = [e for e, kind, _ in self._events if kind == "done" and e <= k]
        return max(ends, default=-1)

    def completion_time(self) -> float | None:
        """Time the last action ends, s (None before it is decided)."""
        ends = [k for k, kind, _ in self._events if kind == "done"]
        if len(ends) < len(self.ids):
            return None
        return max(ends) / self.fps

    def grasp_time(self, obj: int) -> float | None:
        """Time the hand closes on object ``obj``, s (None before that take is decided)."""
        if obj not in self._carry:
            return None
        return self._carry[obj][0] / self.fps

    def held_objects(self, t: float) -> dict[int, np.ndarray]:
        """{object id: (3,) position} of objects in the hand at time t (carry phase), m."""
        out = {}
        for obj, (k_grasp, k_done, side) in self._carry.items():
            if k_grasp <= t * self.fps < k_done:
                k, w = self._frame(t)
                h = np.asarray(self._hands[side])
                out[obj] = (1 - w) * h[k] + w * h[k + 1] - np.array([0.0, 0.0, 0.03])
        return out

    def taken(self, t: float) -> set[int]:
        """Objects the person has let go of by time t: in their bin (``bin_position``), or,
        without bins, back at rest when the Take action ended (off the table)."""
        return {obj for k, kind, obj in self._events if kind == "drop" and k <= t * self.fps}

    def bin_position(self, obj: int) -> np.ndarray:
        """(3,) where object ``obj`` rests once taken, m: its bin, or (without bins) beside
        the person, off the table."""
        target = self.targets[self.ids.index(obj)]
        at = synthetic.bin_position(self.task, target)
        if at is None:
            at = np.array([self.task.person_x + 0.05, -0.45 if target[1] < 0 else 0.45, 0.0])
        return at

    def moving_hand(self, k: int, n_f: int) -> int | None:
        """Joint index of the hand that moves most over frames [k, k + n_f], or None when
        neither moves more than 5 cm (the paper's "actively moving hand")."""
        from ..human import KINECT_UPPER_10

        best, dist = None, 0.05
        for name in ("hand_right", "hand_left"):
            j = KINECT_UPPER_10.joints.index(name)
            seg = self._poses[k : k + n_f + 1, j]
            d = float(np.max(np.linalg.norm(seg - seg[0], axis=1)))
            if d > dist:
                best, dist = j, d
        return best


class KinectSensor:
    """Online Kinect v1 model (``human.synthetic.observe``), one frame at a time.

    Bias, jitter, depth noise and inferred joints per the subject; whole-skeleton dropouts
    follow the same two-state Markov chain across frames.
    """

    def __init__(self, task: synthetic.TableTaskConfig, subject: dict, seed: int = 0):
        self.task, self.subject = task, subject
        self._rng = np.random.default_rng([seed, 7])
        self._state = None

    def sense(self, truth) -> tuple[np.ndarray, np.ndarray]:
        """One frame: ``(obs (J, 3) NaN where untracked, valid (J,))``."""
        truth = np.asarray(truth, np.float64)
        if not self.task.noise:
            return truth.copy(), np.ones(truth.shape[0], bool)
        obs, valid, _, self._state = synthetic.observe(
            self._rng, truth[None], self.subject, self.task, dropout=self._state
        )
        return obs[0], valid[0]
