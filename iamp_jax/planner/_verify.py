"""The rigorous feasibility check of one trajectory (docs/design.md §5.7, 5.13, 5.14).

What ``verify`` certifies, and under which model:

- **Executed motion.** By default the robot moves between waypoints by linear
  interpolation in joint space (piecewise-constant joint velocity), the motion whose
  finite differences ``derivatives`` checks against the velocity and acceleration limits.
  With ``executed`` (an ``ExecutedMotion``: one polynomial per waypoint interval, e.g. the
  closed loop's quintic spline) that motion is checked instead, as executed: its own
  velocity and acceleration, and its whole range within every sub-interval (below).
- **Continuous time.** With ``PlannerConfig.substeps = n > 0`` every waypoint interval is
  split into n sub-intervals. Each is checked once, at its midpoint, with every robot
  sphere's radius grown by a rigorous bound on how far its centre travels within the
  sub-interval (``Robot.swept_spheres``, derived in ``robot/_sweep.py``). The grown sphere
  contains the moving sphere at every instant, so static clearance, self clearance and the
  human bound hold over the whole motion, not only at check points. ``n = 0`` checks the
  waypoints only (fast, not rigorous in between).
- **Polynomial motion** (``executed``). On each sub-interval, each joint's polynomial is
  rewritten in the Bernstein basis of that sub-interval; by the convex-hull property its
  values lie between the smallest and largest Bernstein coefficient. That gives a box
  ``|q_j(t) - m_j| <= e_j`` (m the box's centre, e its half-widths) containing the
  executed configuration at every instant of the sub-interval, and the same for the
  velocity and the acceleration (the derivative polynomials). The check point is the
  box's centre, and each sphere is grown by ``swept_spheres(m, e)``: for any q' in the
  box, the straight segment from m to q' is ``m + tau (q' - m)`` with ``|q' - m| <= e``, so
  ``||c(q') - c(m)|| <= sweep_bound(m, q' - m) <= sweep_bound(m, e)`` (the bound grows with
  every ``|dq_j|``). The grown sphere therefore contains the sphere of every configuration
  the polynomial passes through in the sub-interval, whatever path it takes inside the box.
  The check points' times, and so the human side, are the linear check's. (Exact in exact
  arithmetic; float32 round-off, about 1e-7 relative, is the linear check's too.)
- **Human model.** Each human sphere centre is Gaussian (the prediction, eqs. 8-9). Between
  waypoints its mean moves linearly and its covariance is interpolated linearly; within a
  sub-interval the centre's deviation from its mean is taken as fixed, so the human sphere
  is grown by half the mean's travel over the sub-interval and checked with the midpoint's
  covariance. No independence between spheres or pairs is assumed: the union bound holds
  for any dependence.
- **Risk.** ``risk="body"`` bounds P(any robot sphere touches any human sphere) at each
  check point by ``min(1, sum_c p(c) min(1, sum_pairs P_c(pair)))``; ``risk="pair"``
  bounds the largest single-pair eq. 7 mixture ``min(1, sum_c p(c) min(1, P_c(pair)))``.
  Status ok requires the bound <= 1 - delta at every check point of the dynamic window.
- **Per-pair bound.** ``bound="grid"`` (the default) uses min(eq. 11's volume bound, the
  anchored grid bound with ``config.grid_cells`` columns per lateral axis,
  ``kernels/_grid.py``); ``"min"`` min(eq. 11, the eigen-aligned box bound) (docs/design.md
  5.13); ``"volume"`` eq. 11 alone. The ``verify_pairs`` pairs that screen highest at a
  check point get the exact bound; every other pair enters through its screened value
  (for ``"grid"``, ``log_box_screen_pairs``, never below the box bound; for ``"min"`` and
  ``"volume"``, ``log V + log N_max - d^2 / (2 ||S||_F)``, never below eq. 11's), so the
  result is never below the exhaustive evaluation of every pair.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from ..kernels import (
    CovFactors,
    box_factors,
    cov_factors,
    log_bound_pairs,
    log_box_bound_pairs,
    log_box_screen_pairs,
    log_grid_bound_pairs,
)
from ..kernels._collision import _LOG_2PI
from ..kernels._geometry import sq_dist
from ._problem import PlannerConfig, PlanningProblem

__all__ = [
    "Q_TOL",
    "RATE_TOL",
    "ExecutedMotion",
    "Verification",
    "CheckPoints",
    "check_points",
    "verify",
    "verify_starts",
    "static_distances",
    "box_sdf",
    "derivatives",
    "pair_log_bounds",
    "pair_factors",
    "log_peak",
    "take_pairs",
]


Q_TOL = 1e-5
"""rad (m for prismatic joints): how far past its position limits (and, for an
``ExecutedMotion``, off continuity and the start) a joint may be and still pass."""
RATE_TOL = 1e-3
"""Relative tolerance of the velocity and acceleration limits: ``|v| / v_max - 1`` and
``|a| / a_max - 1`` (and, for an ``ExecutedMotion``, velocity jumps over ``v_max``) may
reach it and still pass."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ExecutedMotion:
    """The motion the robot executes between the waypoints: one polynomial per interval.

    On ``[times[i], times[i + 1]]`` (``times``: the problem's) joint j follows
    ``q_j(times[i] + s) = sum_m coeffs[i, m, j] s^m``, and after the last waypoint it
    holds. ``verify(..., executed=...)`` checks this motion instead of the waypoints'
    linear interpolation (module docstring).
    """

    coeffs: jax.Array
    """(T - 1, K + 1, dof) power-basis coefficients of a degree-K polynomial per interval,
    in the time since the interval's first waypoint, rad / s^m."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Verification:
    """What ``verify`` measured on one trajectory."""

    limits_ok: jax.Array
    """() bool: joint positions, velocities and accelerations within their limits."""
    clearance: jax.Array
    """() smallest static clearance over the whole motion, m (inf without obstacles)."""
    self_clearance: jax.Array
    """() smallest self-collision distance over the whole motion, m."""
    bound: jax.Array
    """(T,) per waypoint, the largest check-point bound of the intervals touching it
    (0 outside the dynamic window)."""
    bound_checks: jax.Array
    """(N,) the collision bound at every check point (0 outside the window)."""
    max_bound: jax.Array
    """() largest bound over the dynamic window."""
    violation: jax.Array
    """() 0 when feasible, else a positive measure of how far from it."""
    feasible: jax.Array
    """() bool."""

    @classmethod
    def zeros(cls, batch: tuple, T: int, n_checks: int, dtype) -> Verification:
        """All-zero (all-False) checks of shape ``batch`` for trajectories of T waypoints
        and ``n_checks`` check points (``PlannerConfig.n_checks``): what ``verify`` returns
        under ``vmap``, without tracing it (a placeholder for a loop's carry)."""
        f = lambda *s: jnp.zeros(batch + s, dtype)  # noqa: E731
        b = lambda: jnp.zeros(batch, bool)  # noqa: E731
        return cls(
            limits_ok=b(), clearance=f(), self_clearance=f(), bound=f(T),
            bound_checks=f(n_checks), max_bound=f(), violation=f(), feasible=b(),
        )  # fmt: skip


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CheckPoints:
    """The check points of a trajectory: robot spheres covering each sub-interval, and the
    human sphere Gaussians at the same times."""

    times: jax.Array
    """(N,) times of the check points, s."""
    spheres: jax.Array
    """(N, S, 4) robot spheres, radii grown to cover each sub-interval, m."""
    human_means: jax.Array
    """(A, N, H, 3) human sphere centre means, m."""
    human_covs: jax.Array
    """(A, N, H, 3, 3) covariances, m^2."""
    human_radii: jax.Array
    """(N, H) human sphere radii grown by half the mean's travel in the sub-interval, m."""


def derivatives(q, times, qd_start):
    """Velocities (T-1, dof) and accelerations (T, dof) of q (T, dof).

    Interior accelerations are the non-uniform second differences. At the two ends the
    motion must meet a given velocity (``qd_start`` at the start, rest at the goal):
    there the acceleration is that of the parabola through the end point with that
    velocity and through its neighbour, ``2 (v_0 - qd_start) / h_0`` and
    ``2 (0 - v_last) / h_last``, twice the plain difference. A smooth motion through the
    waypoints (the executed spline) needs at least that much; the plain difference let
    the planner call a start from rest feasible that the executed spline could not follow
    within the acceleration limits."""
    dt = jnp.diff(times)
    v = jnp.diff(q, axis=0) / dt[:, None]
    vb = jnp.concatenate([qd_start[None], v, jnp.zeros_like(v[:1])])  # (T+1, dof)
    dtb = jnp.concatenate([jnp.zeros_like(dt[:1]), dt, jnp.zeros_like(dt[:1])])
    a = jnp.diff(vb, axis=0) / (0.5 * (dtb[1:] + dtb[:-1]))[:, None]
    return v, a


def box_sdf(points, poses, half):
    """Signed distance of points (..., 3) to boxes (B, 4, 4), (B, 3) -> (..., B).

    Written per component, which XLA:CPU runs faster under vmap than an einsum."""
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
    d_sph = jnp.sqrt(sq_dist(c[..., None, :], O[:, :3]) + 1e-12) - O[:, 3] - r[..., None]
    d_box = box_sdf(c, problem.box_poses, problem.box_half) - r[..., None]
    return jnp.concatenate([d_sph, d_box], axis=-1)


def moving_index(robot) -> np.ndarray:
    """Indices of the spheres that move with some joint."""
    return np.asarray([i for i, m in enumerate(robot.sphere_moving) if m], np.int32)


def _lerp_checks(x, n: int):
    """Midpoints of n sub-intervals per interval of x (T, ...) -> (T-1) n points, and the
    half extent of each sub-interval."""
    f = (jnp.arange(n, dtype=x.dtype) + 0.5) / n
    f = f.reshape((1, n) + (1,) * (x.ndim - 1))
    d = (x[1:] - x[:-1])[:, None]  # (T-1, 1, ...)
    mid = x[:-1, None] + f * d
    half = jnp.broadcast_to(d / (2 * n), mid.shape)
    return mid.reshape((-1,) + x.shape[1:]), half.reshape((-1,) + x.shape[1:])


@functools.lru_cache(maxsize=32)
def _bernstein_matrices(K: int, n: int) -> np.ndarray:
    """(n, K + 1, K + 1) static maps from a degree-K polynomial's scaled power coefficients
    ``d_m = c_m (h / n)^m`` on ``[0, h]`` to its Bernstein coefficients on each of the n
    sub-intervals ``[k h / n, (k + 1) h / n]``: ``b[k, j] = sum_m d_m M[k, m, j]``.

    With ``s = (h / n)(k + u)``, ``u`` in [0, 1]: ``p = sum_l a_l u^l`` with
    ``a_l = sum_m d_m C(m, l) k^(m - l)``, and ``b_j = sum_{l <= j} C(j, l) / C(K, l) a_l``."""
    B = np.zeros((K + 1, K + 1))
    for j in range(K + 1):
        for l in range(j + 1):
            B[l, j] = math.comb(j, l) / math.comb(K, l)
    out = np.zeros((n, K + 1, K + 1))
    for k in range(n):
        S = np.zeros((K + 1, K + 1))
        for m in range(K + 1):
            for l in range(m + 1):
                S[m, l] = math.comb(m, l) * float(k) ** (m - l)
        out[k] = S @ B
    return out


def _poly_ranges(coeffs, times, n: int, order: int):
    """Rigorous bounds on the ``order``-th derivative of piecewise polynomials coeffs
    (T - 1, K + 1, dof) over each of the n sub-intervals of every interval of times (T,):
    ``(lo, hi)`` (T - 1, n, dof) from the Bernstein coefficients (module docstring), and
    ``(start, end)`` (T - 1, dof), the derivative at each interval's ends (its first and
    last Bernstein coefficients)."""
    c, K = coeffs, coeffs.shape[1] - 1
    for _ in range(order):
        if K == 0:
            c = jnp.zeros_like(c)
            break
        c = c[:, 1:] * jnp.arange(1, K + 1, dtype=c.dtype)[None, :, None]
        K -= 1
    step = (jnp.diff(times) / n).astype(c.dtype)  # (T - 1,) sub-interval length, s
    d = c * step[:, None, None] ** jnp.arange(K + 1, dtype=c.dtype)[None, :, None]
    M = jnp.asarray(_bernstein_matrices(K, n), c.dtype)
    b = jnp.einsum("pmd,kmj->pkjd", d, M)  # (T - 1, n, K + 1, dof)
    return jnp.min(b, axis=2), jnp.max(b, axis=2), b[:, 0, 0], b[:, -1, -1]


def _check_executed(executed: ExecutedMotion, problem: PlanningProblem, config: PlannerConfig):
    """Host-side validation of ``executed`` against the problem's static shapes."""
    T, dof = config.n_waypoints, problem.robot.dof
    shape = tuple(executed.coeffs.shape)
    if len(shape) != 3 or shape[0] != T - 1 or shape[2] != dof or shape[1] < 2:
        raise ValueError(
            f"executed.coeffs must be (T - 1, K + 1, dof) = ({T - 1}, K + 1, {dof}) with "
            f"K >= 1, got {shape}: one polynomial per waypoint interval of the problem."
        )
    if config.substeps < 1:
        raise ValueError(
            "checking an executed motion needs config.substeps >= 1 (its range is bounded "
            "per sub-interval); set PlannerConfig(substeps=4)."
        )


def check_points(
    q, problem: PlanningProblem, config: PlannerConfig, executed: ExecutedMotion | None = None
) -> CheckPoints:
    """Robot spheres and human Gaussians at the check points of q (T, dof).

    Args:
      q: (T, dof) waypoints, rad.
      problem: the planning problem (times, robot, human).
      config: ``substeps`` sets the check points.
      executed: optional motion between the waypoints (``ExecutedMotion``). Given, each
        check point's robot spheres sit at the centre of the motion's Bernstein box over
        its sub-interval and are grown to cover the whole box (module docstring); q is
        then not used. None: the linear interpolation of q.
    """
    h = problem.human
    n = config.substeps
    covs = h.full_covs()
    H = h.radii.shape[0]
    if executed is not None:
        _check_executed(executed, problem, config)
    if n == 0:
        spheres = jax.vmap(problem.robot.spheres)(q)
        T = q.shape[0]
        return CheckPoints(
            times=problem.times,
            spheres=spheres,
            human_means=h.means,
            human_covs=covs,
            human_radii=jnp.broadcast_to(h.radii, (T, H)),
        )
    if executed is None:
        q_mid, dq = _lerp_checks(q, n)
    else:
        lo, hi, _, _ = _poly_ranges(executed.coeffs, problem.times, n, 0)  # (T - 1, n, dof)
        q_mid = (0.5 * (lo + hi)).reshape(-1, lo.shape[-1])
        dq = (0.5 * (hi - lo)).reshape(-1, lo.shape[-1])
    levers = problem.robot.lever_arms()
    spheres = jax.vmap(lambda a, b: problem.robot.swept_spheres(a, b, levers))(q_mid, dq)
    t_mid, _ = _lerp_checks(problem.times, n)
    m_mid, m_half = jax.vmap(lambda m: _lerp_checks(m, n))(h.means)  # (A, N, H, 3)
    c_mid, _ = jax.vmap(lambda c: _lerp_checks(c, n))(covs)
    grow = jnp.max(jnp.sqrt(jnp.sum(m_half**2, -1) + 1e-30), axis=0)  # (N, H)
    return CheckPoints(
        times=t_mid, spheres=spheres, human_means=m_mid, human_covs=c_mid,
        human_radii=h.radii + grow,
    )  # fmt: skip


def pair_factors(covs, config: PlannerConfig):
    """``(vol, box)``: ``cov_factors`` and, unless ``config.bound == "volume"``,
    ``box_factors`` of covariances (..., 3, 3) (box is None otherwise)."""
    return cov_factors(covs), (None if config.bound == "volume" else box_factors(covs))


def pair_log_bounds(
    mu, vol: CovFactors, box, center, radius, config: PlannerConfig, iters: int, cells: int
):
    """Per-hypothesis log bound (A, ...) of pairs (``config.bound``): eq. 11's volume
    bound, or its minimum with the box bound ("min") or with the anchored grid bound of
    ``cells`` columns per lateral axis ("grid", ``kernels._grid``). mu (A, ..., 3); vol /
    box factors (A, ...); center (..., 3); radius (...,)."""
    lb = log_bound_pairs(mu, vol, center[None], radius[None], iters=iters)
    if box is None:
        return lb
    if config.bound == "grid":
        other = log_grid_bound_pairs(mu, box, center[None], radius[None], k=cells)
    else:
        other = log_box_bound_pairs(mu, box, center[None], radius[None])
    return jnp.minimum(lb, other)


def log_peak(vol: CovFactors):
    """log of the Gaussian's peak density ``N_max = (2 pi)^-1.5 det(S)^-0.5`` (...,), from
    ``cov_factors``; +inf for singular S (so every screen built on it stays an upper
    bound)."""
    log_n = -1.5 * _LOG_2PI - 0.5 * jnp.log(jnp.maximum(vol.det, 1e-30))
    return jnp.where(vol.det > 0, log_n, jnp.inf)


def take_pairs(x, hi):
    """Gather human-sphere data x (A, N, H, ...) at pair indices hi (N, k) -> (A, N, k, ...)."""
    idx = hi.reshape((1,) + hi.shape + (1,) * (x.ndim - 3))
    return jnp.take_along_axis(x, idx, axis=2)


def _screen(mu, vol: CovFactors, box, center, radius):
    """Per-hypothesis screened log bound (A, N, R, H), never below the pair's exact bound.

    With ``box`` factors (``bound="grid"``): ``log_box_screen_pairs``, the box bound with
    Mills-ratio tails, which is >= the box bound >= the grid bound. Otherwise
    (``"min"``, ``"volume"``): every point of the ball
    is at least ``d = max(0, ||mu - o|| - r)`` from mu, and
    ``(x - mu)^T S^-1 (x - mu) >= ||x - mu||^2 / w_max >= d^2 / ||S||_F``, so
    ``log V + log N_max - d^2 / (2 ||S||_F)`` is >= eq. 11's log bound (and the box
    bound is not needed for it)."""
    if box is not None:
        f = jax.tree_util.tree_map(lambda x: x[:, :, None], box)  # (A, N, 1, H)
        return log_box_screen_pairs(mu[:, :, None], f, center[None, :, :, None], radius[None])
    log_n = log_peak(vol)  # (A, N, H)
    dist = jnp.sqrt(sq_dist(mu[:, :, None], center[None, :, :, None]) + 1e-12)
    d = jnp.maximum(dist - radius[None], 0.0)  # (A, N, R, H)
    log_v = jnp.log(4.0 / 3.0 * jnp.pi) + 3.0 * jnp.log(radius)  # (N, R, H)
    return log_v[None] + log_n[:, :, None] - (0.5 / vol.fro)[:, :, None] * d**2


def human_bound(cp: CheckPoints, problem: PlanningProblem, config: PlannerConfig, moving):
    """(N,) collision bound at each check point (``config.risk``; module docstring)."""
    h = problem.human
    w = h.weights
    S = cp.spheres[:, moving]  # (N, R, 4)
    N, R = S.shape[:2]
    H = cp.human_radii.shape[1]
    vol, box = pair_factors(cp.human_covs, config)  # entries (A, N, H)
    radius = S[:, :, None, 3] + cp.human_radii[:, None, :]  # (N, R, H)
    screen_box = box if config.bound == "grid" else None
    screen = _screen(cp.human_means, vol, screen_box, S[..., :3], radius)  # (A, N, R, H)
    screen = screen.reshape(screen.shape[0], N, R * H)
    k = min(config.verify_pairs, R * H)
    screened = jnp.exp(jnp.minimum(screen, 0.0))  # (A, N, R H) each hypothesis clipped at 1
    # rank the pairs by their screened mixture (one exp per entry serves both the ranking
    # and the sum of the unchosen pairs; pairs that tie at 0 contribute nothing either way)
    idx = jax.lax.top_k(jnp.sum(w[:, None, None] * screened, axis=0), k)[1]  # (N, k)
    ri, hi = idx // H, idx % H
    gather = lambda tree: jax.tree_util.tree_map(lambda x: take_pairs(x, hi), tree)  # noqa: E731
    mu_k = gather(cp.human_means)  # (A, N, k, 3)
    vol_k, box_k = gather(vol), (None if box is None else gather(box))
    o_k = jnp.take_along_axis(S, ri[..., None], axis=1)  # (N, k, 4)
    r_k = jnp.take_along_axis(radius.reshape(N, R * H), idx, axis=1)  # (N, k)
    lb = pair_log_bounds(
        mu_k, vol_k, box_k, o_k[..., :3], r_k, config, config.verify_iters, config.grid_cells
    )
    exact = jnp.exp(jnp.minimum(lb, 0.0))  # (A, N, k), each hypothesis clipped at 1
    chosen = jnp.zeros((N, R * H), bool).at[jnp.arange(N)[:, None], idx].set(True)
    rest = jnp.where(chosen[None], 0.0, screened)  # (A, N, R H)
    wa = w[:, None, None]
    if config.risk == "body":
        per_a = jnp.minimum(jnp.sum(exact, -1) + jnp.sum(rest, -1), 1.0)  # (A, N)
        b = jnp.sum(w[:, None] * per_a, axis=0)
    else:
        b = jnp.maximum(
            jnp.max(jnp.sum(wa * exact, 0), -1, initial=0.0),
            jnp.max(jnp.sum(wa * rest, 0), -1, initial=0.0),
        )
    b = jnp.minimum(b, 1.0)
    return jnp.where(jnp.sum(w) > 0, b, 0.0)


def _executed_limits(executed: ExecutedMotion, problem: PlanningProblem, n: int):
    """``(ex_q, ex_v, ex_a)`` of an executed motion: how far its range passes the position
    limits (rad), or it jumps, or it leaves ``q_start``; ``|qd| / v_max - 1`` over its
    Bernstein bounds, or its velocity jumps (at a waypoint, at the start against
    ``qd_start``, at the end against the hold) over ``v_max``; and ``|qdd| / a_max - 1``."""
    rob, c, times = problem.robot, executed.coeffs, problem.times
    lo, hi, p0, p1 = _poly_ranges(c, times, n, 0)
    lo_v, hi_v, v0, v1 = _poly_ranges(c, times, n, 1)
    lo_a, hi_a, _, _ = _poly_ranges(c, times, n, 2)
    past = jnp.maximum(jnp.max(hi - rob.q_limits[:, 1]), jnp.max(rob.q_limits[:, 0] - lo))
    jump_q = jnp.max(jnp.abs(p1[:-1] - p0[1:]), initial=0.0)
    off_q = jnp.max(jnp.abs(p0[0] - problem.q_start))
    ex_q = jnp.maximum(past, jnp.maximum(jump_q, off_q))
    v_in = jnp.max(jnp.maximum(hi_v, -lo_v) / rob.v_limits) - 1.0
    v_from = jnp.concatenate([problem.qd_start[None], v1])  # arriving at each waypoint
    v_to = jnp.concatenate([v0, jnp.zeros_like(v0[:1])])  # leaving it (the hold at the end)
    jump_v = jnp.max(jnp.abs(v_to - v_from) / rob.v_limits)
    ex_v = jnp.maximum(v_in, jump_v)
    ex_a = jnp.max(jnp.maximum(hi_a, -lo_a) / rob.a_limits) - 1.0
    return ex_q, ex_v, ex_a


def verify(
    q, problem: PlanningProblem, config: PlannerConfig, executed: ExecutedMotion | None = None
) -> Verification:
    """Feasibility of one trajectory q (T, dof), rigorous under the module's model.

    Feasible means: joint limits hold; static and self clearance >= 0 over the whole
    executed motion (every sub-interval, ``config.substeps``); and the collision bound
    (``config.risk``, ``config.bound``) <= 1 - delta at every check point of the dynamic
    window.

    Args:
      q: (T, dof) waypoints, rad.
      problem: the planning problem.
      config: the planner config (substeps, window, risk, bound).
      executed: optional ``ExecutedMotion``, the polynomials the robot executes between
        the waypoints (``coeffs`` (T - 1, K + 1, dof); jit-able, one program per K). Given,
        the limits are those of the polynomials themselves (rigorous Bernstein bounds on
        the position range, the velocity and the acceleration in every sub-interval,
        within ``Q_TOL`` / ``RATE_TOL``), the motion must be continuous with a continuous
        velocity, start at ``q_start`` with ``qd_start`` and end at rest; the clearances
        and the human bound are checked on spheres that cover the polynomials' range in
        each sub-interval (module docstring: why they do). q is then not used. None: the
        linear interpolation of q, as before.

    Raises:
      ValueError: ``executed`` of another shape than (T - 1, K + 1, dof), or with
        ``config.substeps = 0``.
    """
    rob = problem.robot
    if executed is None:
        v, a = derivatives(q, problem.times, problem.qd_start)
        ex_q = jnp.maximum(jnp.max(q - rob.q_limits[:, 1]), jnp.max(rob.q_limits[:, 0] - q))
        ex_v = jnp.max(jnp.abs(v) / rob.v_limits) - 1.0
        ex_a = jnp.max(jnp.abs(a) / rob.a_limits) - 1.0
    else:
        _check_executed(executed, problem, config)
        ex_q, ex_v, ex_a = _executed_limits(executed, problem, config.substeps)
    limits_ok = (ex_q <= Q_TOL) & (ex_v <= RATE_TOL) & (ex_a <= RATE_TOL)
    cp = check_points(q, problem, config, executed)
    moving = moving_index(rob)
    clearance = jnp.min(static_distances(problem, cp.spheres[:, moving]), initial=jnp.inf)
    self_clear = jnp.min(rob.self_distances(cp.spheres), initial=jnp.inf)
    win = config.check_window()
    b_win = human_bound(_window(cp, win), problem, config, moving)
    b_all = jnp.zeros(config.n_checks, b_win.dtype).at[win].set(b_win)
    max_bound = jnp.max(b_win, initial=0.0)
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
    return Verification(
        limits_ok=limits_ok,
        clearance=clearance,
        self_clearance=self_clear,
        bound=_per_waypoint(b_all, config),
        bound_checks=b_all,
        max_bound=max_bound,
        violation=violation,
        feasible=feasible,
    )


def verify_starts(trajs, costs, problem: PlanningProblem, config: PlannerConfig) -> Verification:
    """``verify`` of K trajectories (K, T, dof) with costs (K,): the plan's final check.

    With ``bound="grid"``, ``grid_cells > 1`` and ``0 < refine_starts < K``, in two passes:
    every start is verified with one column per pair (``grid_cells=1``: the box bound,
    with the same screen and the same exact pairs), then the ``refine_starts`` cheapest
    starts (by cost) that pass the limits and clearances are verified with the full grid
    bound, whose checks replace their first ones. Both passes are rigorous upper bounds
    (the grid bound is never above the box bound), so a start's feasibility is decided by
    a valid bound either way; only the cheapest starts get the tight one, which is what
    ``plan`` returns when one of them is feasible. Otherwise, every start gets ``config``'s
    bound. Returns the K checks (``Verification`` with a leading axis K)."""
    K = trajs.shape[0]
    m = config.refine_starts
    full = lambda q, c: verify(q, problem, c)  # noqa: E731
    if config.bound != "grid" or config.grid_cells == 1 or m == 0 or m >= K:
        return jax.vmap(lambda q: full(q, config))(trajs)
    cheap = jax.vmap(lambda q: full(q, replace(config, grid_cells=1)))(trajs)
    others_ok = cheap.limits_ok & (cheap.clearance >= 0) & (cheap.self_clearance >= 0)
    score = jnp.where(others_ok & jnp.isfinite(costs), costs, jnp.inf)
    idx = jax.lax.top_k(-score, m)[1]  # (m,) the cheapest starts that can be feasible
    tight = jax.vmap(lambda q: full(q, config))(trajs[idx])
    hit = jnp.arange(K)[:, None] == idx[None, :]  # (K, m)
    src, refined = jnp.argmax(hit, axis=1), jnp.any(hit, axis=1)  # a gather, not a scatter

    def merge(c, t):
        r = refined.reshape((K,) + (1,) * (c.ndim - 1))
        return jnp.where(r, t[src], c)

    return jax.tree_util.tree_map(merge, cheap, tight)


def _window(cp: CheckPoints, win) -> CheckPoints:
    return CheckPoints(
        times=cp.times[win], spheres=cp.spheres[win], human_means=cp.human_means[:, win],
        human_covs=cp.human_covs[:, win], human_radii=cp.human_radii[win],
    )  # fmt: skip


def _per_waypoint(b, config: PlannerConfig):
    """(T,) from check-point bounds (N,): each waypoint takes the largest bound of the
    sub-intervals that touch it."""
    n = config.substeps
    if not n:
        return b
    per_int = jnp.max(b.reshape(-1, n), axis=1)  # (T-1,)
    z = jnp.zeros(1, b.dtype)
    return jnp.maximum(jnp.concatenate([per_int, z]), jnp.concatenate([z, per_int]))
