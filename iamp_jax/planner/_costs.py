"""Cost terms and feasibility measures of one trajectory (paper eqs. 6-7, 12).

A trajectory is q (T, dof) at times t (T,). Finite differences with the start velocity and
a stop at the goal as boundary conditions give velocities (T-1, dof) and accelerations
(T, dof). All terms are means or sums of squared hinge excesses, smooth in q.

The dynamic (human) term constrains the eq. 7 mixture bound to ``<= 1 - delta``. It is a
squared hinge on the log of the bound, per robot-human sphere pair:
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

import jax
import jax.numpy as jnp

from ..kernels import CovFactors, cov_factors, log_bound_pairs
from ..kernels._collision import _LOG_2PI
from ._problem import PlannerConfig, PlanningProblem

__all__ = [
    "derivatives",
    "trajectory_cost",
    "verify",
    "static_distances",
    "box_sdf",
    "screen_pairs",
    "select_pairs",
    "exact_pairs",
]


def derivatives(q, times, qd_start):
    """Velocities (T-1, dof) and accelerations (T, dof) of q (T, dof)."""
    dt = jnp.diff(times)
    v = jnp.diff(q, axis=0) / dt[:, None]
    vb = jnp.concatenate([qd_start[None], v, jnp.zeros_like(v[:1])])  # (T+1, dof)
    dtb = jnp.concatenate([dt[:1], dt, dt[-1:]])
    a = jnp.diff(vb, axis=0) / (0.5 * (dtb[1:] + dtb[:-1]))[:, None]
    return v, a


def box_sdf(points, poses, half):
    """Signed distance of points (..., 3) to boxes (B, 4, 4), (B, 3) -> (..., B).

    Written per component: under vmap XLA:CPU runs it 1.7x faster than an einsum."""
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    rel = points[..., None, :] - t  # (..., B, 3)
    d = [
        jnp.abs(rel[..., 0] * R[:, 0, i] + rel[..., 1] * R[:, 1, i] + rel[..., 2] * R[:, 2, i])
        - half[:, i]
        for i in range(3)
    ]
    worst = jnp.maximum(jnp.maximum(d[0], d[1]), d[2])
    outside = jnp.sqrt(sum(jnp.maximum(x, 0.0) ** 2 for x in d) + 1e-12)
    return jnp.where(worst > 0, outside, worst)


def static_distances(problem: PlanningProblem, spheres):
    """Clearances (..., R, O + B) of robot spheres (..., R, 4) to the static obstacles, m."""
    c, r = spheres[..., :3], spheres[..., 3]
    O = problem.obstacle_spheres
    d_sph = (
        jnp.sqrt(jnp.sum((c[..., None, :] - O[:, :3]) ** 2, -1) + 1e-12) - O[:, 3] - r[..., None]
    )
    d_box = box_sdf(c, problem.box_poses, problem.box_half) - r[..., None]
    return jnp.concatenate([d_sph, d_box], axis=-1)


def _robot_spheres(problem: PlanningProblem, q):
    """All robot spheres (T, S, 4) along q (T, dof)."""
    return jax.vmap(problem.robot.spheres)(q)


def _moving(problem: PlanningProblem):
    return jnp.asarray([i for i, m in enumerate(problem.robot.sphere_moving) if m], jnp.int32)


def _screen_terms(problem: PlanningProblem, spheres_w, factors: CovFactors):
    """Shared pieces of the screens: ``c`` (A, Tw, H) = log p(c) + log N_max (+inf for
    singular S), ``half_inv`` (A, Tw, H) = 1 / (2 ||S||_F), the summed radii r (Tw, R, H)
    and ``log V + log A`` (Tw, R, H)."""
    h = problem.human
    logw = jnp.log(jnp.maximum(h.weights, 1e-30))[:, None, None]
    c = logw - 1.5 * _LOG_2PI - 0.5 * jnp.log(jnp.maximum(factors.det, 1e-30))
    c = jnp.where(factors.det > 0, c, jnp.inf)
    r = spheres_w[:, :, 3:4] + h.radii
    log_vol = jnp.log(4.0 / 3.0 * jnp.pi) + 3.0 * jnp.log(r) + jnp.log(float(h.weights.shape[0]))
    return c, 0.5 / factors.fro, r, log_vol


def screen_pairs(problem: PlanningProblem, spheres_w, means_w, factors: CovFactors):
    """Cheap rigorous log mixture bound (Tw, R, H) for every robot-human sphere pair.

    Every point of the ball lies at least ``d = max(0, ||mu - o|| - r)`` from mu, and
    ``(x - mu)^T S^-1 (x - mu) >= ||x - mu||^2 / w_max >= d^2 / ||S||_F``, so
    ``log V + log N_max - d^2 / (2 ||S||_F)`` bounds each hypothesis' exact log bound, and
    ``log A + max_c (log p(c) + ...)`` bounds the eq. 7 mixture. No Newton iterations, no
    exponentials: it ranks the pairs and bounds the ones not computed exactly.

    spheres_w (Tw, R, 4); means_w (A, Tw, H, 3); factors entries (A, Tw, H).
    """
    c, half_inv, r, log_vol = _screen_terms(problem, spheres_w, factors)
    o = spheres_w[None, :, :, None, :3]  # (1, Tw, R, 1, 3)
    dist = jnp.sqrt(jnp.sum((means_w[:, :, None] - o) ** 2, -1) + 1e-12)  # (A, Tw, R, H)
    d = jnp.maximum(dist - r, 0.0)
    return log_vol + jnp.max(c[:, :, None] - half_inv[:, :, None] * d**2, axis=0)


def screen_merged(problem: PlanningProblem, spheres_w, means_w, factors: CovFactors):
    """A cheaper ranking score (Tw, R, H): the A hypotheses of each human sphere merged into
    one ball (their mean centre, grown by their spread) with the largest constant. It is an
    upper bound of ``screen_pairs`` as well, but A times cheaper; ``verify`` does not use it.
    """
    c, half_inv, r, log_vol = _screen_terms(problem, spheres_w, factors)
    c, half_inv = jnp.max(c, axis=0), jnp.min(half_inv, axis=0)  # (Tw, H)
    centre = jnp.mean(means_w, axis=0)  # (Tw, H, 3)
    spread = jnp.max(jnp.linalg.norm(means_w - centre, axis=-1), axis=0)  # (Tw, H)
    dist = jnp.sqrt(jnp.sum((centre[:, None] - spheres_w[:, :, None, :3]) ** 2, -1) + 1e-12)
    d = jnp.maximum(dist - r - spread[:, None], 0.0)
    return log_vol + c[:, None] - half_inv[:, None] * d**2


def select_pairs(problem: PlanningProblem, screen, means_w, factors: CovFactors, k: int):
    """The k pairs per waypoint with the largest screened bound, human data gathered.

    Returns:
      ``(idx, active)``: idx (Tw, k) flat pair indices; active = ``(ri (Tw, k) robot
      sphere index, packed (A, Tw, k, C))`` where packed holds each chosen human sphere's
      mean (3), covariance factors (16) and radius (1), so the optimisation loop gathers
      only robot spheres.
    """
    h = problem.human
    H = h.radii.shape[0]
    idx = jax.lax.top_k(screen.reshape(screen.shape[0], -1), k)[1]
    ri, hi = idx // H, idx % H
    leaves = jax.tree_util.tree_leaves(factors)
    A, Tw = means_w.shape[:2]
    packed = jnp.concatenate(
        [means_w, jnp.stack(leaves, -1), jnp.broadcast_to(h.radii[:, None], (A, Tw, H, 1))], -1
    )
    return idx, (ri, jnp.take_along_axis(packed, hi[None, :, :, None], axis=2))


def exact_pairs(problem: PlanningProblem, spheres_w, active, iters: int):
    """Exact log mixture bound (Tw, k) and weighted depth (Tw, k) for selected pairs.

    spheres_w (Tw, R, 4); active from ``select_pairs``.
    """
    h = problem.human
    ri, g = active
    o = jnp.take_along_axis(spheres_w, ri[..., None], axis=1)  # (Tw, k, 4)
    mu = g[..., :3]
    f = CovFactors(
        tuple(g[..., 3 + i] for i in range(6)),
        tuple(g[..., 9 + i] for i in range(6)),
        *(g[..., 15 + i] for i in range(4)),
    )
    r = o[..., 3] + g[0, ..., -1]  # (Tw, k)
    lb = log_bound_pairs(mu, f, o[None, ..., :3], r[None], iters=iters)  # (A, Tw, k)
    logw = jnp.log(jnp.maximum(h.weights, 1e-30))[:, None, None]
    mix = jax.nn.logsumexp(lb + logw, axis=0)
    dist = jnp.sqrt(jnp.sum((mu - o[None, ..., :3]) ** 2, -1) + 1e-12)
    depth = jnp.sum(h.weights[:, None, None] * jnp.maximum(r - dist, 0.0) ** 2, axis=0)
    return mix, depth


def trajectory_cost(q, problem: PlanningProblem, config: PlannerConfig, active):
    """Total cost () and its terms (dict of ()) of one trajectory q (T, dof).

    ``active`` (from ``select_pairs``) are the robot-human pairs per window waypoint whose
    exact bound enters the dynamic term.
    """
    w = problem.weights
    rob = problem.robot
    v, a = derivatives(q, problem.times, problem.qd_start)
    terms = {}
    terms["acceleration"] = w.acceleration * jnp.mean(jnp.sum(a**2, -1))
    terms["velocity"] = w.velocity * jnp.mean(jnp.sum(v**2, -1))
    u = config.limit_fraction
    lim = (
        jnp.sum(jnp.maximum(jnp.abs(v) / rob.v_limits - u, 0.0) ** 2)
        + jnp.sum(jnp.maximum(jnp.abs(a) / rob.a_limits - u, 0.0) ** 2)
        + jnp.sum(jnp.maximum(q - rob.q_limits[:, 1], 0.0) ** 2)
        + jnp.sum(jnp.maximum(rob.q_limits[:, 0] - q, 0.0) ** 2)
    )
    terms["limits"] = w.limits * lim
    S = _robot_spheres(problem, q)  # (T, S, 4)
    Sm = S[:, _moving(problem)]
    d = static_distances(problem, Sm)
    terms["static"] = w.static * jnp.sum(jnp.maximum(config.static_margin - d, 0.0) ** 2)
    ds = rob.self_distances(S)
    terms["self_collision"] = w.self_collision * jnp.sum(
        jnp.maximum(config.self_margin - ds, 0.0) ** 2
    )
    win = config.window_slice
    mix, depth = exact_pairs(problem, Sm[win], active, config.bound_iters)
    thr = jnp.log1p(-problem.delta) - config.human_log_margin
    excess = jnp.maximum(jnp.minimum(mix, 50.0) - thr, 0.0)
    scale = jnp.sum(problem.human.weights) > 0  # no person: no term
    terms["human"] = scale * w.human * (jnp.sum(excess**2) + jnp.sum(depth) / 1e-4)
    return sum(terms.values()), terms


def verify(q, problem: PlanningProblem, config: PlannerConfig, factors: CovFactors | None = None):
    """Feasibility measures of one trajectory q (T, dof), with the rigorous bound.

    Per waypoint the bound is the exact eq. 7 mixture bound over the ``active_pairs``
    pairs that screen highest, and the screened (larger) bound of the next pair for all the
    others, so it is never below the exact maximum over all pairs.

    ``factors`` are ``cov_factors`` of the window's human covariances (computed when None).

    Returns:
      dict: ``limits_ok`` (), ``clearance`` (), ``self_clearance`` (), ``bound`` (T,),
      ``max_bound`` (), ``violation`` () (0 when feasible), ``feasible`` ().
    """
    rob = problem.robot
    if factors is None:
        factors = cov_factors(problem.human.full_covs()[:, config.window_slice])
    v, a = derivatives(q, problem.times, problem.qd_start)
    ex_q = jnp.maximum(jnp.max(q - rob.q_limits[:, 1]), jnp.max(rob.q_limits[:, 0] - q))  # rad
    ex_v = jnp.max(jnp.abs(v) / rob.v_limits) - 1.0
    ex_a = jnp.max(jnp.abs(a) / rob.a_limits) - 1.0
    limits_ok = (ex_q <= 1e-5) & (ex_v <= 1e-3) & (ex_a <= 1e-3)
    S = _robot_spheres(problem, q)
    Sm = S[:, _moving(problem)]
    d = static_distances(problem, Sm)
    clearance = jnp.min(d, initial=jnp.inf)
    ds = rob.self_distances(S)
    self_clear = jnp.min(ds, initial=jnp.inf)
    win = config.window_slice
    means_w = problem.human.means[:, win]
    screen = screen_pairs(problem, Sm[win], means_w, factors).reshape(means_w.shape[1], -1)
    k = min(config.active_pairs, screen.shape[1])
    idx, active = select_pairs(problem, screen, means_w, factors, k)
    mix, _ = exact_pairs(problem, Sm[win], active, config.verify_iters)
    # every pair outside the top k is bounded by its (larger) screened value: rigorous
    chosen = jnp.zeros(screen.shape, bool).at[jnp.arange(screen.shape[0])[:, None], idx].set(True)
    rest = jnp.max(jnp.where(chosen, -jnp.inf, screen), axis=1)
    log_b = jnp.maximum(jnp.max(mix, axis=1), rest)
    b_win = jnp.exp(jnp.minimum(log_b, 0.0))
    b_win = jnp.where(jnp.sum(problem.human.weights) > 0, b_win, 0.0)
    bound = jnp.zeros(q.shape[0], b_win.dtype).at[win].set(b_win)
    max_bound = jnp.max(b_win)
    limit = 1.0 - problem.delta
    violation = (
        jnp.maximum(ex_q, 0.0)
        + jnp.maximum(ex_v, 0.0)
        + jnp.maximum(ex_a, 0.0)
        + jnp.maximum(-clearance, 0.0) * 10
        + jnp.maximum(-self_clear, 0.0) * 10
        + jnp.maximum(max_bound - limit, 0.0) / limit
    )
    feasible = limits_ok & (clearance >= 0) & (self_clear >= 0) & (max_bound <= limit)
    return dict(
        limits_ok=limits_ok,
        clearance=clearance,
        self_clearance=self_clear,
        bound=bound,
        max_bound=max_bound,
        violation=violation,
        feasible=feasible,
    )
