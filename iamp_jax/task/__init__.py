"""Task structure and the MDP task planner (paper III.A, IV.B).

- Partial-order task specs (``TaskOrder``) and progress states from label sequences.
- The task-level MDP (``TaskModel``), the eq. 5 reward (``prep_reward``, ``task_reward``).
- A cheap timing-only simulator of the table task (``TaskSimulator``, ``DelayModel``).
- Q-learning (``q_learning``, ``QTable``) and, for explicit MDPs, ``value_iteration``.

Pure numpy: next-human-action probabilities (eq. 1) are passed in by the caller.
"""

from ._mdp import NextProba as NextProba
from ._mdp import RewardWeights as RewardWeights
from ._mdp import TaskModel as TaskModel
from ._mdp import prep_reward as prep_reward
from ._mdp import task_reward as task_reward
from ._mdp import uniform_next_proba as uniform_next_proba
from ._mdp import upcoming_proba as upcoming_proba
from ._order import TaskOrder as TaskOrder
from ._progress import next_actions as next_actions
from ._progress import progress_key as progress_key
from ._progress import progress_states as progress_states
from ._progress import segments as segments
from ._qlearning import QLearningConfig as QLearningConfig
from ._qlearning import q_learning as q_learning
from ._qtable import QTABLE_FORMAT_VERSION as QTABLE_FORMAT_VERSION
from ._qtable import QTable as QTable
from ._simulator import DelayModel as DelayModel
from ._simulator import Episode as Episode
from ._simulator import TaskSimulator as TaskSimulator
from ._simulator import Transition as Transition
from ._tabular import q_learning_tabular as q_learning_tabular
from ._tabular import value_iteration as value_iteration

__all__ = [
    "TaskOrder",
    "progress_states",
    "next_actions",
    "segments",
    "progress_key",
    "TaskModel",
    "NextProba",
    "RewardWeights",
    "uniform_next_proba",
    "upcoming_proba",
    "prep_reward",
    "task_reward",
    "DelayModel",
    "TaskSimulator",
    "Episode",
    "Transition",
    "QLearningConfig",
    "QTable",
    "QTABLE_FORMAT_VERSION",
    "q_learning",
    "q_learning_tabular",
    "value_iteration",
]
