"""Tabular Q(p, a_r) over progress states and robot actions (paper IV.B), with .npz I/O."""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass

import numpy as np

from ._mdp import TaskModel
from ._progress import progress_key

__all__ = ["QTable", "QTABLE_FORMAT_VERSION"]

QTABLE_FORMAT_VERSION = 1
"""Version written by ``QTable.save``; ``QTable.load`` reads this version only."""
_FORMAT_TAG = "iamp_jax.task.QTable"


@dataclass(frozen=True, eq=False)
class QTable:
    """Q values of every (state, robot action); -inf marks an action invalid in a state.

    The array ``q`` is updated in place by ``update`` (the closed loop feeds each executed
    fetch's measured reward); the states and actions never change.
    """

    states: tuple[tuple[int, ...], ...]
    """(S,) progress states (each a tuple of m_h + m_r counts), e.g. ``model.states()``."""
    actions: tuple[int, ...]
    """(A,) robot action ids, the columns of q."""
    q: np.ndarray
    """(S, A) float64 Q values; -inf where the action cannot be taken in the state."""
    visits: np.ndarray | None = None
    """(S, A) int64 number of updates of each (state, action) so far; default zeros."""

    def __post_init__(self):
        states = tuple(progress_key(p) for p in self.states)
        actions = tuple(int(a) for a in self.actions)
        q = np.asarray(self.q, np.float64)
        if not states or len({len(p) for p in states}) != 1:
            raise ValueError("states must be a non-empty list of progress states of one length.")
        if len(set(states)) != len(states):
            raise ValueError("states lists a progress state twice; give each state once.")
        if len(set(actions)) != len(actions) or not actions:
            raise ValueError(f"actions {actions} must be non-empty robot action ids, each once.")
        if q.shape != (len(states), len(actions)):
            raise ValueError(
                f"q must have shape (n_states, n_actions) = ({len(states)}, {len(actions)}), "
                f"got {q.shape}."
            )
        if np.isnan(q).any() or np.isposinf(q).any():
            raise ValueError("q contains NaN or +inf; only -inf (invalid action) is allowed.")
        visits = np.zeros(q.shape, np.int64) if self.visits is None else np.asarray(self.visits)
        if visits.shape != q.shape or not np.issubdtype(visits.dtype, np.integer):
            raise ValueError(
                f"visits must be {q.shape} integers, got {visits.dtype} {visits.shape}."
            )
        if np.any(visits < 0):
            raise ValueError("visits must be >= 0 (counts of updates).")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "visits", visits.astype(np.int64))
        object.__setattr__(self, "_index", {p: i for i, p in enumerate(states)})
        object.__setattr__(self, "_a_index", {a: j for j, a in enumerate(actions)})

    @classmethod
    def from_model(cls, model: TaskModel, init: float = 0.0) -> QTable:
        """Q = ``init`` for every valid (p, a_r) of ``model``, -inf elsewhere."""
        if not np.isfinite(init):
            raise ValueError(f"init must be finite, got {init}.")
        states = model.states()
        q = np.full((len(states), model.n_robot), -np.inf)
        for s, p in enumerate(states):
            for a in model.robot_options(p):
                q[s, model._r_index[a]] = init
        return cls(states, model.robot_actions, q)

    @property
    def valid(self) -> np.ndarray:
        """(S, A) bool: the action can be taken in the state."""
        return self.q > -np.inf

    def index(self, p) -> int:
        """Row of the progress state p; ValueError if p is not one of ``states``."""
        key = progress_key(p)
        i = self._index.get(key)
        if i is None:
            n = len(self.states[0])
            raise ValueError(
                f"progress state {key} is not in this QTable ({len(self.states)} states of "
                f"length {n}); use a state of model.states() for the task it was learned on."
            )
        return i

    def values(self, p) -> np.ndarray:
        """(A,) Q(p, .) (-inf for invalid actions), a copy."""
        return self.q[self.index(p)].copy()

    def value(self, p) -> float:
        """max_a Q(p, a); 0 where no action is left (an absorbing state)."""
        return self._value(self.index(p))

    def _value(self, s: int) -> float:
        row = self.q[s]
        v = row.max()
        return 0.0 if v == -np.inf else float(v)

    def policy(self, p) -> int:
        """Greedy robot action id at p; ties go to the first in ``actions``."""
        s = self.index(p)
        row = self.q[s]
        if row.max() == -np.inf:
            raise ValueError(
                f"no robot action can be taken in state {self.states[s]}: the robot has "
                "finished or waits for the person (check model.robot_options(p) first)."
            )
        return self.actions[int(np.argmax(row))]

    def update(
        self, p, a_r: int, reward: float, p_next, alpha: float = 0.1, gamma: float = 0.5
    ) -> float:
        """One Q-learning step, in place (paper IV.B); counts one visit of (p, a_r)::

            Q(p, a_r) <- (1 - alpha) Q(p, a_r) + alpha (reward + gamma max_a Q(p_next, a))

        Args:
          p: progress state where a_r was chosen.
          a_r: the robot action id.
          reward: R_{t+1}, e.g. ``task_reward(model, p, a_r, measured_delay_s, ...)``.
          p_next: progress state when the robot could act again.
          alpha: learning rate in (0, 1] (paper: 0.1).
          gamma: discount in [0, 1] (authors' code: 0.5).

        Returns:
          The new Q(p, a_r).
        """
        s, s2 = self.index(p), self.index(p_next)
        j = self._a_index.get(int(a_r))
        if j is None or self.q[s, j] == -np.inf:
            raise ValueError(
                f"robot action {a_r} cannot be taken in state {self.states[s]}; valid ones "
                f"are {[a for a, ok in zip(self.actions, self.valid[s]) if ok]}."
            )
        if not 0 < alpha <= 1 or not 0 <= gamma <= 1:
            raise ValueError(f"need 0 < alpha <= 1 and 0 <= gamma <= 1, got {alpha}, {gamma}.")
        if not np.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward}.")
        return self._update(s, j, float(reward), s2, alpha, gamma)

    def _update(self, s: int, j: int, reward: float, s2: int, alpha: float, gamma: float):
        new = (1 - alpha) * self.q[s, j] + alpha * (reward + gamma * self._value(s2))
        self.q[s, j] = new
        self.visits[s, j] += 1
        return float(new)

    def copy(self) -> QTable:
        """An independent copy (q and visits copied)."""
        return QTable(self.states, self.actions, self.q.copy(), self.visits.copy())

    # --------------------------------------------------------------------- I/O
    def save(self, path) -> None:
        """Write an .npz (exactly at ``path``) with a format tag and version."""
        with open(path, "wb") as f:
            np.savez(
                f,
                format=np.array(_FORMAT_TAG),
                version=np.array(QTABLE_FORMAT_VERSION),
                states=np.array(self.states, np.int64),
                actions=np.array(self.actions, np.int64),
                q=self.q,
                visits=self.visits,
            )

    @classmethod
    def load(cls, path, model: TaskModel | None = None) -> QTable:
        """Read a file written by ``save``.

        Args:
          path: the .npz file.
          model: if given, the table must have been learned for this task (same states
            and robot actions).

        Raises:
          ValueError: the file is corrupt, not a QTable, of another format version, or
            (with ``model``) learned for a different task.
        """
        try:
            z = np.load(path, allow_pickle=False)
            if not hasattr(z, "files"):
                raise ValueError("it holds a single array, not an .npz archive")
            with z:
                data = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, zlib.error) as err:
            raise ValueError(
                f"{path} is not a readable QTable .npz file ({err}); write one with QTable.save."
            ) from None
        keys = ("format", "version", "states", "actions", "q", "visits")
        missing = [k for k in keys if k not in data]
        if missing:
            raise ValueError(
                f"{path} lacks {missing}: it was not written by QTable.save (or is truncated)."
            )
        if str(data["format"]) != _FORMAT_TAG:
            raise ValueError(f"{path} holds {str(data['format'])!r}, not a QTable.")
        version = int(data["version"])
        if version != QTABLE_FORMAT_VERSION:
            raise ValueError(
                f"{path} has QTable format version {version}; this iamp_jax reads version "
                f"{QTABLE_FORMAT_VERSION}. Learn the table again, or load it with a matching "
                "iamp_jax version."
            )
        states = data["states"]
        if states.ndim != 2:
            raise ValueError(f"{path}: states must be (n_states, m_h + m_r), got {states.shape}.")
        try:
            table = cls(
                tuple(map(tuple, states.tolist())),
                tuple(data["actions"].tolist()),
                data["q"],
                data["visits"],
            )
        except ValueError as err:
            raise ValueError(f"{path} is a corrupt QTable: {err}") from None
        if model is not None and (
            table.states != model.states() or table.actions != model.robot_actions
        ):
            raise ValueError(
                f"the QTable in {path} was learned for a different task ({len(table.states)} "
                f"states, robot actions {table.actions}; this model has {len(model.states())} "
                f"states, robot actions {model.robot_actions}); learn it again with q_learning."
            )
        return table
