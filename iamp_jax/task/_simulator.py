"""A cheap task-level simulator of the table task (paper VII) for training the task planner.

It models no motion, only timing: the person performs the task order (one allowed order
drawn per episode), each action taking a random duration; the robot performs one robot
action per decision, taking a random duration plus a delay from a ``DelayModel`` (the
closed loop fills it with measured delays); and the person waits whenever the next
action's requirement (``TaskModel.needs``) has not been delivered yet. That waiting is the
cost R_prep steers away from. The closed-loop runner in ``iamp_jax.sim`` is the real thing.

Assumptions (not from the paper): durations are log-normal around their means with
coefficient ``spread``; default means 2 s per human action (reach and place, paper-like
1.2-1.8 s reaches) and 3 s per robot fetch from the far side of the table.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ._mdp import NextProba, RewardWeights, TaskModel, _prep_from_human
from ._progress import progress_key

__all__ = ["DelayModel", "TaskSimulator", "Episode", "Transition"]

Policy = Callable[[tuple[int, ...]], int]
"""``policy(p) -> robot action id``, called whenever the robot is idle and may act."""


class DelayModel:
    """Execution delays d (s) per (progress state, robot action), measured or default.

    ``sample`` answers, in order of preference (``source`` says which):
    1. ``"exact"``: a delay drawn uniformly from those recorded at (p, a_r);
    2. ``"action"``: one drawn from those recorded for a_r in any state (if ``pool_actions``);
    3. ``"default"``: with probability ``default_prob`` an exponential delay of mean
       ``default_mean_s``, else 0 (the paper's R_delay = 0 when avoiding the person costs
       no time).

    Args:
      default_prob: probability of a delay when nothing is measured (default 0.1).
      default_mean_s: mean of that delay in seconds (default 1.0).
      pool_actions: back off to the delays of a_r recorded in other states.
    """

    def __init__(
        self, default_prob: float = 0.1, default_mean_s: float = 1.0, pool_actions: bool = True
    ):
        if not 0.0 <= default_prob <= 1.0:
            raise ValueError(f"default_prob must lie in [0, 1], got {default_prob}.")
        if not (np.isfinite(default_mean_s) and default_mean_s >= 0):
            raise ValueError(f"default_mean_s must be a finite number >= 0, got {default_mean_s}.")
        self.default_prob = float(default_prob)
        self.default_mean_s = float(default_mean_s)
        self.pool_actions = bool(pool_actions)
        self._exact: dict[tuple[tuple[int, ...], int], list[float]] = {}
        self._action: dict[int, list[float]] = {}

    def record(self, p, a_r: int, delay_s: float) -> None:
        """Add one measured delay (s, >= 0) of robot action a_r started in state p."""
        d = float(delay_s)
        if not np.isfinite(d) or d < 0:
            raise ValueError(f"delay_s must be a finite number of seconds >= 0, got {delay_s}.")
        self._exact.setdefault((progress_key(p), int(a_r)), []).append(d)
        self._action.setdefault(int(a_r), []).append(d)

    def measured(self, p, a_r: int) -> np.ndarray:
        """(k,) delays recorded at exactly (p, a_r), in seconds."""
        return np.asarray(self._exact.get((progress_key(p), int(a_r)), []), np.float64)

    def source(self, p, a_r: int) -> str:
        """Which level ``sample`` uses at (p, a_r): "exact", "action" or "default"."""
        if (progress_key(p), int(a_r)) in self._exact:
            return "exact"
        if self.pool_actions and int(a_r) in self._action:
            return "action"
        return "default"

    def mean(self, p, a_r: int) -> float:
        """Expected delay (s) at (p, a_r) under the model."""
        src = self.source(p, a_r)
        if src == "exact":
            return float(np.mean(self._exact[(progress_key(p), int(a_r))]))
        if src == "action":
            return float(np.mean(self._action[int(a_r)]))
        return self.default_prob * self.default_mean_s

    def sample(self, p, a_r: int, rng: np.random.Generator) -> float:
        """One delay (s) for robot action a_r started in state p."""
        src = self.source(p, a_r)
        if src == "exact":
            xs = self._exact[(progress_key(p), int(a_r))]
            return xs[rng.integers(len(xs))]
        if src == "action":
            xs = self._action[int(a_r)]
            return xs[rng.integers(len(xs))]
        if self.default_prob > 0 and rng.random() < self.default_prob:
            return float(rng.exponential(self.default_mean_s))
        return 0.0


@dataclass(frozen=True)
class Transition:
    """One robot decision = one MDP step (p_t, a_r, R, p_{t+1})."""

    p: tuple[int, ...]
    """(m_h + m_r,) progress state where the robot chose a_r."""
    a_r: int
    """Robot action id."""
    reward: float
    """R = w_prep R_prep - w_delay d."""
    p_next: tuple[int, ...]
    """Progress state when the robot could act again (or had nothing left)."""
    r_prep: float
    """R_prep of eq. 5."""
    delay_s: float
    """Execution delay d of a_r (s)."""


@dataclass(frozen=True)
class Episode:
    """One simulated run of the whole task."""

    transitions: tuple[Transition, ...]
    """The robot's MDP steps, in order."""
    completion_s: float
    """Time at which the last action (human or robot) completed (s)."""
    human_wait_s: float
    """Total time the person waited for a required robot action (s)."""
    human_order: tuple[int, ...]
    """The order in which the person performed the human actions."""
    robot_order: tuple[int, ...]
    """The order in which the robot performed its actions."""

    @property
    def delay_s(self) -> float:
        """Total robot execution delay (s)."""
        return float(sum(t.delay_s for t in self.transitions))


def _means(value, ids, name) -> np.ndarray:
    if isinstance(value, Mapping):
        missing = [a for a in ids if a not in value]
        if missing:
            raise ValueError(f"{name} lacks the actions {missing}; give a mean for every id {ids}.")
        out = np.array([float(value[a]) for a in ids])
    else:
        out = np.full(len(ids), float(value))
    if not np.all(np.isfinite(out)) or np.any(out <= 0):
        raise ValueError(f"{name} must be finite durations > 0 s, got {out}.")
    return out


@dataclass(frozen=True, eq=False)
class TaskSimulator:
    """Cheap task-level simulator (module docstring): timing only, no motion.

    T(p, a_r, p') is stochastic through the person's order and timing: p' is the progress
    when the robot becomes idle again, the human actions completed meanwhile included.

    R_prep (eq. 5) is evaluated at the person's progress counting the action under way as
    complete, so that n^h is an action the person has not started yet: this stands in for
    eq. 1's conditioning on the current action c^h, which the progress state alone does not
    hold. With ``lookahead`` (default) p(n^h) is ``upcoming_proba``: the next action the
    robot can still prepare, so that a robot ahead of the person is still rewarded for
    fetching in the person's order.
    """

    model: TaskModel
    """The task."""
    human_duration_s: float | Mapping[int, float] = 2.0
    """Mean duration of each human action (s): one value or {human id: value}."""
    robot_duration_s: float | Mapping[int, float] = 3.0
    """Mean duration of each robot action without delay (s): one value or {robot id: value}."""
    spread: float = 0.2
    """Coefficient of variation of the log-normal durations (0: deterministic)."""
    delays: DelayModel = field(default_factory=DelayModel)
    """Execution delays per (state, robot action)."""
    priority: Mapping[int, float] | None = None
    """Personal order preference {human id: score} (``TaskOrder.sample``)."""
    strength: float = 0.0
    """How strongly the preference is followed (``TaskOrder.sample``)."""
    lookahead: bool = True
    """R_prep with ``upcoming_proba`` (True) or the plain next-action probabilities."""

    def __post_init__(self):
        if not isinstance(self.model, TaskModel):
            raise ValueError(f"model must be a TaskModel, got {type(self.model).__name__}.")
        if not (np.isfinite(self.spread) and self.spread >= 0):
            raise ValueError(f"spread must be a finite number >= 0, got {self.spread}.")
        m = self.model
        object.__setattr__(
            self, "_h_mean", _means(self.human_duration_s, m.human_actions, "human_duration_s")
        )
        object.__setattr__(
            self, "_r_mean", _means(self.robot_duration_s, m.robot_actions, "robot_duration_s")
        )
        if self.priority is not None:
            missing = [a for a in m.human_actions if a not in self.priority]
            if missing:
                raise ValueError(f"priority lacks the human actions {missing}; score every one.")

    def _draw(self, mean: float, rng: np.random.Generator) -> float:
        if self.spread == 0:
            return float(mean)
        s = np.sqrt(np.log1p(self.spread**2))
        return float(mean * np.exp(s * rng.standard_normal() - 0.5 * s * s))

    def episode(
        self,
        policy: Policy,
        rng: np.random.Generator,
        next_proba: NextProba | None = None,
        weights: RewardWeights | None = None,
    ) -> Episode:
        """Roll out one episode.

        Args:
          policy: ``policy(p) -> robot action id`` among ``model.robot_options(p)``.
          rng: random generator (order, durations, delays, and nothing else).
          next_proba: p(n^h | p) for R_prep (eq. 5); default ``uniform_next_proba``.
          weights: w_prep, w_delay (default ``RewardWeights()``).

        Returns:
          The Episode: transitions, completion time and the person's total waiting time.
        """
        weights = RewardWeights() if weights is None else weights
        m = self.model
        mh = m.n_human
        seq = m.order.sample(rng, self.priority, self.strength)
        h = [0] * mh
        r = [0] * m.n_robot
        t = 0.0
        k = 0
        h_busy: tuple[float, int] | None = None
        r_busy: tuple[float, int] | None = None
        h_free = 0.0
        wait = 0.0
        pending = None
        out: list[Transition] = []
        robot_order: list[int] = []
        while True:
            if h_busy is None and k < len(seq):
                i = m._h_index[seq[k]]
                if all(r[j] for j in m._needs_idx[i]):
                    wait += t - h_free
                    h_busy = (t + self._draw(self._h_mean[i], rng), i)
                    k += 1
            if r_busy is None:
                p = tuple(h) + tuple(r)
                options = m._robot_options(h, r)
                if pending is not None and (options or all(r)):
                    out.append(Transition(pending[0], pending[1], pending[2], p, *pending[3:]))
                    pending = None
                if options:
                    a = policy(p)
                    if a not in options:
                        raise ValueError(
                            f"the policy chose robot action {a} in state {p}; it must pick one "
                            f"of model.robot_options(p) = {options}."
                        )
                    a = int(a)
                    j = m._r_index[a]
                    seen = list(h)
                    if h_busy is not None:
                        seen[h_busy[1]] += 1
                    r_prep = _prep_from_human(m, seen, r, j, next_proba, self.lookahead)
                    delay = float(self.delays.sample(p, a, rng))
                    r_busy = (t + self._draw(self._r_mean[j], rng) + delay, j)
                    pending = (p, a, weights.total(r_prep, delay), r_prep, delay)
            th = h_busy[0] if h_busy is not None else np.inf
            tr = r_busy[0] if r_busy is not None else np.inf
            if th == np.inf and tr == np.inf:
                break
            if th <= tr:
                t = th
                h[h_busy[1]] += 1
                h_busy = None
                h_free = t
            else:
                t = tr
                r[r_busy[1]] += 1
                robot_order.append(m.robot_actions[r_busy[1]])
                r_busy = None
        if k < len(seq) or pending is not None or not all(r):  # excluded by TaskModel checks
            raise RuntimeError(f"simulation stalled at progress {tuple(h) + tuple(r)}.")
        return Episode(tuple(out), float(t), float(wait), tuple(seq), tuple(robot_order))
