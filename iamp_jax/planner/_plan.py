"""Batched multi-start ITOMP (paper VI.B, Theorem 2) as one jitted gradient program.

``plan(problem, config)``:
1. builds ``n_starts`` initial trajectories: the straight line (minimum-jerk timing),
   optionally the warm start, and quadratic curves through random milestones;
2. optimises all of them at once: ``vmap`` over starts of the cost gradient, ``lax.scan``
   over iterations, optax Adam updates, then a projection onto the joint limits;
3. verifies every start with the exact bound and picks the cheapest feasible one.

Start and goal waypoints are not decision variables, so they are exact. Invalid inputs
(NaN, delta outside (0, 1), configurations outside the limits, non-SPD covariances) give
status ``INVALID_INPUT`` and the start pose held, never NaNs.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P

from ..kernels import cov_factors
from ._costs import screen_merged, select_pairs, trajectory_cost, verify
from ._problem import INFEASIBLE, INVALID_INPUT, OK, PlannerConfig, PlanningProblem, PlanResult

__all__ = ["plan", "initial_trajectories", "hold_if_infeasible", "input_valid"]

DEFAULT_CONFIG = PlannerConfig()


def _min_jerk(tau):
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def initial_trajectories(problem: PlanningProblem, config: PlannerConfig):
    """(n_starts, T, dof) seeds: straight line, warm start, random milestones."""
    q0, qg, t = problem.q_start, problem.q_goal, problem.times
    lo, hi = problem.robot.q_limits[:, 0], problem.robot.q_limits[:, 1]
    s = _min_jerk((t - t[0]) / (t[-1] - t[0]))[:, None]  # (T, 1)
    line = q0 + s * (qg - q0)
    K = config.n_starts
    mid = 0.5 * (q0 + qg)
    span = jnp.minimum(hi - lo, 2 * jnp.pi)
    noise = jax.random.normal(problem.key, (K, q0.shape[0]), q0.dtype)
    milestone = jnp.clip(mid + config.milestone_std * noise * span / (2 * jnp.pi), lo, hi)
    ctrl = 2 * milestone - mid  # quadratic Bezier through the milestone at s = 1/2
    curves = (1 - s) ** 2 * q0 + 2 * s * (1 - s) * ctrl[:, None] + s**2 * qg  # (K, T, dof)
    curves = jnp.clip(curves, lo, hi)
    curves = curves.at[0].set(line)
    if K > 1:
        curves = curves.at[1].set(jnp.where(problem.use_warm, problem.warm, curves[1]))
    return curves


def input_valid(problem: PlanningProblem):
    """() bool, in the graph: the checks of ``PlanningProblem.create`` on traced values."""
    lo, hi = problem.robot.q_limits[:, 0], problem.robot.q_limits[:, 1]
    h = problem.human
    finite = jnp.all(
        jnp.array(
            [
                jnp.all(jnp.isfinite(x))
                for x in (problem.q_start, problem.qd_start, problem.q_goal, problem.times)
                + (h.weights, h.means, h.covs, problem.obstacle_spheres)
            ]
        )
    )
    tol = 1e-5
    inside = jnp.all(
        (problem.q_start >= lo - tol)
        & (problem.q_start <= hi + tol)
        & (problem.q_goal >= lo - tol)
        & (problem.q_goal <= hi + tol)
    )
    f = cov_factors(h.full_covs())
    spd = jnp.all((f.s[0] > 0) & (f.tr_adj > 0) & (f.det > 0) & (f.adj[5] > 0))
    delta_ok = (problem.delta > 0) & (problem.delta < 1)
    weights_ok = jnp.all(h.weights >= 0) & (jnp.sum(h.weights) <= 1 + 1e-4)
    times_ok = jnp.all(jnp.diff(problem.times) > 0)
    return finite & inside & spd & delta_ok & weights_ok & times_ok


def _optimise(prob: PlanningProblem, factors, x0, *, config: PlannerConfig):
    """Optimise the starts x0 (K, T-2, dof); return trajectories (K, T, dof), final costs
    (K,) and the ``verify`` checks of each."""
    lo, hi = prob.robot.q_limits[:, 0], prob.robot.q_limits[:, 1]

    def full(x):
        return jnp.concatenate([prob.q_start[None], x, prob.q_goal[None]])

    win = config.window_slice
    means_w = prob.human.means[:, win]
    moving = jnp.asarray([i for i, m in enumerate(prob.robot.sphere_moving) if m], jnp.int32)
    n_pairs = len(moving) * prob.human.radii.shape[0]
    k = min(config.active_pairs, n_pairs)

    def select(x):
        S = jax.vmap(prob.robot.spheres)(full(x)[win])[:, moving]
        return select_pairs(prob, screen_merged(prob, S, means_w, factors), means_w, factors, k)[1]

    def cost(x, active):
        return trajectory_cost(full(x), prob, config, active)[0]

    grad = jax.vmap(jax.value_and_grad(cost))
    opt = optax.adam(config.learning_rate)

    def step(carry, i):
        x, state, active = carry
        active = jax.lax.cond(
            i % config.reselect_every == 0, lambda: jax.vmap(select)(x), lambda: active
        )
        c, g = grad(x, active)
        g = jnp.nan_to_num(g)
        upd, state = opt.update(g, state, x)
        x = jnp.clip(optax.apply_updates(x, upd), lo, hi)
        return (x, state, active), jnp.min(c)

    active0 = jax.vmap(select)(x0)
    (x, _, _), _ = jax.lax.scan(step, (x0, opt.init(x0), active0), jnp.arange(config.n_iters))
    trajs = jax.vmap(full)(x)
    costs = jax.vmap(cost)(x, jax.vmap(select)(x))
    checks = jax.vmap(lambda q: verify(q, prob, config, factors))(trajs)
    return trajs, costs, checks


def plan(problem: PlanningProblem, config: PlannerConfig = DEFAULT_CONFIG) -> PlanResult:
    """Plan a trajectory from ``problem.q_start`` to ``problem.q_goal``.

    Jit it with ``config`` static (``iamp.plan`` is ``jax.jit(plan, static_argnames="config")``).

    Args:
      problem: the query (traced).
      config: shapes and optimiser settings (static).

    Returns:
      PlanResult: the best feasible start's trajectory (T, dof), or the least-violating
      one with status INFEASIBLE, or the start pose held with status INVALID_INPUT.
    """
    T = problem.times.shape[0]
    if T != config.n_waypoints:
        raise ValueError(
            f"problem has {T} waypoints but config.n_waypoints is {config.n_waypoints}."
        )
    if problem.human.means.shape[1] != T:
        raise ValueError(f"human means cover {problem.human.means.shape[1]} waypoints, not {T}.")
    valid = input_valid(problem)
    # sanitise so that invalid inputs cannot poison the program with NaNs
    lo, hi = problem.robot.q_limits[:, 0], problem.robot.q_limits[:, 1]
    safe = lambda x: jnp.clip(jnp.nan_to_num(x), lo, hi)  # noqa: E731
    h = problem.human
    covs = jnp.where(valid, h.full_covs(), jnp.eye(3, dtype=h.covs.dtype))
    prob = problem.replace(
        q_start=safe(problem.q_start),
        q_goal=safe(problem.q_goal),
        qd_start=jnp.nan_to_num(problem.qd_start),
        delta=jnp.where(valid, problem.delta, 0.5),
        human=type(h)(
            weights=jnp.where(valid, h.weights, 0.0),
            means=jnp.nan_to_num(h.means),
            covs=covs,
            radii=h.radii,
        ),
    )
    factors = cov_factors(prob.human.full_covs()[:, config.window_slice])
    x0 = initial_trajectories(prob, config)[:, 1:-1]  # decision variables: interior waypoints
    devices = jax.devices()
    if config.shard_starts and len(devices) > 1 and config.n_starts % len(devices) == 0:
        # DESIGN.md 5.11: starts are independent, so they shard over devices with no
        # communication until the final choice
        mesh = Mesh(np.array(devices), ("starts",))
        run = jax.shard_map(
            functools.partial(_optimise, config=config),
            mesh=mesh,
            in_specs=(P(), P(), P("starts")),
            out_specs=P("starts"),
        )
    else:
        run = functools.partial(_optimise, config=config)
    trajs, costs, checks = run(prob, factors, x0)
    feasible = checks["feasible"] & valid
    score = jnp.where(feasible, costs, jnp.inf)
    best = jnp.where(jnp.any(feasible), jnp.argmin(score), jnp.argmin(checks["violation"]))
    status = jnp.where(~valid, INVALID_INPUT, jnp.where(jnp.any(feasible), OK, INFEASIBLE))
    traj = jnp.where(valid, trajs[best], jnp.broadcast_to(prob.q_start, trajs[best].shape))
    pick = lambda k: checks[k][best]  # noqa: E731
    return PlanResult(
        trajectory=traj,
        times=problem.times,
        status=status.astype(jnp.int32),
        max_bound=pick("max_bound"),
        bound=pick("bound"),
        clearance=pick("clearance"),
        self_clearance=pick("self_clearance"),
        cost=jnp.nan_to_num(costs[best], nan=jnp.inf),
        costs=jnp.nan_to_num(costs, nan=jnp.inf),
        feasible=feasible,
        best=best.astype(jnp.int32),
    )


def hold_if_infeasible(result: PlanResult, q_safe, step: float):
    """Paper V: when no start is feasible, hold the last collision-free pose and wait.

    Args:
      result: the plan.
      q_safe: (dof,) last collision-free configuration (e.g. the current pose).
      step: the replanning period, s: the delay added when holding.

    Returns:
      ``(trajectory (T, dof), delay ())``: the plan and 0 when it is OK, else ``q_safe``
      held at every waypoint and ``step``.
    """
    ok = result.status == OK
    held = jnp.broadcast_to(jnp.asarray(q_safe, result.trajectory.dtype), result.trajectory.shape)
    return jnp.where(ok, result.trajectory, held), jnp.where(ok, 0.0, step)
