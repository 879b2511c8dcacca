"""Explicit small MDPs given as arrays: value iteration (the optimum) and Q-learning on them.

An MDP with S states and A actions is ``transitions`` (S, A, S) with
``transitions[s, a, s']`` = T(s, a, s'), the expected rewards ``rewards`` (S, A), and an
optional ``valid`` (S, A) mask. A state without a valid action is absorbing with value 0
(the end of an episode).
"""

from __future__ import annotations

import numpy as np

from ._qlearning import QLearningConfig, _learn
from ._qtable import QTable

__all__ = ["value_iteration", "q_learning_tabular"]


def _check(transitions, rewards, valid):
    T = np.asarray(transitions, np.float64)
    R = np.asarray(rewards, np.float64)
    if T.ndim != 3 or T.shape[0] != T.shape[2] or T.shape[0] == 0 or T.shape[1] == 0:
        raise ValueError(f"transitions must have shape (S, A, S), got {T.shape}.")
    S, A = T.shape[:2]
    if R.shape != (S, A):
        raise ValueError(f"rewards must have shape (S, A) = ({S}, {A}), got {R.shape}.")
    V = np.ones((S, A), bool) if valid is None else np.asarray(valid, bool)
    if V.shape != (S, A):
        raise ValueError(f"valid must have shape (S, A) = ({S}, {A}), got {V.shape}.")
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(R[V]))):
        raise ValueError("transitions and the valid rewards must be finite.")
    sums = T.sum(-1)
    if np.any(T < 0) or np.any(np.abs(sums[V] - 1) > 1e-8):
        raise ValueError(
            "each valid transitions[s, a] must be a probability distribution over the next "
            "state (entries >= 0 summing to 1); normalise it or mark (s, a) invalid."
        )
    return T, R, V


def value_iteration(
    transitions, rewards, gamma: float, valid=None, tol: float = 1e-10, max_iter: int = 100_000
) -> np.ndarray:
    """Optimal Q of an explicit MDP by value iteration (Bellman optimality).

    ``Q(s, a) = R(s, a) + gamma sum_s' T(s, a, s') max_a' Q(s', a')``.

    Args:
      transitions: (S, A, S) T(s, a, s').
      rewards: (S, A) expected reward of (s, a).
      gamma: discount in [0, 1).
      valid: (S, A) bool mask of the actions allowed in each state (default all).
      tol: stop when the largest change falls below this.
      max_iter: iteration cap.

    Returns:
      (S, A) optimal Q, -inf where invalid.
    """
    T, R, V = _check(transitions, rewards, valid)
    if not 0 <= gamma < 1:
        raise ValueError(f"value iteration needs 0 <= gamma < 1, got {gamma}.")
    Rv = np.where(V, R, 0.0)
    q = np.zeros_like(Rv)
    for _ in range(int(max_iter)):
        v = np.where(V.any(1), np.where(V, q, -np.inf).max(1), 0.0)
        new = Rv + gamma * T @ v
        done = np.abs(new - q).max() < tol
        q = new
        if done:
            break
    return np.where(V, q, -np.inf)


def q_learning_tabular(
    transitions,
    rewards,
    config: QLearningConfig | None = None,
    valid=None,
    start: int | None = 0,
    horizon: int = 50,
    progress: bool = False,
) -> QTable:
    """Q-learning (paper IV.B) on an explicit MDP, with the loop ``q_learning`` uses.

    Each episode starts in ``start`` (None: a uniformly drawn non-absorbing state, i.e.
    exploring starts) and runs until an absorbing state or ``horizon`` steps.

    Args:
      transitions: (S, A, S) T(s, a, s').
      rewards: (S, A) reward of (s, a) (deterministic).
      config: alpha, gamma, epsilon, episodes, seed (default ``QLearningConfig()``).
      valid: (S, A) bool mask (default all valid).
      start: the start state, or None for exploring starts.
      horizon: maximum steps per episode.
      progress: tqdm progress bar.

    Returns:
      QTable with states ``(0,), (1,), ...`` and actions ``0..A-1``.
    """
    config = QLearningConfig() if config is None else config
    T, R, V = _check(transitions, rewards, valid)
    S, A = R.shape
    if start is not None and not 0 <= start < S:
        raise ValueError(f"start must be a state in [0, {S}) or None, got {start}.")
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}.")
    table = QTable(tuple((s,) for s in range(S)), tuple(range(A)), np.where(V, 0.0, -np.inf))
    cdf = np.cumsum(T, -1)
    has = V.any(1)
    starts = np.flatnonzero(has)
    if len(starts) == 0:
        raise ValueError("no state has a valid action; mark some (s, a) valid.")

    def run_episode(behave, rng):
        s = int(starts[rng.integers(len(starts))]) if start is None else start
        steps = []
        for _ in range(horizon):
            if not has[s]:
                break
            a = behave(s)
            s2 = min(int(np.searchsorted(cdf[s, a], rng.random(), side="right")), S - 1)
            steps.append((s, a, R[s, a], s2))
            s = s2
        return steps

    return _learn(table, run_episode, config, progress, "Q-learning")
