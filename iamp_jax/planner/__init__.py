"""Batched multi-start ITOMP planning with a probabilistic human-collision constraint.

``plan(problem, config)`` optimises ``config.n_starts`` trajectories in one jitted program
(paper VI.B, Theorem 2) and returns a ``PlanResult`` whose ``status`` says whether the best
start is feasible: joint limits, static and self clearance >= 0, and the eq. 7 mixture bound
<= 1 - delta at every waypoint of the dynamic window.

Example:
  >>> import iamp_jax as iamp
  >>> robot = iamp.robot.iiwa14()
  >>> cfg = iamp.planner.PlannerConfig(n_waypoints=12, n_starts=4, n_iters=20)
  >>> prob = iamp.planner.PlanningProblem.create(
  ...     robot, [0.0] * 7, [1.0, 0.5, 0, -1.0, 0, 0.5, 0], n_waypoints=12)
  >>> iamp.plan(prob, config=cfg).status_name
  'ok'
"""

from ._costs import box_sdf as box_sdf
from ._costs import derivatives as derivatives
from ._costs import trajectory_cost as trajectory_cost
from ._costs import verify as verify
from ._human import HumanSpheres as HumanSpheres
from ._human import human_spheres as human_spheres
from ._human import static_human as static_human
from ._plan import hold_if_infeasible as hold_if_infeasible
from ._plan import initial_trajectories as initial_trajectories
from ._plan import plan as plan
from ._problem import INFEASIBLE as INFEASIBLE
from ._problem import INVALID_INPUT as INVALID_INPUT
from ._problem import OK as OK
from ._problem import STATUS_NAMES as STATUS_NAMES
from ._problem import CostWeights as CostWeights
from ._problem import PlannerConfig as PlannerConfig
from ._problem import PlanningProblem as PlanningProblem
from ._problem import PlanResult as PlanResult
from ._problem import no_human as no_human
from ._scenario import crossing_problem as crossing_problem

__all__ = [
    "PlanningProblem",
    "PlannerConfig",
    "PlanResult",
    "CostWeights",
    "HumanSpheres",
    "human_spheres",
    "static_human",
    "no_human",
    "crossing_problem",
    "plan",
    "initial_trajectories",
    "hold_if_infeasible",
    "trajectory_cost",
    "verify",
    "derivatives",
    "box_sdf",
    "OK",
    "INFEASIBLE",
    "INVALID_INPUT",
    "STATUS_NAMES",
]
