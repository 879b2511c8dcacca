"""The optimisation of ``plan`` as a program (docs/design.md §9): Adam over the starts' interior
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
from ._verify import Verification, derivatives, moving_index, verify_starts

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

    def due(self, state: PlannerState) -> PairData:
        """The pairs iteration ``state.iteration`` uses: re-selected at ``state``'s waypoints
        every ``reselect_every`` iterations, else ``state.active``."""
        return jax.lax.cond(
            state.iteration % self.config.reselect_every == 0,
            lambda: jax.vmap(self.select)(self.xs(state.z, state.anchor)),
            lambda: state.active,
        )  # fmt: skip

    def update(self, state: PlannerState, g, active: PairData) -> PlannerState:
        """One Adam step along the gradient g (K, T-2, dof) of the cost at ``active``."""
        z, i = state.z, state.iteration
        upd, adam = self.opt.update(jnp.nan_to_num(g), state.adam, z)
        z = z - self.rate(i) * upd
        if not self.config.covariant:
            z = jnp.clip(z, self.lo, self.hi)
        return PlannerState(z=z, anchor=state.anchor, adam=adam, active=active, iteration=i + 1)

    def run(self, state: PlannerState, n_iters: int) -> PlannerState:
        """``n_iters`` more iterations (static)."""

        def one(state, _):
            active = self.due(state)
            _, g = self.grad(state.z, state.anchor, active)
            return self.update(state, g, active), None

        return jax.lax.scan(one, state, None, length=n_iters)[0]

    def costs(self, state: PlannerState):
        """(K,) each start's cost at its current waypoints, at the pairs iteration
        ``state.iteration`` would use (``due``): the value of that iteration's
        ``value_and_grad``."""
        return jax.vmap(self.cost)(self.xs(state.z, state.anchor), self.due(state))

    def finish(self, state: PlannerState, costs=None):
        """Trajectories (K, T, dof), final costs (K,) (``costs``, computed when not given)
        and the checks of each (``verify_starts``)."""
        x = self.xs(state.z, state.anchor)
        trajs = jax.vmap(self.full)(x)
        costs = self.costs(state) if costs is None else costs
        checks = verify_starts(trajs, costs, self.prob, self.config)
        return trajs, costs, checks


def _optimise(prob: PlanningProblem, factors, x0, tuning, *, config: PlannerConfig):
    """Optimise the starts x0 (K, T-2, dof); return trajectories (K, T, dof), final costs
    (K,), the ``verify`` checks of each and the iterations run (1,).

    One ``lax.while_loop`` over iterations. Each iteration's ``value_and_grad`` gives the
    starts' costs at the current waypoints, so the convergence test and the result need
    no cost evaluation of their own. With ``tuning.stop_every`` = B, at the end of each
    block of B iterations the test asks whether the cheapest start's cost has stopped
    falling; only then, after the first block (``check_first_block``) or after the last
    iteration, are the starts verified (``lax.cond``), and the loop ends once one is
    feasible. A check of every start costs several iterations, so it runs once or twice.
    The iteration that ends the loop does not apply its step."""
    program = _Program(prob, factors, tuning, config)
    # the block length and the first-block rule are traced (``PlannerTuning``): B = 0, or
    # B >= N, never checks before the last iteration
    B, N = tuning.stop_every, config.n_iters
    early = (B > 0) & (B < N)
    B = jnp.maximum(B, 1)
    # the loop's carry is derived from x0, so that under ``shard_map`` every part of it
    # varies over the starts' axis as the loop's outputs do
    zero = 0 * x0.reshape(-1)[0]  # x0 is finite (sanitised)
    vary = lambda a: a + zero.astype(a.dtype)  # noqa: E731
    state = jax.tree_util.tree_map(vary, program.init(x0, select=False))  # iteration 0 selects
    # placeholders until the first check, built from the shapes (tracing ``finish`` for
    # them cost a second trace of ``verify``); ``lax.cond`` checks that they match
    K, T = x0.shape[0], x0.shape[1] + 2
    checks = Verification.zeros((K,), T, config.n_checks, x0.dtype)
    out = (jnp.zeros((K, T) + x0.shape[2:], x0.dtype), jnp.zeros((K,), x0.dtype), checks)
    out = jax.tree_util.tree_map(vary, out)
    # the first block's previous cost: -inf counts it as settled (``check_first_block``)
    first = jnp.where(tuning.check_first_block, -jnp.inf, jnp.inf)

    def body(carry):
        state, out, prev, _ = carry
        i = state.iteration
        active = program.due(state)
        costs, g = program.grad(state.z, state.anchor, active)
        now = jnp.min(costs)
        block_end = early & (i > 0) & (i % B == 0)
        settled = block_end & (prev - now <= tuning.stop_tol * jnp.abs(now))
        last = i >= N
        out = jax.lax.cond(settled | last, lambda: program.finish(state, costs), lambda: out)
        done = last | (settled & jnp.any(out[2].feasible))
        stepped = program.update(state, g, active)
        keep = lambda old, new: jnp.where(done, old, new)  # noqa: E731
        state = jax.tree_util.tree_map(keep, state, stepped)
        return state, out, jnp.where(block_end, now, prev), done

    carry = (state, out, zero + first, zero != 0)
    state, out, _, _ = jax.lax.while_loop(lambda c: ~c[3], body, carry)
    return (*out, state.iteration[None])
