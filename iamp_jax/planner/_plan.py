"""Batched multi-start ITOMP (paper VI.B, Theorem 2) as one jitted gradient program.

``plan(problem, config)``:
1. builds ``n_starts`` initial trajectories: the straight line (minimum-jerk timing),
   optionally the warm start, and quadratic curves through random milestones;
2. optimises all of them at once (``_program``): ``vmap`` over starts of the cost
   gradient, ``lax.scan`` over iterations, Adam updates, a projection onto the limits;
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
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P

from ..kernels import cov_factors
from ._costs import human_factors
from ._problem import (
    INFEASIBLE,
    INVALID_INPUT,
    OK,
    PlannerConfig,
    PlannerTuning,
    PlanningProblem,
    PlanResult,
)
from ._program import PlannerState, _optimise, _Program

__all__ = ["plan", "init", "step", "result", "initial_trajectories", "input_valid"]

DEFAULT_CONFIG = PlannerConfig()


def _min_jerk(tau):
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def initial_trajectories(
    problem: PlanningProblem, config: PlannerConfig, tuning: PlannerTuning | None = None
):
    """(n_starts, T, dof) seeds: straight line, warm start, random milestones (each but
    the warm start leaves q_start with velocity qd_start and stops at q_goal)."""
    tuning = tuning or PlannerTuning.create(config)
    q0, qg, t = problem.q_start, problem.q_goal, problem.times
    lo, hi = problem.robot.q_limits[:, 0], problem.robot.q_limits[:, 1]
    duration = t[-1] - t[0]
    tau = ((t - t[0]) / duration)[:, None]  # (T, 1)
    s = _min_jerk(tau)
    # a cubic Hermite term carries the start velocity (zero at both ends, slope qd_start
    # at the start), so that a replan mid-motion does not begin with a velocity jump
    carry = duration * tau * (1 - tau) ** 2 * problem.qd_start
    line = jnp.clip(q0 + s * (qg - q0) + carry, lo, hi)
    K = config.n_starts
    mid = 0.5 * (q0 + qg)
    span = jnp.minimum(hi - lo, 2 * jnp.pi)
    noise = jax.random.normal(problem.key, (K, q0.shape[0]), q0.dtype)
    milestone = jnp.clip(mid + tuning.milestone_std * noise * span / (2 * jnp.pi), lo, hi)
    ctrl = 2 * milestone - mid  # quadratic Bezier through the milestone at s = 1/2
    curves = (1 - s) ** 2 * q0 + 2 * s * (1 - s) * ctrl[:, None] + s**2 * qg + carry
    curves = jnp.clip(curves, lo, hi)
    curves = curves.at[0].set(line)
    if K > 1:
        curves = curves.at[1].set(jnp.where(problem.use_warm, problem.warm, curves[1]))
    return curves


def input_valid(problem: PlanningProblem):
    """() bool, in the graph: the checks of ``PlanningProblem.create`` on traced values.

    Finite start, start velocity, goal, times, obstacles, boxes, human data and cost
    weights; start and goal inside the joint limits; SPD human covariances; human radii
    > 0 and static sphere radii >= 0; box half extents > 0; cost weights >= 0; delta in
    (0, 1); action weights >= 0 summing to <= 1; increasing times.
    """
    lo, hi = problem.robot.q_limits[:, 0], problem.robot.q_limits[:, 1]
    h = problem.human
    w = jax.tree_util.tree_leaves(problem.weights)
    arrays = (problem.q_start, problem.qd_start, problem.q_goal, problem.times, problem.delta)
    arrays += (h.weights, h.means, h.covs, h.radii, problem.obstacle_spheres)
    arrays += (problem.box_poses, problem.box_half, *w)
    finite = jnp.all(jnp.array([jnp.all(jnp.isfinite(x)) for x in arrays]))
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
    radii_ok = jnp.all(h.radii > 0) & jnp.all(problem.obstacle_spheres[:, 3] >= 0)
    boxes_ok = jnp.all(problem.box_half > 0)
    costs_ok = jnp.all(jnp.array([jnp.all(x >= 0) for x in w]))
    return finite & inside & spd & delta_ok & weights_ok & times_ok & radii_ok & boxes_ok & costs_ok


def plan(
    problem: PlanningProblem,
    config: PlannerConfig = DEFAULT_CONFIG,
    tuning: PlannerTuning | None = None,
) -> PlanResult:
    """Plan a trajectory from ``problem.q_start`` to ``problem.q_goal``.

    Jit it with ``config`` static (``iamp.plan`` is ``jax.jit(plan, static_argnames="config")``).

    Args:
      problem: the query (traced).
      config: shapes and optimiser settings (static).
      tuning: the hyperparameters traced as leaves (``PlannerTuning``; None: the
        config's values). A new tuning does not recompile.

    Returns:
      PlanResult: the best feasible start's trajectory (T, dof), or the least-violating
      one with status INFEASIBLE, or the start pose held with status INVALID_INPUT.

    What status OK guarantees (``verify``; defaults ``risk="body"``, ``substeps=4``,
    ``bound="grid"``), for the motion executed by linear interpolation in joint space:
    joint position, velocity and acceleration limits hold; static and self clearance are
    >= 0 at every instant (swept spheres); and at every instant of the dynamic window the
    probability that any robot sphere touches any human sphere is <= 1 - delta under the
    prediction's model: Gaussian human sphere centres (``HumanSpheres``, mixture over
    action hypotheses), means and covariances linear between waypoints, a centre's
    deviation from its mean fixed within a sub-interval. The probability is bounded by the
    union bound over all pairs (no independence assumed), each pair by min(eq. 11, the
    anchored grid bound). ``risk="pair"`` certifies only the paper's eq. 7 (the worst
    single pair); ``substeps=0`` only the waypoints.
    """
    prob, valid = _sanitise(problem, config)
    factors = human_factors(prob, config)
    tuning = tuning or PlannerTuning.create(config)
    x0 = initial_trajectories(prob, config, tuning)[:, 1:-1]  # the interior waypoints
    devices = jax.devices()
    if config.shard_starts and len(devices) > 1 and config.n_starts % len(devices) == 0:
        # docs/design.md §5.11: starts are independent, so they shard over devices with no
        # communication until the final choice
        mesh = Mesh(np.array(devices), ("starts",))
        run = jax.shard_map(
            functools.partial(_optimise, config=config),
            mesh=mesh,
            in_specs=(P(), P(), P("starts"), P()),
            out_specs=P("starts"),
        )
    else:
        run = functools.partial(_optimise, config=config)
    trajs, costs, checks, iterations = run(prob, factors, x0, tuning)
    return _choose(problem, prob, valid, trajs, costs, checks, jnp.max(iterations))


def _sanitise(problem: PlanningProblem, config: PlannerConfig):
    """(prob, valid): shapes checked; invalid traced inputs replaced by harmless values so
    that they cannot poison the program with NaNs."""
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
    keep = lambda x, fallback: jnp.where(valid, x, fallback)  # noqa: E731
    O = problem.obstacle_spheres
    prob = problem.replace(
        q_start=safe(problem.q_start),
        q_goal=safe(problem.q_goal),
        qd_start=jnp.nan_to_num(problem.qd_start),
        times=keep(problem.times, jnp.linspace(0.0, 1.0, T, dtype=problem.times.dtype)),
        delta=keep(problem.delta, 0.5),
        obstacle_spheres=keep(O, jnp.zeros_like(O).at[:, :3].set(1e3)),
        box_poses=keep(problem.box_poses, jnp.eye(4, dtype=O.dtype).at[:3, 3].set(1e3)),
        box_half=keep(problem.box_half, 0.1),
        weights=jax.tree_util.tree_map(lambda x: keep(x, 0.0), problem.weights),
        human=type(h)(
            weights=keep(h.weights, 0.0),
            means=jnp.nan_to_num(h.means),
            covs=covs,
            radii=keep(h.radii, 0.1),
        ),
    )
    return prob, valid


def _choose(problem, prob, valid, trajs, costs, checks, iterations) -> PlanResult:
    """The cheapest feasible start, else the least violating one (``plan``'s result)."""
    feasible = checks.feasible & valid
    score = jnp.where(feasible, costs, jnp.inf)
    best = jnp.where(jnp.any(feasible), jnp.argmin(score), jnp.argmin(checks.violation))
    status = jnp.where(~valid, INVALID_INPUT, jnp.where(jnp.any(feasible), OK, INFEASIBLE))
    traj = jnp.where(valid, trajs[best], jnp.broadcast_to(prob.q_start, trajs[best].shape))
    pick = lambda k: getattr(checks, k)[best]  # noqa: E731
    return PlanResult(
        trajectory=traj,
        times=problem.times,
        status=status.astype(jnp.int32),
        max_bound=pick("max_bound"),
        bound=pick("bound"),
        bound_checks=pick("bound_checks"),
        clearance=pick("clearance"),
        self_clearance=pick("self_clearance"),
        cost=jnp.nan_to_num(costs[best], nan=jnp.inf),
        costs=jnp.nan_to_num(costs, nan=jnp.inf),
        feasible=feasible,
        best=best.astype(jnp.int32),
        iterations=jnp.asarray(iterations, jnp.int32),
    )


def init(
    problem: PlanningProblem,
    config: PlannerConfig = DEFAULT_CONFIG,
    tuning: PlannerTuning | None = None,
) -> PlannerState:
    """Seed the starts (``initial_trajectories``) and select their active pairs.

    ``result(step(init(p, c), p, c, n_iters=c.n_iters), p, c)`` is ``plan(p, c)`` (without
    the sharding over devices). Jit each with ``config`` (and ``n_iters``) static."""
    tuning = tuning or PlannerTuning.create(config)
    prob, _ = _sanitise(problem, config)
    x0 = initial_trajectories(prob, config, tuning)[:, 1:-1]
    return _Program(prob, human_factors(prob, config), tuning, config).init(x0)


def step(
    state: PlannerState,
    problem: PlanningProblem,
    config: PlannerConfig = DEFAULT_CONFIG,
    tuning: PlannerTuning | None = None,
    n_iters: int = 1,
) -> PlannerState:
    """Run ``n_iters`` more iterations (static). The problem may change between calls
    (e.g. a fresher prediction): the optimisation continues on the new one."""
    if not isinstance(n_iters, int) or n_iters < 0:
        raise ValueError(f"n_iters must be a non-negative int (static), got {n_iters!r}.")
    if state.z.shape != (config.n_starts, config.n_waypoints - 2, problem.robot.dof):
        raise ValueError(
            f"state holds {state.z.shape[0]} starts x {state.z.shape[1] + 2} waypoints but "
            f"config asks for {config.n_starts} x {config.n_waypoints}; make the state with "
            "init(problem, config) of the same config."
        )
    tuning = tuning or PlannerTuning.create(config)
    prob, _ = _sanitise(problem, config)
    return _Program(prob, human_factors(prob, config), tuning, config).run(state, n_iters)


def result(
    state: PlannerState,
    problem: PlanningProblem,
    config: PlannerConfig = DEFAULT_CONFIG,
    tuning: PlannerTuning | None = None,
) -> PlanResult:
    """Verify every start and return the best as ``plan`` does (same guarantees)."""
    tuning = tuning or PlannerTuning.create(config)
    prob, valid = _sanitise(problem, config)
    program = _Program(prob, human_factors(prob, config), tuning, config)
    return _choose(problem, prob, valid, *program.finish(state), state.iteration)
