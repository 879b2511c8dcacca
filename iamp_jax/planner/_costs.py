"""Cost terms of one trajectory (paper eqs. 6-7, 12); feasibility is ``_verify``'s.

A trajectory is q (T, dof) at times t (T,). Finite differences with the start velocity and
a stop at the goal as boundary conditions give velocities (T-1, dof) and accelerations
(T, dof). All terms are means or sums of squared hinge excesses, smooth in q. The cost is
evaluated at the waypoints only: a cheaper stand-in for ``verify``'s continuous check.

The dynamic (human) term constrains the collision bound to ``<= 1 - delta``: per pair
(``risk="pair"``, eq. 7) or summed over the selected pairs of a waypoint (``risk="body"``,
the union bound). It is a squared hinge on the log of the bound:
- in the log domain the bound's many orders of magnitude become distances, so the
  gradient neither vanishes far away nor saturates where the clipped bound reaches 1;
- the hinge aims at ``(1 - delta) exp(-margin)``, so a finite penalty weight still
  lands inside the feasible set; feasibility itself is always decided by the exact
  bound (``verify``), never by the penalty value;
- an augmented Lagrangian would need outer multiplier updates inside the fixed
  100-iteration scan; the margin gives the same effect with no extra state.
Where a human mean lies inside a robot sphere the bound is flat, so a depth term
``sum_c p(c) relu(r - ||mu_c - o||)^2`` pushes the sphere out.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ..kernels import CovFactors
from ..kernels._geometry import sq_dist
from ._problem import PlannerConfig, PlannerTuning, PlanningProblem
from ._verify import (
    derivatives,
    log_peak,
    moving_index,
    pair_factors,
    pair_log_bounds,
    static_distances,
    take_pairs,
)

__all__ = [
    "trajectory_cost",
    "screen_merged",
    "select_pairs",
    "exact_pairs",
    "PairData",
]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PairData:
    """Human-side data of the robot-human pairs the optimisation evaluates exactly,
    gathered once per selection so that the loop gathers only robot spheres."""

    robot_index: jax.Array
    """(Tw, k) robot sphere index (into the moving spheres) of each pair."""
    means: jax.Array
    """(A, Tw, k, 3) human sphere centre means, m."""
    vol: CovFactors
    """``cov_factors`` of the covariances, entries (A, Tw, k)."""
    box: object
    """``box_factors`` of the covariances, entries (A, Tw, k) (None for bound="volume")."""
    radius: jax.Array
    """(Tw, k) human sphere radius, m."""


def human_factors(problem: PlanningProblem, config: PlannerConfig):
    """(vol, box) factors of the window's human covariances, entries (A, Tw, H)."""
    return pair_factors(problem.human.full_covs()[:, config.window_slice], config)


def _screen_terms(problem: PlanningProblem, spheres_w, factors: CovFactors):
    """Shared pieces of the screens: ``c`` (A, Tw, H) = log p(c) + log N_max (+inf for
    singular S), ``half_inv`` (A, Tw, H) = 1 / (2 ||S||_F), the summed radii r (Tw, R, H)
    and ``log V + log A`` (Tw, R, H)."""
    h = problem.human
    logw = jnp.log(jnp.maximum(h.weights, 1e-30))[:, None, None]
    c = logw + log_peak(factors)
    r = spheres_w[:, :, 3:4] + h.radii
    log_vol = jnp.log(4.0 / 3.0 * jnp.pi) + 3.0 * jnp.log(r) + jnp.log(float(h.weights.shape[0]))
    return c, 0.5 / factors.fro, r, log_vol


def screen_merged(problem: PlanningProblem, spheres_w, means_w, factors: CovFactors):
    """A cheap ranking score (Tw, R, H) of every robot-human pair: the A hypotheses of each
    human sphere merged into one ball (their mean centre, grown by their spread) with the
    largest constant. An upper bound of the eq. 7 mixture's volume bound, used only to
    choose which pairs the optimisation evaluates exactly (``verify`` does not use it).

    spheres_w (Tw, R, 4); means_w (A, Tw, H, 3); factors entries (A, Tw, H).
    """
    c, half_inv, r, log_vol = _screen_terms(problem, spheres_w, factors)
    c, half_inv = jnp.max(c, axis=0), jnp.min(half_inv, axis=0)  # (Tw, H)
    centre = jnp.mean(means_w, axis=0)  # (Tw, H, 3)
    spread = jnp.max(jnp.linalg.norm(means_w - centre, axis=-1), axis=0)  # (Tw, H)
    dist = jnp.sqrt(sq_dist(centre[:, None], spheres_w[:, :, None, :3]) + 1e-12)
    d = jnp.maximum(dist - r - spread[:, None], 0.0)
    return log_vol + c[:, None] - half_inv[:, None] * d**2


def select_pairs(problem: PlanningProblem, screen, means_w, factors, k: int) -> PairData:
    """The k pairs per waypoint with the largest screen (Tw, R, H), human data gathered.

    ``factors`` is ``(vol, box)`` from ``human_factors``."""
    H = problem.human.radii.shape[0]
    idx = jax.lax.top_k(screen.reshape(screen.shape[0], -1), k)[1]
    ri, hi = idx // H, idx % H
    take = lambda x: take_pairs(x, hi)  # noqa: E731
    vol, box = factors
    return PairData(
        robot_index=ri,
        means=take(means_w),
        vol=jax.tree_util.tree_map(take, vol),
        box=None if box is None else jax.tree_util.tree_map(take, box),
        radius=problem.human.radii[hi],
    )


def exact_pairs(problem: PlanningProblem, spheres_w, pairs: PairData, config, iters: int):
    """Log mixture bound (Tw, k) and weighted depth (Tw, k) of the selected pairs.

    spheres_w (Tw, R, 4). The hypotheses' bounds are NOT clipped at 1 here (``verify``
    clips them, as ``kernels.mixture_collision_bound`` does): the unclipped log keeps a
    gradient where a hypothesis' bound saturates.
    """
    h = problem.human
    # the robot spheres of the pairs as a one-hot product: a gather here is fused into
    # every consumer of ``o`` by XLA:CPU and made the gradient 2.5x slower (measured)
    onehot = jax.nn.one_hot(pairs.robot_index, spheres_w.shape[1], dtype=spheres_w.dtype)
    o = jnp.einsum("tkr,trc->tkc", onehot, spheres_w)  # (Tw, k, 4)
    r = o[..., 3] + pairs.radius  # (Tw, k)
    lb = pair_log_bounds(
        pairs.means, pairs.vol, pairs.box, o[..., :3], r, config, iters, config.cost_grid_cells
    )
    logw = jnp.log(jnp.maximum(h.weights, 1e-30))[:, None, None]
    mix = jax.nn.logsumexp(lb + logw, axis=0)
    dist = jnp.sqrt(sq_dist(pairs.means, o[None, ..., :3]) + 1e-12)
    depth = jnp.sum(h.weights[:, None, None] * jnp.maximum(r - dist, 0.0) ** 2, axis=0)
    return mix, depth


def trajectory_cost(
    q, problem: PlanningProblem, config: PlannerConfig, pairs: PairData, tuning=None
):
    """Total cost () and its terms (dict of ()) of one trajectory q (T, dof).

    ``pairs`` (from ``select_pairs``) are the robot-human pairs per window waypoint whose
    exact bound enters the dynamic term. With ``risk="body"`` the hinge acts on the sum of
    their mixture bounds per waypoint (the union bound), with ``"pair"`` on each pair.
    ``tuning`` (``PlannerTuning``; None: the config's values) gives the margins and the
    limit fraction.
    """
    tuning = tuning or PlannerTuning.create(config)
    w = problem.weights
    rob = problem.robot
    v, a = derivatives(q, problem.times, problem.qd_start)
    terms = {}
    terms["acceleration"] = w.acceleration * jnp.mean(jnp.sum(a**2, -1))
    terms["velocity"] = w.velocity * jnp.mean(jnp.sum(v**2, -1))
    u = tuning.limit_fraction
    lim = (
        jnp.sum(jnp.maximum(jnp.abs(v) / rob.v_limits - u, 0.0) ** 2)
        + jnp.sum(jnp.maximum(jnp.abs(a) / rob.a_limits - u, 0.0) ** 2)
        + jnp.sum(jnp.maximum(q - rob.q_limits[:, 1], 0.0) ** 2)
        + jnp.sum(jnp.maximum(rob.q_limits[:, 0] - q, 0.0) ** 2)
    )
    terms["limits"] = w.limits * lim
    S = jax.vmap(rob.spheres)(q)  # (T, S, 4)
    Sm = S[:, moving_index(rob)]
    d = static_distances(problem, Sm)
    terms["static"] = w.static * jnp.sum(jnp.maximum(tuning.static_margin - d, 0.0) ** 2)
    ds = rob.self_distances(S)
    terms["self_collision"] = w.self_collision * jnp.sum(
        jnp.maximum(tuning.self_margin - ds, 0.0) ** 2
    )
    mix, depth = exact_pairs(problem, Sm[config.window_slice], pairs, config, config.bound_iters)
    if config.risk == "body":
        mix = jax.nn.logsumexp(mix, axis=-1)  # (Tw,) union over the selected pairs
    thr = jnp.log1p(-problem.delta) - tuning.human_log_margin
    excess = jnp.maximum(jnp.minimum(mix, 50.0) - thr, 0.0)
    scale = jnp.sum(problem.human.weights) > 0  # no person: no term
    terms["human"] = scale * w.human * (jnp.sum(excess**2) + jnp.sum(depth) / 1e-4)
    return sum(terms.values()), terms
