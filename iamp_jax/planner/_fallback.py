"""What the robot does when no start is feasible: brake to rest, checked (paper V).

The paper's robot waits when planning fails. Stopping takes time and distance at finite
acceleration, so an instant hold of the current pose is not what a real arm executes.
``brake`` decelerates every joint uniformly from the start velocity to rest, all joints
stopping together at ``t_s = max_j |qd_j| / (f a_j)`` (f = ``limit_fraction``), then holds;
a joint that would pass its position limit on the way stops sooner, on its own.
``hold_if_infeasible`` executes the plan when it is ok, and otherwise this braking
trajectory, verified by the same rigorous ``verify`` as any plan: its ``safe`` flag says
whether even braking keeps the collision bound and clearances.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ._problem import OK, PlannerConfig, PlanningProblem, PlanResult
from ._verify import Verification, verify

__all__ = ["brake", "hold_if_infeasible", "Fallback"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Fallback:
    """The trajectory to execute after a plan, and what it costs."""

    trajectory: jax.Array
    """(T, dof) the plan when ok, else the braking trajectory, rad."""
    delay: jax.Array
    """() added time, s: 0 when the plan is ok, else the replanning step."""
    braking: jax.Array
    """() bool: the plan was not ok and the robot brakes."""
    safe: jax.Array
    """() bool: the returned trajectory passes ``verify`` (False: even braking is not safe
    under the prediction; the caller should raise an alarm or slow the person's side)."""
    stop_time: jax.Array
    """() time the braking takes from the start, s (0 when the plan is executed)."""
    check: Verification
    """``verify`` of the returned trajectory."""


@jax.jit
def _braking(problem: PlanningProblem, fraction):
    """(T, dof) braking trajectory and its stop time, s.

    Every joint stops at the common time ``t_s`` unless that would carry it past its
    position limit: such a joint stops on its own, in ``2 d_j / |qd_j|`` (d_j: its distance
    to the limit ahead), decelerating harder than the others. Where even that would
    exceed its acceleration limit, the joint stops at the limit (positions are clipped
    to the limits, as a controller's limit stop does; ``verify`` then reports the
    acceleration)."""
    q0, qd = problem.q_start, problem.qd_start
    lim = problem.robot.q_limits
    speed = jnp.abs(qd)
    t_s = jnp.max(speed / (fraction * problem.robot.a_limits))
    ahead = jnp.maximum(jnp.where(qd > 0, lim[:, 1] - q0, q0 - lim[:, 0]), 0.0)  # (dof,) rad
    moving = speed > 0
    t_j = jnp.where(moving, jnp.minimum(t_s, 2 * ahead / jnp.where(moving, speed, 1.0)), 0.0)
    t = problem.times - problem.times[0]
    tc = jnp.minimum(t[:, None], t_j[None])
    safe = jnp.where(t_j > 0, t_j, 1.0)
    q = jnp.where(t_j > 0, q0 + qd * (tc - tc**2 / (2 * safe)), q0)
    q = jnp.clip(q, lim[:, 0], lim[:, 1])
    return q, jnp.max(t_j)


_verify = jax.jit(verify, static_argnames="config")  # the same compiled program as any jit of it


def brake(problem: PlanningProblem, config: PlannerConfig) -> Fallback:
    """Brake from ``problem.q_start`` at ``problem.qd_start`` to rest, then hold.

    Uniform deceleration within ``config.limit_fraction`` of the acceleration limits, all
    joints stopping together (a joint that would pass its position limit stops sooner, on
    its own; see ``_braking``), sampled at ``problem.times`` and checked by ``verify``.

    Called eagerly it runs two programs: the braking trajectory, and ``verify`` as
    ``jax.jit(verify)`` compiles it, so a caller that also verifies plans (the closed
    loop) compiles the check once per problem shape instead of once more inside a
    braking program. Under ``jit`` it traces inline.

    Returns:
      ``Fallback`` with ``braking`` True and ``delay`` 0 (the caller adds its step).
    """
    q, t_s = _braking(problem, config.limit_fraction)
    check = _verify(q, problem, config)
    return Fallback(
        trajectory=q,
        delay=jnp.zeros((), q.dtype),
        braking=jnp.asarray(True),
        safe=check.feasible,
        stop_time=t_s,
        check=check,
    )


@functools.partial(jax.jit, static_argnames="config")
def hold_if_infeasible(
    result: PlanResult, problem: PlanningProblem, step, config: PlannerConfig
) -> Fallback:
    """Paper V's wait, made physical: execute the plan if ok, else brake to rest.

    Args:
      result: the plan of ``problem``.
      problem: the query it answered (its start state is where braking starts).
      step: the replanning period, s: the delay added when not ok.
      config: the planner config (substeps, risk and bound of the check).

    Returns:
      ``Fallback``. When the plan is ok it is returned unchanged with ``safe`` True; else
      the braking trajectory, ``delay = step`` and ``safe`` from its own ``verify``.
    """
    ok = result.status == OK
    b = brake(problem, config)
    pick = lambda x, y: jnp.where(ok, x, y)  # noqa: E731
    mine = verify(result.trajectory, problem, config)
    return Fallback(
        trajectory=pick(result.trajectory, b.trajectory),
        delay=pick(0.0, jnp.asarray(step, b.trajectory.dtype)),
        braking=~ok,
        safe=pick(ok & mine.feasible, b.safe),
        stop_time=pick(0.0, b.stop_time),
        check=jax.tree_util.tree_map(pick, mine, b.check),
    )
