"""Batched multi-start ITOMP planning with a probabilistic human-collision constraint.

``plan(problem, config)`` optimises ``config.n_starts`` trajectories in one jitted program
(paper VI.B, Theorem 2) and returns a ``PlanResult`` whose ``status`` says whether the best
start passes ``verify``: joint limits; static and self clearance >= 0 over the whole
executed motion; and, by default, the union bound on P(any robot sphere touches any human
sphere) <= 1 - delta at every instant of the dynamic window (``_verify`` states the model).
``hold_if_infeasible`` brakes to rest, checked, when no start is feasible.

Example:
  >>> import iamp_jax as iamp
  >>> robot = iamp.robot.iiwa14()
  >>> cfg = iamp.planner.PlannerConfig(n_waypoints=12, n_starts=4, n_iters=20)
  >>> prob = iamp.planner.PlanningProblem.create(
  ...     robot, [0.0] * 7, [1.0, 0.5, 0, -1.0, 0, 0.5, 0], n_waypoints=12)
  >>> iamp.plan(prob, config=cfg).status_name
  'ok'
"""

from ._costs import trajectory_cost as trajectory_cost
from ._fallback import Fallback as Fallback
from ._fallback import brake as brake
from ._fallback import hold_if_infeasible as hold_if_infeasible
from ._human import HumanSpheres as HumanSpheres
from ._human import JointGaussians as JointGaussians
from ._human import human_spheres as human_spheres
from ._human import joint_gaussians as joint_gaussians
from ._human import static_human as static_human
from ._montecarlo import monte_carlo_collision as monte_carlo_collision
from ._plan import init as init
from ._plan import initial_trajectories as initial_trajectories
from ._plan import plan as plan
from ._plan import result as result
from ._plan import step as step
from ._problem import INFEASIBLE as INFEASIBLE
from ._problem import INVALID_INPUT as INVALID_INPUT
from ._problem import OK as OK
from ._problem import STATUS_NAMES as STATUS_NAMES
from ._problem import CostWeights as CostWeights
from ._problem import PlannerConfig as PlannerConfig
from ._problem import PlannerTuning as PlannerTuning
from ._problem import PlanningProblem as PlanningProblem
from ._problem import PlanResult as PlanResult
from ._problem import no_human as no_human
from ._program import PlannerState as PlannerState
from ._program import smoothing_basis as smoothing_basis
from ._scenario import crossing_problem as crossing_problem
from ._scenario import random_problem as random_problem
from ._verify import Q_TOL as Q_TOL
from ._verify import RATE_TOL as RATE_TOL
from ._verify import CheckPoints as CheckPoints
from ._verify import ExecutedMotion as ExecutedMotion
from ._verify import Verification as Verification
from ._verify import box_sdf as box_sdf
from ._verify import check_points as check_points
from ._verify import derivatives as derivatives
from ._verify import verify as verify

__all__ = [
    "PlanningProblem",
    "PlannerConfig",
    "PlannerTuning",
    "PlanResult",
    "CostWeights",
    "HumanSpheres",
    "human_spheres",
    "JointGaussians",
    "joint_gaussians",
    "static_human",
    "no_human",
    "crossing_problem",
    "random_problem",
    "monte_carlo_collision",
    "plan",
    "init",
    "step",
    "result",
    "PlannerState",
    "initial_trajectories",
    "smoothing_basis",
    "hold_if_infeasible",
    "brake",
    "Fallback",
    "trajectory_cost",
    "verify",
    "Verification",
    "ExecutedMotion",
    "Q_TOL",
    "RATE_TOL",
    "check_points",
    "CheckPoints",
    "derivatives",
    "box_sdf",
    "OK",
    "INFEASIBLE",
    "INVALID_INPUT",
    "STATUS_NAMES",
]
