"""What a closed-loop episode records, step by step (``Episode.steps``), fetch by fetch
(``Episode.fetches``) and object by object (``Episode.deliveries``): typed, frozen
records.

- ``StepRecord``: one step of the loop: its time and phase, and what its stages did (the
  dwell or last-second re-check, the plan's outcome, the hand the prediction showed, the
  committed track's flange path ahead), with the scores ``_measure`` adds at the end;
- ``Check``: a re-check of what the robot will do against the latest prediction;
- ``PlanOutcome``: what planning the move did (``_stages._plan_move``), with ``Failure``
  for the failed plan's own check;
- ``Fetch``: one robot fetch (a Q-learning step, ``Fetch.transition``), and ``Delivery``:
  one object released for the person, with when it was there and when it was taken;
- ``HandRecord``: what the MHD figures score of one prediction (``_obstacle.hand_record``),
  ``HandScore``: its score against the truth (``_obstacle.score_hand``), and
  ``HandPlot``: the right hand at its horizon beside the truth (the demo's plot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import task

__all__ = [
    "Check", "Delivery", "Failure", "Fetch", "HandPlot", "HandRecord", "HandScore", "PlanOutcome",
    "StepRecord",
]  # fmt: skip


@dataclass(frozen=True, slots=True)
class Check:
    """A re-check, as executed, of what the robot will do against the latest prediction
    (``LoopConfig.recheck``): a dwell's held pose, or a move's committed last second."""

    ok: bool
    """Whether it passed ``verify`` (the bound within 1 - delta, the limits kept)."""
    bound: float
    """Its largest collision bound over the window."""
    what: str | None = None
    """The dwell re-checked ("grasp" or "release"); None for a move's last second."""


@dataclass(frozen=True, slots=True)
class Failure:
    """Why a plan that was not ok failed: its own check as executed."""

    limits: bool
    """Whether it kept the velocity and acceleration limits."""
    bound: float
    """Its largest collision bound over the window."""
    clearance: float
    """Its smallest static clearance, m."""


@dataclass(frozen=True, slots=True)
class PlanOutcome:
    """What planning a move did in one step (``_stages._plan_move``)."""

    status: int
    """The planner's status (``planner.OK``, ``INFEASIBLE``, ...)."""
    bound: float
    """The returned plan's largest collision bound."""
    plan_ms: float
    """Planning time (the detour rule's plans included), ms."""
    braking: bool
    """No plan, committed motion or straight line passed: the arm braked (or escaped)."""
    refused: bool
    """An ok plan whose spline failed as executed."""
    kept: bool
    """The committed motion or the straight line still passed and ran."""
    escape: bool
    """Braking broke the bound too, so the least risky executable motion ran."""
    duration: float
    """The move's remaining time from the plan's start, s."""
    why: Failure | None
    """The failed plan's check as executed (None: the plan ran)."""
    start: float
    """When the plan starts (the step's end), s."""
    detour: float | None
    """The detour rule's measure (None: the rule did not run)."""
    yielded: bool
    """The detour rule braked to let the person pass."""


@dataclass(frozen=True, slots=True)
class HandRecord:
    """What the MHD figures score of one prediction made at sensed frame ``k``
    (``_obstacle.hand_record``); n_f frames, J joints, A actions."""

    k: int
    """The last sensed frame the prediction used."""
    mean: np.ndarray
    """(n_f, J, 3) the eq. 4 mixture's mean, m."""
    sd: np.ndarray
    """(n_f, J, 3) its standard deviation, m."""
    cv: np.ndarray
    """(n_f, J, 3) constant velocity over the same frames, m."""
    hold: np.ndarray
    """(J, 3) the current pose, held still, m."""
    proba: np.ndarray
    """(A,) the action hypotheses' weights."""
    hands_mean: np.ndarray
    """(A, n_f, 2, 3) per hypothesis, the hands' mean (right, left), m."""
    hands_sd: np.ndarray
    """(A, n_f, 2, 3) per hypothesis, the hands' sd, m."""
    waiting: bool = False
    """The person could only be waiting (the plan held their current pose)."""
    objects: np.ndarray | None = None
    """(n_objects, 3) the object positions the prediction was given, m."""


@dataclass(frozen=True, slots=True)
class HandScore:
    """The moving hand of one prediction against the truth (``_obstacle.score_hand``), m."""

    k: int
    """The last sensed frame the prediction used."""
    joint: int
    """The moving hand's joint index."""
    mhd: float
    """MHD of the mixture's mean over the horizon."""
    mhd_cv: float
    """MHD of constant velocity."""
    mhd_hold: float
    """MHD of the pose held still."""
    sd_end: float
    """At the horizon's last frame, the RMS over the axes of the mixture's sd."""
    err_end: float
    """There, the RMS over the axes of its mean's error."""


@dataclass(frozen=True, slots=True)
class HandPlot:
    """The right hand at a prediction's horizon (the demo's prediction plot)."""

    t: float
    """The horizon's time, s."""
    mean: np.ndarray
    """(3,) the mixture's mean, m."""
    sd: np.ndarray
    """(3,) its sd, m."""
    truth: np.ndarray
    """(3,) the true hand, m."""


@dataclass(frozen=True, slots=True)
class StepRecord:
    """One step of the loop (``Episode.steps``): ``plan_step`` makes it, ``execute`` adds
    the track ahead, ``_measure`` the scores."""

    t: float
    """The step's start, s."""
    what: str | None
    """The robot's phase ("pick", "grasp", "place", "release", "home"; None: idle)."""
    dwell: Check | None = None
    """The re-check of the dwell under way (None: none ran)."""
    recheck: Check | None = None
    """The re-check of a move's last second (None: none ran)."""
    plan: PlanOutcome | None = None
    """What planning the move did (None: nothing was planned)."""
    hand: HandRecord | None = None
    """The prediction's hand record (None: no prediction, or a joint never tracked)."""
    predict_ms: float | None = None
    """The prediction's time, ms (None: none ran)."""
    track_flange: np.ndarray | None = None
    """(m, 3) the committed track's flange over the next ``TRACK_AHEAD_S``, m."""
    hand_score: HandScore | None = None
    """``hand`` scored against the truth (None: no hand moved)."""
    hand_plot: HandPlot | None = None
    """``hand`` at its horizon beside the truth (None: past the episode's end)."""

    @property
    def status(self) -> int | None:
        """The planner's status, or None where the step did not plan."""
        return None if self.plan is None else self.plan.status

    @property
    def bound(self) -> float | None:
        """The plan's largest collision bound, or None where the step did not plan."""
        return None if self.plan is None else self.plan.bound


@dataclass(frozen=True, slots=True)
class Fetch:
    """One robot fetch (``Fetch_i``) of an episode: one MDP step of the task policy."""

    state: tuple[int, ...]
    """(m_h + m_r,) the progress state where the policy chose it (the person's counts,
    then the robot's)."""
    action: int
    """The object fetched."""
    start: float
    """When it started, s."""
    delay: float = 0.0
    """Its measured execution delay (braking, yields), s."""
    after: tuple[int, ...] | None = None
    """The progress state when the robot could choose again (None: under way)."""

    def transition(self, model, next_proba=None):
        """This fetch as the Q-learning step ``task.Transition`` (p, a_r, R, p'): R is
        ``task.task_reward`` of the measured delay (eq. 5's R_prep less the delay)."""
        if self.after is None:
            raise ValueError("the fetch is still under way: it has no next progress state.")
        r_prep = task.prep_reward(model, self.state, self.action, next_proba)
        reward = task.task_reward(model, self.state, self.action, self.delay, next_proba)
        return task.Transition(self.state, self.action, reward, self.after, r_prep, self.delay)

    def to_json(self) -> dict:
        """The fetch as plain JSON types (``from_json`` inverts it)."""
        after = None if self.after is None else [int(x) for x in self.after]
        return dict(state=[int(x) for x in self.state], action=int(self.action),
                    start=float(self.start), delay=float(self.delay), after=after)  # fmt: skip

    @classmethod
    def from_json(cls, d: dict) -> Fetch:
        """The inverse of ``to_json``."""
        after = d.get("after")  # (records written before ``start`` was kept lack it)
        start = float(d.get("start", float("nan")))
        after = None if after is None else tuple(int(x) for x in after)
        state = tuple(int(x) for x in d["state"])
        return cls(state, int(d["action"]), start, float(d["delay"]), after)


@dataclass(frozen=True, slots=True)
class Delivery:
    """One object the robot released for the person (``Episode.deliveries``), s."""

    obj: int
    """The object."""
    released_s: float
    """When the gripper let go of it."""
    delivered_s: float | None = None
    """When it was there for the person: the gripper ``clear_m`` away, or the arm parked
    (None: never)."""
    grasped_s: float | None = None
    """When the person's hand closed on it (None: never)."""
