"""Q-learning of the robot's task policy pi(p) (paper IV.B).

    Q(p_t, a_t) <- (1 - alpha) Q(p_t, a_t) + alpha (R_{t+1} + gamma max_a Q(p_{t+1}, a))

Episodes come from a ``TaskSimulator`` (or any explicit MDP, ``q_learning_tabular``); the
robot explores epsilon-greedily among the valid actions of each state, and the table is
updated with each episode's transitions in order.

Example:
    >>> from iamp_jax.task import DelayModel, QLearningConfig, TaskModel, TaskSimulator
    >>> from iamp_jax.task import q_learning
    >>> model = TaskModel("0->1->2")
    >>> sim = TaskSimulator(model, delays=DelayModel(default_prob=0.0))
    >>> table = q_learning(model, sim, QLearningConfig(episodes=300))
    >>> [table.policy(p) for p in [(0, 0, 0, 0, 0, 0), (0, 0, 0, 1, 0, 0)]]
    [0, 1]
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from ._mdp import NextProba, RewardWeights, TaskModel
from ._qtable import QTable
from ._simulator import TaskSimulator

__all__ = ["QLearningConfig", "q_learning"]


@dataclass(frozen=True)
class QLearningConfig:
    """Q-learning settings.

    ``alpha = 0.1`` is the paper's (IV.B); ``gamma = 0.5`` and ``epsilon = 0.1`` come from
    the authors' released code (the paper does not state them).

    ``alpha_schedule="visits"`` (default) uses ``alpha_t = max(alpha, 1 / n)`` at the n-th
    update of (p, a_r) (``QTable.visits``): the first update sets Q to its target, later
    ones average, and the rate settles at the paper's constant alpha, so the table keeps
    tracking delays that change, and rarely visited states (unusual timings) learn from
    few episodes (measured: docs/benchmarks.md, "Why the defaults").
    """

    alpha: float = 0.1
    """Learning rate alpha_t, in (0, 1]."""
    gamma: float = 0.5
    """Discount gamma, in [0, 1]."""
    epsilon: float = 0.1
    """Probability of a uniformly random valid action (exploration), in [0, 1]."""
    episodes: int = 2000
    """Number of simulated episodes."""
    seed: int = 0
    """Seed of the generator behind exploration and the simulator."""
    alpha_schedule: str = "visits"
    """``"visits"``: alpha_t = max(alpha, 1 / n(p, a_r)); ``"constant"``: alpha_t = alpha."""

    def __post_init__(self):
        if self.alpha_schedule not in ("visits", "constant"):
            raise ValueError(
                f"alpha_schedule must be 'visits' or 'constant', got {self.alpha_schedule!r}."
            )
        if not 0 < self.alpha <= 1:
            raise ValueError(f"alpha must lie in (0, 1], got {self.alpha} (the paper uses 0.1).")
        if not 0 <= self.gamma <= 1:
            raise ValueError(f"gamma must lie in [0, 1], got {self.gamma}.")
        if not 0 <= self.epsilon <= 1:
            raise ValueError(f"epsilon must lie in [0, 1], got {self.epsilon}.")
        if int(self.episodes) != self.episodes or self.episodes < 1:
            raise ValueError(f"episodes must be a positive integer, got {self.episodes}.")


Step = tuple  # (state row, action column, reward, next state row)


def _learn(
    table: QTable,
    run_episode: Callable[[Callable[[int], int], np.random.Generator], Iterable[Step]],
    config: QLearningConfig,
    progress: bool,
    desc: str,
) -> QTable:
    """Shared loop: epsilon-greedy behaviour over rows, updates after each episode."""
    rng = np.random.default_rng(config.seed)
    valid = [np.flatnonzero(row) for row in table.valid]
    q, visits = table.q, table.visits
    alpha, gamma = config.alpha, config.gamma
    by_visits = config.alpha_schedule == "visits"

    def behave(s: int) -> int:
        ok = valid[s]
        if rng.random() < config.epsilon:
            return int(ok[rng.integers(len(ok))])
        vals = q[s, ok]
        best = ok[vals == vals.max()]
        return int(best[rng.integers(len(best))]) if len(best) > 1 else int(best[0])

    for _ in tqdm(range(int(config.episodes)), desc=desc, disable=not progress, leave=False):
        for s, j, r, s2 in run_episode(behave, rng):
            a = max(alpha, 1.0 / (visits[s, j] + 1)) if by_visits else alpha
            table._update(s, j, r, s2, a, gamma)
    return table


def q_learning(
    model: TaskModel,
    simulator: TaskSimulator,
    config: QLearningConfig = QLearningConfig(),
    next_proba: NextProba | None = None,
    weights: RewardWeights | None = None,
    progress: bool = False,
    table: QTable | None = None,
) -> QTable:
    """Learn Q(p, a_r) for ``model`` from episodes of ``simulator`` (paper IV.B).

    Args:
      model: the task.
      simulator: the episode generator; its ``model`` must describe the same task.
      config: alpha (and its schedule), gamma, epsilon, episodes, seed.
      next_proba: p(n^h | p) (eq. 1) for R_prep; default ``uniform_next_proba``.
      weights: w_prep and w_delay of the reward (default ``RewardWeights()``).
      progress: show a tqdm progress bar.
      table: continue from this table and its visit counts (copied, not changed);
        default ``QTable.from_model(model)`` (all zeros).

    Returns:
      The learned QTable over ``model.states()``; ``table.policy(p)`` is the greedy pi(p).
    """
    sm = simulator.model
    if sm is not model and (
        sm.states() != model.states() or sm.robot_actions != model.robot_actions
    ):
        raise ValueError(
            "simulator.model describes a different task than model; build the simulator "
            "with TaskSimulator(model, ...)."
        )
    if table is None:
        table = QTable.from_model(model)
    else:
        if table.states != model.states() or table.actions != model.robot_actions:
            raise ValueError(
                "table was learned for a different task (other states or robot actions); "
                "start from QTable.from_model(model)."
            )
        table = table.copy()
    index = table._index
    actions = table.actions
    a_index = table._a_index

    def run_episode(behave, rng):
        ep = simulator.episode(
            lambda p: actions[behave(index[p])], rng, next_proba=next_proba, weights=weights
        )
        return [(index[t.p], a_index[t.a_r], t.reward, index[t.p_next]) for t in ep.transitions]

    return _learn(table, run_episode, config, progress, "Q-learning")
