"""Task structure: partial-order task specs and progress states (paper III.A).

The MDP and Q-learning task planner (paper IV.B) arrive with the planner issue.
"""

from ._order import TaskOrder as TaskOrder
from ._progress import next_actions as next_actions
from ._progress import progress_key as progress_key
from ._progress import progress_states as progress_states
from ._progress import segments as segments

__all__ = ["TaskOrder", "progress_states", "next_actions", "segments", "progress_key"]
