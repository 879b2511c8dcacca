"""The optimisation of ``plan`` as a program (DESIGN.md 9): Adam over the starts' interior
waypoints, optionally in the coordinates of the smoothness metric (``covariant``), with
the active robot-human pairs re-selected every ``reselect_every`` iterations.

``_Program`` holds the pieces for one sanitised problem; ``PlannerState`` is the
optimisation in progress, so that ``plan`` and the ``init`` / ``step`` / ``result`` API
share one implementation.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax

from ._costs import PairData, screen_merged, select_pairs, trajectory_cost
from ._problem import PlannerConfig, PlanningProblem
from ._verify import derivatives, moving_index, verify

__all__ = ["PlannerState", "smoothing_basis"]


def smoothing_basis(times):
    """(T-2, T-2) B = A^-1 with A = D^T D, D (T, T-2) the map from the interior waypoints
    to the finite-difference accelerations (``derivatives``, start and goal fixed) on the
    grid ``times`` (T,), scaled so that its largest absolute row sum is 1 (a unit step in
    every coordinate moves no waypoint by more than one unit). Column j is the smoothest
    displacement that moves waypoint j: a bump over the whole trajectory."""
    if times.ndim != 1 or times.shape[0] < 3:
        raise ValueError(f"times must have shape (T,) with T >= 3, got {times.shape}.")
    T = times.shape[0]

    def acc(x):  # (T-2,) one joint's interior waypoints -> (T,) accelerations
        q = jnp.concatenate([jnp.zeros(1, x.dtype), x, jnp.zeros(1, x.dtype)])[:, None]
        return derivatives(q, times, jnp.zeros(1, x.dtype))[1][:, 0]

    D = jax.jacfwd(acc)(jnp.zeros(T - 2, times.dtype))
    A = D.T @ D
    B = jnp.linalg.inv(A + 1e-9 * jnp.trace(A) * jnp.eye(T - 2, dtype=A.dtype))
    return B / jnp.max(jnp.sum(jnp.abs(B), axis=1))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PlannerState:
    """The optimisation in progress (``init`` / ``step`` / ``result``, in optax's style), so
    that a control loop can spend whatever time it has and resume.

    K = n_starts, T = n_waypoints."""

    z: jax.Array
    """(K, T-2, dof) decision variables: the interior waypoints, or with ``covariant`` the
    coordinates of their displacement from ``anchor``."""
    anchor: jax.Array
    """(K, T-2, dof) the seeds' interior waypoints (``initial_trajectories``)."""
    adam: object
    """optax's ``scale_by_adam`` state."""
    active: PairData
    """The robot-human pairs the cost evaluates exactly, re-selected every
    ``reselect_every`` iterations."""
    iteration: jax.Array
    """() int32 iterations done."""


class _Program:
    """The pieces of one optimisation over problem ``prob`` (sanitised), shared by ``plan``
    and the ``init`` / ``step`` / ``result`` API."""

    def __init__(self, prob: PlanningProblem, factors, tuning, config: PlannerConfig):
        self.prob, self.config, self.tuning = prob, config, tuning
        lo, hi = prob.robot.q_limits[:, 0], prob.robot.q_limits[:, 1]
        self.lo, self.hi = lo, hi
        if config.covariant:  # decision variables z: x = x0 + B z (``smoothing_basis``)
            B = smoothing_basis(prob.times)
            self.to_x = lambda z, x0: jnp.clip(x0 + B @ z, lo, hi)
        else:
            self.to_x = lambda z, x0: z
        self.xs = jax.vmap(self.to_x)
        win = config.window_slice
        self.win, self.means_w = win, prob.human.means[:, win]
        self.moving = moving_index(prob.robot)
        n_pairs = len(self.moving) * prob.human.radii.shape[0]
        self.k = min(config.active_pairs, n_pairs)
        self.factors = factors
        self.opt = optax.scale_by_adam()  # the step size is traced (``PlannerTuning``)
        self.grad = jax.vmap(jax.value_and_grad(self.cost_z))

    def full(self, x):
        return jnp.concatenate([self.prob.q_start[None], x, self.prob.q_goal[None]])

    def select(self, x):
        S = jax.vmap(self.prob.robot.spheres)(self.full(x)[self.win])[:, self.moving]
        screen = screen_merged(self.prob, S, self.means_w, self.factors[0])
        return select_pairs(self.prob, screen, self.means_w, self.factors, self.k)

    def cost(self, x, active):
        return trajectory_cost(self.full(x), self.prob, self.config, active, self.tuning)[0]

    def cost_z(self, z, anchor, active):
        return self.cost(self.to_x(z, anchor), active)

    def rate(self, i):
        """optax.cosine_decay_schedule with a traced initial value."""
        lr, c = self.tuning.learning_rate, self.config
        if c.lr_decay >= 1.0:
            return lr
        n = max(c.n_iters, 1)
        cos = 0.5 * (1 + jnp.cos(jnp.pi * jnp.minimum(i, n) / n))
        return lr * ((1 - c.lr_decay) * cos + c.lr_decay)

    def init(self, x0, select: bool = True) -> PlannerState:
        """The state before iteration 0. Iteration 0 selects the active pairs anyway
        (``reselect_every``), so ``select=False`` leaves them zero, for a program that
        runs at least one iteration before anything reads them."""
        z0 = jnp.zeros_like(x0) if self.config.covariant else x0
        pick = jax.vmap(self.select)
        active = pick(x0) if select else jax.tree_util.tree_map(
            jnp.zeros_like, jax.eval_shape(pick, x0))  # fmt: skip
        return PlannerState(
            z=z0, anchor=x0, adam=self.opt.init(z0), active=active,
            iteration=jnp.zeros((), jnp.int32),
        )  # fmt: skip

    def run(self, state: PlannerState, n_iters: int, limit: int | None = None) -> PlannerState:
        """``n_iters`` more iterations (static); with ``limit``, those from iteration
        ``limit`` on leave the state unchanged (the last, partial block of early stopping)."""
        cfg, x0 = self.config, state.anchor

        def one(carry, _):
            z, adam, active, i = carry
            active = jax.lax.cond(
                i % cfg.reselect_every == 0, lambda: jax.vmap(self.select)(self.xs(z, x0)),
                lambda: active,
            )  # fmt: skip
            _, g = self.grad(z, x0, active)
            upd, new_adam = self.opt.update(jnp.nan_to_num(g), adam, z)
            new_z = z - self.rate(i) * upd
            if not cfg.covariant:
                new_z = jnp.clip(new_z, self.lo, self.hi)
            if limit is None:
                return (new_z, new_adam, active, i + 1), None
            go = i < limit
            keep = lambda new, old: jnp.where(go, new, old)  # noqa: E731
            z, adam = keep(new_z, z), jax.tree_util.tree_map(keep, new_adam, adam)
            return (z, adam, active, i + go.astype(i.dtype)), None

        carry = (state.z, state.adam, state.active, state.iteration)
        (z, adam, active, i), _ = jax.lax.scan(one, carry, None, length=n_iters)
        return PlannerState(z=z, anchor=x0, adam=adam, active=active, iteration=i)

    def costs(self, state: PlannerState):
        """(K,) each start's cost at its current waypoints, at the pairs its optimisation
        last selected (``state.active``)."""
        return jax.vmap(self.cost)(self.xs(state.z, state.anchor), state.active)

    def finish(self, state: PlannerState, costs=None):
        """Trajectories (K, T, dof), final costs (K,) (``costs``, computed when not given)
        and the ``verify`` checks of each."""
        x = self.xs(state.z, state.anchor)
        trajs = jax.vmap(self.full)(x)
        costs = self.costs(state) if costs is None else costs
        checks = jax.vmap(lambda q: verify(q, self.prob, self.config))(trajs)
        return trajs, costs, checks


def _optimise(prob: PlanningProblem, factors, x0, tuning, *, config: PlannerConfig):
    """Optimise the starts x0 (K, T-2, dof); return trajectories (K, T, dof), final costs
    (K,), the ``verify`` checks of each and the iterations run (1,).

    With ``config.stop_every`` the iterations run in blocks under a ``lax.while_loop`` (a
    last, partial block when ``n_iters`` is not a multiple).
    After each block the starts' costs (one evaluation each, at the pairs already
    selected) tell whether the cheapest has stopped falling; only then, after the first
    block (``check_first_block``) or after the last, are the starts verified
    (``lax.cond``), and the loop ends once one is feasible. A check of every start costs
    several iterations, so it runs once or twice."""
    program = _Program(prob, factors, tuning, config)
    B = config.stop_every
    if not B or B >= config.n_iters:
        state = program.run(program.init(x0, select=config.n_iters == 0), config.n_iters)
        return (*program.finish(state), state.iteration[None])

    def more(carry):
        state, _, _, done = carry
        return ~done & (state.iteration < config.n_iters)

    def body(carry):  # one block; the loop compiles each piece once
        state, out, prev, _ = carry
        state = program.run(state, B, limit=config.n_iters)
        costs = program.costs(state)  # serve both the test and the result
        now = jnp.min(costs)
        settled = prev - now <= tuning.stop_tol * jnp.abs(now)
        last = state.iteration >= config.n_iters
        out = jax.lax.cond(settled | last, lambda: program.finish(state, costs), lambda: out)
        done = (settled | last) & jnp.any(out[2].feasible)
        return state, out, now, done

    state = program.init(x0, select=False)  # n_iters > stop_every >= 1 here
    # placeholders until the first check, derived from x0 so that under ``shard_map``
    # they vary over the starts' axis as the loop's outputs do
    zero = 0 * x0.reshape(-1)[0]  # x0 is finite (sanitised)
    fill = lambda a: jnp.broadcast_to(zero.astype(a.dtype), a.shape)  # noqa: E731
    out = jax.tree_util.tree_map(fill, jax.eval_shape(program.finish, state))
    # the first block's previous cost: -inf counts it as settled (``check_first_block``)
    first = -jnp.inf if config.check_first_block else jnp.inf
    carry = (state, out, zero + first, zero != 0)
    state, out, _, _ = jax.lax.while_loop(more, body, carry)
    return (*out, state.iteration[None])
