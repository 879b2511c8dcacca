"""The task-level MDP (P, A^r, T) of paper III.A and its reward (IV.B, eq. 5).

A progress state ``p`` is one int tuple of length ``m_h + m_r``: the counts of the
completed human actions (in the order of ``TaskModel.human_actions``), then those of the
completed robot actions (in the order of ``TaskModel.robot_actions``). Every action is
done once here, so the counts are 0/1 (the paper's binary p; counts would allow repeats).

In the simulated table task (paper VII) the person's ``Take_i`` waits for the robot's
``Fetch_i``: ``needs[i] = (i,)``. A human action starts only once the robot actions it
needs are complete; a robot action starts only once the human actions in ``robot_needs``
are complete (e.g. a target spot is free only after the person cleared it).

The reward after the robot action ``a_r`` in state ``p`` is (IV.B)::

    R = w_prep R_prep(p, a_r) + w_delay R_delay,
    R_prep(p, a_r) = sum_{a_h} p(n^h = a_h | p) H(a_h, a_r)          (eq. 5)
    R_delay = -d                                                      (d: delay in s)

``p(n^h = a_h | p)`` comes from the caller (eq. 1, e.g. ``iamp_jax.predict``'s
temporal coherence) as a callable ``next_proba(p_human) -> (m_h,)``; without one,
``uniform_next_proba`` (uniform over the human actions that the task order allows next).
``upcoming_proba`` chains it to the next human action the robot can still prepare
(``prep_reward(..., lookahead=True)``, the ``TaskSimulator`` default).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ._order import TaskOrder
from ._progress import progress_key

__all__ = [
    "TaskModel",
    "RewardWeights",
    "uniform_next_proba",
    "upcoming_proba",
    "prep_reward",
    "task_reward",
    "NextProba",
]

NextProba = Callable[[np.ndarray], np.ndarray]
"""``next_proba(p_human) -> (m_h,)``: p(n^h = a_h | p) (eq. 1) from the (m_h,) human counts."""


def _requirements(mapping, name, keys, key_kind, values, value_kind):
    """Normalise ``{key: id or ids}`` to ``{key: tuple of ids}``, checking every id."""
    out: dict[int, tuple[int, ...]] = {}
    for k, v in dict(mapping).items():
        k = int(k)
        if k not in keys:
            raise ValueError(
                f"{name} has the key {k}, which is not a {key_kind} action id; the "
                f"{key_kind} actions are {sorted(keys)}."
            )
        vs = (int(v),) if np.isscalar(v) else tuple(int(x) for x in v)
        for x in vs:
            if x not in values:
                raise ValueError(
                    f"{name}[{k}] = {x} is not a {value_kind} action id; use one of "
                    f"{sorted(values)}."
                )
        out[k] = vs
    return out


@dataclass(frozen=True, eq=False)
class TaskModel:
    """Task-level structure: the human task order, the robot actions and who waits for whom.

    Example (paper VII, 1x4 arrangement): ``TaskModel("(0,1)->(2,3)")`` has the human
    actions Take_0..Take_3, the robot actions Fetch_0..Fetch_3, and Take_i needs Fetch_i.

    Construction validates everything and raises ValueError when the task is impossible
    (a reachable progress state from which no action can ever start, e.g. a requirement
    cycle between ``needs``, ``robot_needs`` and the order).
    """

    order: TaskOrder
    """Partial order of the human actions (ids as in the order, e.g. object ids); a string
    such as ``"(0,1)->(2,3)"`` is parsed with ``TaskOrder.parse``."""
    robot_actions: tuple[int, ...] | None = None
    """(m_r,) robot action ids (Fetch_i delivers object i); default: the human action ids."""
    needs: Mapping[int, int | tuple[int, ...]] | None = None
    """Human action id -> the robot action id(s) it waits for. Default: Take_i needs Fetch_i
    for every i that is also a robot action. Actions not listed need nothing."""
    robot_needs: Mapping[int, int | tuple[int, ...]] | None = None
    """Robot action id -> the human action id(s) that must be complete before it starts.
    Default: none."""
    prep: np.ndarray | None = None
    """(m_h, m_r) H(a_h, a_r) of eq. 5: how much doing a_r before a_h helps the person.
    Default prior: +1 where a_r is one of the robot actions a_h needs, 0 elsewhere."""
    human_actions: tuple[int, ...] | None = None
    """(m_h,) human action ids in the index order of p's human counts (and of ``prep``'s rows
    and ``next_proba``'s output); default: ascending ids. Give ``task.ids`` when the counts
    come from a closed loop that orders them so."""

    def __post_init__(self):
        order = self.order
        if isinstance(order, str):
            order = TaskOrder.parse(order)
        if not isinstance(order, TaskOrder):
            raise ValueError(
                f"order must be a TaskOrder or a spec string such as '(0,1)->(2,3)', got "
                f"{type(order).__name__}."
            )
        if self.human_actions is None:
            human = tuple(sorted(order.actions))
        else:
            human = tuple(int(a) for a in self.human_actions)
            if sorted(human) != sorted(order.actions):
                raise ValueError(
                    f"human_actions {human} must list each action of the task order {order} "
                    f"once ({sorted(order.actions)})."
                )
        robot = human if self.robot_actions is None else tuple(int(a) for a in self.robot_actions)
        if not robot:
            raise ValueError("robot_actions is empty; give at least one robot action id.")
        if len(set(robot)) != len(robot):
            raise ValueError(f"robot_actions {robot} lists an id twice; give each id once.")
        hset, rset = set(human), set(robot)
        if self.needs is None:
            needs = {h: (h,) for h in human if h in rset}
        else:
            needs = _requirements(self.needs, "needs", hset, "human", rset, "robot")
        rneeds = (
            {}
            if self.robot_needs is None
            else _requirements(self.robot_needs, "robot_needs", rset, "robot", hset, "human")
        )
        h_index = {a: i for i, a in enumerate(human)}
        r_index = {a: j for j, a in enumerate(robot)}
        if self.prep is None:
            prep = np.zeros((len(human), len(robot)))
            for h, rs in needs.items():
                for r in rs:
                    prep[h_index[h], r_index[r]] = 1.0
        else:
            prep = np.array(self.prep, dtype=np.float64)
            if prep.shape != (len(human), len(robot)):
                raise ValueError(
                    f"prep must have shape (m_h, m_r) = ({len(human)}, {len(robot)}) "
                    f"(rows: human actions {human}, columns: robot actions {robot}), got "
                    f"{prep.shape}."
                )
            if not np.all(np.isfinite(prep)):
                raise ValueError("prep contains NaN or inf; every H(a_h, a_r) must be finite.")
        prep.setflags(write=False)
        set_ = object.__setattr__
        set_(self, "order", order)
        set_(self, "robot_actions", robot)
        set_(self, "needs", needs)
        set_(self, "robot_needs", rneeds)
        set_(self, "prep", prep)
        set_(self, "human_actions", human)
        set_(self, "_human", human)
        set_(self, "_h_index", h_index)
        set_(self, "_r_index", r_index)
        set_(self, "_needs_idx", [[r_index[r] for r in needs.get(h, ())] for h in human])
        set_(self, "_rneeds_idx", [[h_index[h] for h in rneeds.get(r, ())] for r in robot])
        set_(self, "_states", self._enumerate())
        set_(self, "_state_index", {p: i for i, p in enumerate(self._states)})

    # ----------------------------------------------------------------- structure
    @classmethod
    def from_order(cls, spec: str, actions=None, **kwargs) -> TaskModel:
        """``TaskModel(TaskOrder.parse(spec, actions), **kwargs)``, e.g. ``"random", range(4)``."""
        return cls(TaskOrder.parse(spec, actions), **kwargs)

    @property
    def n_human(self) -> int:
        """m_h, the number of human actions."""
        return len(self._human)

    @property
    def n_robot(self) -> int:
        """m_r, the number of robot actions."""
        return len(self.robot_actions)

    @property
    def initial(self) -> tuple[int, ...]:
        """The progress state with nothing done."""
        return (0,) * (self.n_human + self.n_robot)

    def progress(self, p) -> tuple[int, ...]:
        """Validated progress state as a tuple of ints (m_h + m_r,)."""
        key = progress_key(p)
        n = self.n_human + self.n_robot
        if len(key) != n or any(c not in (0, 1) for c in key):
            raise ValueError(
                f"a progress state needs m_h + m_r = {n} counts of 0 or 1 (human actions "
                f"{self.human_actions}, then robot actions {self.robot_actions}), got {key}."
            )
        return key

    def split(self, p) -> tuple[np.ndarray, np.ndarray]:
        """(m_h,) human counts and (m_r,) robot counts of the progress state p."""
        key = np.asarray(self.progress(p), np.int64)
        return key[: self.n_human], key[self.n_human :]

    def states(self) -> tuple[tuple[int, ...], ...]:
        """Every progress state reachable from ``initial``, by number of actions done."""
        return self._states

    def state_index(self, p) -> int:
        """Index of p in ``states()``; ValueError for an unreachable state."""
        key = self.progress(p)
        i = self._state_index.get(key)
        if i is None:
            raise ValueError(
                f"progress state {key} cannot be reached in this task (an action done before "
                "what it needs, or against the task order); use one of model.states()."
            )
        return i

    def human_options(self, p) -> tuple[int, ...]:
        """Human action ids the task order allows next (``TaskOrder.allowed_next``).

        Whether the person can start one now also depends on ``needs`` (see ``human_ready``).
        """
        h, _ = self.split(p)
        return self.order.allowed_next(a for a, c in zip(self._human, h) if c)

    def human_ready(self, p) -> tuple[int, ...]:
        """The ``human_options`` whose required robot actions are complete."""
        _, r = self.split(p)
        return tuple(
            a for a in self.human_options(p) if all(r[j] for j in self._needs_idx[self._h_index[a]])
        )

    def robot_options(self, p) -> tuple[int, ...]:
        """Robot action ids not yet done whose ``robot_needs`` are complete.

        Empty with robot actions left means the robot waits for the person; empty with none
        left ends the episode for the robot (an absorbing state of the MDP, value 0).
        """
        h, r = self.split(p)
        return self._robot_options(h, r)

    def is_terminal(self, p) -> bool:
        """Every human and robot action is done."""
        return all(self.progress(p))

    # ----------------------------------------------------------------- internals
    def _robot_options(self, h, r) -> tuple[int, ...]:
        return tuple(
            a
            for j, a in enumerate(self.robot_actions)
            if not r[j] and all(h[i] for i in self._rneeds_idx[j])
        )

    def _successors(self, p):
        mh = self.n_human
        h, r = p[:mh], p[mh:]
        for a in self.order.allowed_next(x for x, c in zip(self._human, h) if c):
            i = self._h_index[a]
            if all(r[j] for j in self._needs_idx[i]):
                yield p[:i] + (1,) + p[i + 1 :]
        for a in self._robot_options(h, r):
            k = mh + self._r_index[a]
            yield p[:k] + (1,) + p[k + 1 :]

    def _enumerate(self):
        frontier = {self.initial}
        seen = set(frontier)
        while frontier:
            nxt = set()
            for p in frontier:
                succ = list(self._successors(p))
                if not succ and not all(p):
                    raise ValueError(self._deadlock_message(p))
                nxt.update(s for s in succ if s not in seen)
            seen |= nxt
            frontier = nxt
        return tuple(sorted(seen, key=lambda p: (sum(p), p)))

    def _deadlock_message(self, p) -> str:
        mh = self.n_human
        h_done = [a for a, c in zip(self._human, p[:mh]) if c]
        r_done = [a for a, c in zip(self.robot_actions, p[mh:]) if c]
        waits = []
        for a in self.order.allowed_next(h_done):
            miss = [r for r in self.needs.get(a, ()) if r not in r_done]
            waits.append(f"human {a} waits for robot {miss}")
        for j, a in enumerate(self.robot_actions):
            if not p[mh + j]:
                miss = [x for x in self.robot_needs.get(a, ()) if x not in h_done]
                waits.append(f"robot {a} waits for human {miss}")
        return (
            f"the task is impossible: after human actions {h_done} and robot actions {r_done} "
            f"no action can start ({'; '.join(waits)}). The requirements form a cycle with "
            "each other or with the task order; remove one from needs or robot_needs."
        )


def uniform_next_proba(model: TaskModel, p_human) -> np.ndarray:
    """Default p(n^h | p): uniform over the human actions the order allows next.

    Args:
      model: the task.
      p_human: (m_h,) counts of the completed human actions.

    Returns:
      (m_h,) probabilities; all zero once every human action is done.
    """
    h = np.asarray(p_human)
    if h.shape != (model.n_human,):
        raise ValueError(f"p_human must have shape ({model.n_human},), got {h.shape}.")
    out = np.zeros(model.n_human)
    nxt = model.order.allowed_next(a for a, c in zip(model.human_actions, h) if c)
    for a in nxt:
        out[model._h_index[a]] = 1.0 / len(nxt)
    return out


def _next_proba(model: TaskModel, p_human, next_proba: NextProba | None) -> np.ndarray:
    if next_proba is None:
        return uniform_next_proba(model, p_human)
    q = np.asarray(next_proba(np.asarray(p_human)), np.float64)
    if q.shape != (model.n_human,):
        raise ValueError(
            f"next_proba must return ({model.n_human},) probabilities over the human actions "
            f"{model.human_actions}, got shape {q.shape}."
        )
    s = q.sum()
    if not np.all(np.isfinite(q)) or np.any(q < 0) or not (abs(s - 1) < 1e-6 or s == 0):
        raise ValueError(
            f"next_proba returned {q}, not probabilities: entries must be finite, >= 0 and sum "
            "to 1 (or all be 0 when no human action is left); normalise it."
        )
    return q


def _upcoming(model: TaskModel, p_human, r, next_proba) -> np.ndarray:
    """Chain eq. 1 through the human actions no remaining robot action can help."""
    helpable = (model.prep[:, np.asarray(r) == 0] > 0).any(1)
    out = np.zeros(model.n_human)
    mass = {tuple(int(c) for c in p_human): 1.0}
    while mass:
        level = min(sum(k) for k in mass)
        for key in [k for k in mass if sum(k) == level]:
            w = mass.pop(key)
            q = _next_proba(model, np.asarray(key), next_proba)
            for i in np.flatnonzero(q):
                if key[i]:
                    continue  # next_proba put mass on a done action: nothing to prepare
                if helpable[i]:
                    out[i] += w * q[i]
                else:
                    nxt = key[:i] + (1,) + key[i + 1 :]
                    mass[nxt] = mass.get(nxt, 0.0) + w * q[i]
    return out


def upcoming_proba(model: TaskModel, p, next_proba: NextProba | None = None) -> np.ndarray:
    """Probability that each human action is the next one the robot can still prepare.

    Starting from the human counts of p, the next action is drawn from ``next_proba``
    (eq. 1); an action that no remaining robot action helps (no undone a_r with
    H(a_h, a_r) > 0, e.g. its object is already delivered) is taken as done and the chain
    goes on to the action after it. This is eq. 5's p(n^h | p) seen from the robot: when
    the robot is ahead of the person, the next action to *start* is already prepared and
    gives no signal, but the one after it does.

    Args:
      model: the task.
      p: (m_h + m_r,) progress state.
      next_proba: ``next_proba(p_human) -> (m_h,)``; default ``uniform_next_proba``.

    Returns:
      (m_h,) probabilities (summing to at most 1: the rest is the chance that no upcoming
      action can be helped).
    """
    h, r = model.split(p)
    return _upcoming(model, h, r, next_proba)


def _prep_from_human(model: TaskModel, p_human, r, j: int, next_proba, lookahead) -> float:
    if lookahead:
        q = _upcoming(model, p_human, r, next_proba)
    else:
        q = _next_proba(model, p_human, next_proba)
    return float(q @ model.prep[:, j])


def prep_reward(
    model: TaskModel, p, a_r: int, next_proba: NextProba | None = None, lookahead: bool = False
) -> float:
    """R_prep(p, a_r) = sum_{a_h} p(n^h = a_h | p) H(a_h, a_r) (eq. 5).

    Args:
      model: the task (``model.prep`` is H).
      p: (m_h + m_r,) progress state.
      a_r: robot action id.
      next_proba: ``next_proba(p_human) -> (m_h,)``, eq. 1 built by the caller (e.g. from
        ``iamp_jax.predict.TemporalCoherence``); default ``uniform_next_proba``.
      lookahead: use ``upcoming_proba`` (the next action the robot can still prepare)
        instead of ``next_proba`` itself for p(n^h | p).
    """
    h, r = model.split(p)
    if int(a_r) not in model._r_index:
        raise ValueError(f"robot action {a_r} is not one of {model.robot_actions}.")
    return _prep_from_human(model, h, r, model._r_index[int(a_r)], next_proba, lookahead)


@dataclass(frozen=True)
class RewardWeights:
    """w_prep and w_delay of IV.B: ``R = w_prep R_prep + w_delay R_delay``, R_delay = -d (s).

    With the defaults a 1 s delay costs as much as one certain preparation (H = 1) earns.
    """

    prep: float = 1.0
    """w_prep, weight of R_prep (eq. 5)."""
    delay: float = 1.0
    """w_delay, weight of R_delay = -d, per second of delay."""

    def __post_init__(self):
        for name in ("prep", "delay"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"RewardWeights.{name} must be finite, got {v}.")

    def total(self, r_prep: float, delay_s: float) -> float:
        """``prep * r_prep - delay * delay_s``."""
        return float(self.prep * r_prep - self.delay * delay_s)


def task_reward(
    model: TaskModel,
    p,
    a_r: int,
    delay_s: float,
    next_proba: NextProba | None = None,
    weights: RewardWeights | None = None,
    lookahead: bool = False,
) -> float:
    """R = w_prep R_prep(p, a_r) - w_delay d (IV.B), for the closed loop's measured delay.

    Args:
      model: the task.
      p: (m_h + m_r,) progress state where a_r was chosen.
      a_r: robot action id.
      delay_s: the measured execution delay d of a_r (s, >= 0).
      next_proba: as in ``prep_reward``.
      weights: w_prep, w_delay (default ``RewardWeights()``).
      lookahead: as in ``prep_reward``.
    """
    weights = RewardWeights() if weights is None else weights
    if not np.isfinite(delay_s) or delay_s < 0:
        raise ValueError(f"delay_s must be a finite number of seconds >= 0, got {delay_s}.")
    return weights.total(prep_reward(model, p, a_r, next_proba, lookahead), delay_s)
