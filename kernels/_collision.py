"""Upper bound on the probability that a Gaussian-centred sphere hits another sphere.

Paper eqs. 10-11 and Lemma 1, with the decisions of docs/design.md §5.1-5.2. A human sphere
centre ``c ~ N(mu, S)`` collides with a robot sphere at ``o`` when ``||c - o|| <= r`` with
``r = r_robot + r_human``. Then

    P(collision) = int_{||x - o|| <= r} N(x; mu, S) dx <= 4/3 pi r^3 N(x_max; mu, S),

where ``x_max`` maximises the density over the ball (the volume uses r^3: eq. 11's square is
a typo). If ``||mu - o|| <= r`` then ``x_max = mu``. Otherwise ``x_max = o + v(lambda*)``,

    v(lambda) = (I + lambda S)^-1 (mu - o),        ||v(lambda*)|| = r,

the Tikhonov path of the paper (``(S^-1 + lambda I)^-1 (S^-1 mu + lambda o)``, rewritten).

Closed-form 3x3 algebra, no LAPACK (docs/design.md §8). For a 3x3 matrix,
``adj(I + lambda S) = I + lambda (tr(S) I - S) + lambda^2 adj(S)`` and
``det(I + lambda S) = 1 + lambda tr S + lambda^2 tr adj S + lambda^3 det S``, so ``v`` is a
vector quadratic over a scalar cubic in lambda. The secular equation
``psi(lambda) = 1/||v(lambda)|| - 1/r = 0`` is concave and increasing in lambda (More &
Sorensen 1983), so Newton's method started at a lambda below the root increases
monotonically to it and never overshoots. Every iterate therefore lies on the path between
``mu`` and ``x_max``, where the density is at least the true maximum: an unconverged
iterate still gives a valid (slightly larger) upper bound. The start
``lambda_0 = (||mu - o|| / r - 1) / ||S||_F`` is below the root because
``||v(lambda)|| >= ||mu - o|| / (1 + lambda w_max)`` and ``w_max <= ||S||_F``.

The Mahalanobis term needs no inverse: ``S^-1 (x - mu) = -lambda v``, so
``(x - mu)^T S^-1 (x - mu) = lambda v . (m - v)`` with ``m = mu - o``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from ._validate import as_float

__all__ = [
    "CovFactors",
    "cov_factors",
    "sphere_x_max",
    "sphere_collision_bound",
    "mixture_collision_bound",
    "collision_bound_matrix",
    "max_collision_bound",
    "isotropic_shortcut_bound",
    "log_bound_pairs",
    "NEWTON_ITERS",
    "METHODS",
    "check_method",
]

NEWTON_ITERS = 8
"""Default Newton iterations on the secular equation (float32 converges in <= 6)."""

_LOG_2PI = 1.8378770664093453


class CovFactors(NamedTuple):
    """Robot-independent quantities of 3x3 covariances, as separate component arrays.

    Components are stored struct-of-arrays (one array per matrix entry) so that batched
    evaluation is a plain elementwise kernel with no length-3 trailing axes.
    """

    s: tuple
    """6 arrays (...,): S00, S01, S02, S11, S12, S22 of the covariance, m^2."""
    adj: tuple
    """6 arrays (...,): the same entries of adj(S)."""
    tr: jax.Array
    """(...,) trace of S."""
    tr_adj: jax.Array
    """(...,) trace of adj(S) (sum of principal 2x2 minors)."""
    det: jax.Array
    """(...,) determinant of S."""
    fro: jax.Array
    """(...,) Frobenius norm of S (>= its largest eigenvalue)."""


def _entries(cov):
    """(..., 3) diagonal variances or (..., 3, 3) covariance -> 6 entry arrays."""
    cov = jnp.asarray(cov)
    if cov.shape[-2:] == (3, 3):
        c = cov
        return (c[..., 0, 0], c[..., 0, 1], c[..., 0, 2], c[..., 1, 1], c[..., 1, 2], c[..., 2, 2])
    if cov.shape[-1:] == (3,):
        z = jnp.zeros_like(cov[..., 0])
        return (cov[..., 0], z, z, cov[..., 1], z, cov[..., 2])
    raise ValueError(
        f"cov must have shape (..., 3, 3) (full) or (..., 3) (diagonal variances), got {cov.shape}."
    )


def cov_factors(cov) -> CovFactors:
    """Closed-form adjugate, trace, determinant and norm of 3x3 covariances.

    Args:
      cov: (..., 3, 3) full or (..., 3) diagonal covariances, m^2.
    """
    s00, s01, s02, s11, s12, s22 = s = _entries(cov)
    a00 = s11 * s22 - s12 * s12
    a11 = s00 * s22 - s02 * s02
    a22 = s00 * s11 - s01 * s01
    a01 = s02 * s12 - s01 * s22
    a02 = s01 * s12 - s02 * s11
    a12 = s01 * s02 - s00 * s12
    det = s00 * a00 + s01 * a01 + s02 * a02
    fro = jnp.sqrt(s00 * s00 + s11 * s11 + s22 * s22 + 2.0 * (s01 * s01 + s02 * s02 + s12 * s12))
    return CovFactors(s, (a00, a01, a02, a11, a12, a22), s00 + s11 + s22, a00 + a11 + a22, det, fro)


def _sym_matvec(e, x):
    """Symmetric 3x3 (6 entries) times a 3-tuple."""
    e00, e01, e02, e11, e12, e22 = e
    x0, x1, x2 = x
    return (
        e00 * x0 + e01 * x1 + e02 * x2,
        e01 * x0 + e11 * x1 + e12 * x2,
        e02 * x0 + e12 * x1 + e22 * x2,
    )


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _tikhonov(m, f: CovFactors, radius, iters: int):
    """Solve for ``lambda*``; return ``(v, lambda)`` for offsets m (3-tuple) outside the ball."""
    Sm = _sym_matvec(f.s, m)
    a1 = tuple(f.tr * mi - si for mi, si in zip(m, Sm))
    a2 = _sym_matvec(f.adj, m)
    norm_m = jnp.sqrt(_dot3(m, m))
    inv_r = 1.0 / radius
    tiny = jnp.finfo(norm_m.dtype).tiny
    lam0 = jnp.maximum(norm_m * inv_r - 1.0, 0.0) / jnp.maximum(f.fro, tiny)

    def body(_, lam):
        b = tuple(mi + lam * (u + lam * w) for mi, u, w in zip(m, a1, a2))
        db = tuple(u + 2.0 * lam * w for u, w in zip(a1, a2))
        p = 1.0 + lam * (f.tr + lam * (f.tr_adj + lam * f.det))
        dp = f.tr + lam * (2.0 * f.tr_adj + 3.0 * lam * f.det)
        nb2 = _dot3(b, b)
        inv_nb = lax.rsqrt(nb2)
        psi = p * inv_nb - inv_r
        dpsi = inv_nb * (dp - p * _dot3(b, db) / nb2)
        return jnp.maximum(lam - psi / dpsi, 0.0)

    lam = lax.fori_loop(0, iters, body, lam0, unroll=True)
    p = 1.0 + lam * (f.tr + lam * (f.tr_adj + lam * f.det))
    v = tuple((mi + lam * (u + lam * w)) / p for mi, u, w in zip(m, a1, a2))
    return v, lam


def _solve(mu, f: CovFactors, center, radius, iters: int):
    """``(inside, v, lambda, maha)`` for mu, center (..., 3): the Tikhonov solution
    ``v = x_max - center`` (3-tuple), its multiplier and the Mahalanobis distance."""
    m = tuple(mu[..., i] - center[..., i] for i in range(3))
    inside = _dot3(m, m) <= radius * radius
    # Double-where: feed the outside solver a harmless offset where mu is inside the ball,
    # so neither value nor gradient sees 0/0.
    m_out = (
        jnp.where(inside, 2.0 * radius, m[0]),
        jnp.where(inside, 0.0, m[1]),
        jnp.where(inside, 0.0, m[2]),
    )
    v, lam = _tikhonov(m_out, f, radius, iters)
    maha = jnp.where(inside, 0.0, lam * _dot3(v, tuple(a - b for a, b in zip(m_out, v))))
    return inside, v, lam, jnp.maximum(maha, 0.0)


def _x_max_and_maha(mu, f: CovFactors, center, radius, iters: int):
    """x_max (..., 3) and its Mahalanobis distance (...,) to mu; mu, center (..., 3)."""
    inside, v, _, maha = _solve(mu, f, center, radius, iters)
    x = jnp.where(inside[..., None], mu, center + jnp.stack(v, axis=-1))
    return x, maha


def _log_bound(maha, f: CovFactors, radius):
    """log of 4/3 pi r^3 N(x_max) from the Mahalanobis term; +inf for singular S."""
    ok = f.det > 0
    logdet = jnp.log(jnp.where(ok, f.det, 1.0))
    log_vol = jnp.log(4.0 / 3.0 * jnp.pi) + 3.0 * jnp.log(radius)
    val = log_vol - 1.5 * _LOG_2PI - 0.5 * logdet - 0.5 * maha
    return jnp.where(ok, val, jnp.inf)


def _prepare(mu, cov, center, radius):
    """As ``_prepare_raw``, with the covariance replaced by its ``cov_factors``."""
    mu, cov, center, radius = _prepare_raw(mu, cov, center, radius)
    return mu, cov_factors(cov), center, radius


def _log_bound_env_fwd(iters, center, mu, f, radius):
    inside, v, lam, maha = _solve(mu, f, center, radius, iters)
    g = jnp.where(inside[..., None], 0.0, lam[..., None] * jnp.stack(v, axis=-1))
    return _log_bound(maha, f, radius), g


def log_bound_pairs(mu, factors: CovFactors, center, radius, *, iters: int = NEWTON_ITERS):
    """Unclipped ``log(4/3 pi r^3 N(x_max; mu, S))`` for broadcast batches of pairs.

    The planner's kernel: covariance factors are computed once (``cov_factors``), the
    log is well scaled over many orders of magnitude, and the gradient is analytic. By the
    envelope theorem, ``d/d center = lambda* v`` and ``d/d mu = -lambda* v`` with
    ``v = x_max - center`` (0 when mu lies in the ball), so the backward pass costs no
    Newton iterations. Gradients flow to ``center`` and ``mu`` only; ``factors`` and
    ``radius`` are treated as constants.

    Args:
      mu: (..., 3) means, m.
      factors: ``cov_factors`` of (...,) covariances.
      center: (..., 3) sphere centres, m.
      radius: (...,) summed radii, m.
      iters: Newton iterations (static); fewer iterations give a larger, still valid bound.

    Returns:
      (...,) log bound (+inf for singular covariances; may exceed 0, i.e. bound 1).
    """
    shape = jnp.broadcast_shapes(mu.shape[:-1], center.shape[:-1], jnp.shape(radius))
    for leaf in jax.tree_util.tree_leaves(factors):
        shape = jnp.broadcast_shapes(shape, leaf.shape)
    mu = jnp.broadcast_to(mu, (*shape, 3))
    center = jnp.broadcast_to(center, (*shape, 3))
    radius = jnp.broadcast_to(radius, shape)
    f = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(lax.stop_gradient(x), shape), factors)
    return _log_bound_fn(iters, center, mu, f, lax.stop_gradient(radius))


def _log_bound_fn(iters, center, mu, f, radius):
    def primal(iters, center, mu):
        return _log_bound_env_fwd(iters, center, mu, f, radius)[0]

    fn = jax.custom_vjp(primal, nondiff_argnums=(0,))

    def fwd(iters, center, mu):
        return _log_bound_env_fwd(iters, center, mu, f, radius)

    def bwd(iters, g, ct):
        d = ct[..., None] * g
        return d, -d

    fn.defvjp(fwd, bwd)
    return fn(iters, center, mu)


def sphere_x_max(mu, cov, center, radius, *, iters: int = NEWTON_ITERS):
    """Maximiser of the Gaussian density ``N(x; mu, cov)`` over ``||x - center|| <= radius``.

    Args:
      mu: (3,) mean, m.
      cov: (3, 3) covariance or (3,) diagonal variances, m^2 (positive definite).
      center: (3,) ball centre, m.
      radius: () ball radius, m (> 0).
      iters: Newton iterations on the secular equation (static).

    Returns:
      (3,) x_max: ``mu`` when it lies in the ball, else a point on the sphere.
    """
    mu, f, center, radius = _prepare(mu, cov, center, radius)
    return _x_max_and_maha(mu, f, center, radius, iters)[0]


def sphere_collision_bound(mu, cov, center, radius, *, iters: int = NEWTON_ITERS):
    """Upper bound ``min(1, 4/3 pi r^3 N(x_max; mu, cov))`` on the collision probability.

    Eq. 11 with the r^3 volume; never below ``P(||c - center|| <= radius)`` for
    ``c ~ N(mu, cov)``. Singular covariances give the trivial bound 1.

    Args:
      mu: (3,) mean of the uncertain sphere centre, m.
      cov: (3, 3) covariance or (3,) diagonal variances, m^2.
      center: (3,) centre of the fixed sphere, m.
      radius: () sum of the two sphere radii, m.
      iters: Newton iterations (static).

    Returns:
      () bound in [0, 1].

    Example:
      >>> from iamp_jax import kernels
      >>> b = kernels.sphere_collision_bound([0.5, 0, 0], [0.01, 0.01, 0.02], [0, 0, 0], 0.2)
      >>> 0.0 < float(b) < 1.0
      True
    """
    mu, f, center, radius = _prepare(mu, cov, center, radius)
    _, maha = _x_max_and_maha(mu, f, center, radius, iters)
    return jnp.exp(jnp.minimum(_log_bound(maha, f, radius), 0.0))


METHODS = ("volume", "box", "min", "grid")
"""Pair bounds accepted by ``method=``: eq. 11's volume bound, the eigen-aligned box bound
(docs/design.md §5.13, ``_box.py``), their minimum (the default), and the minimum of eq. 11 and
the anchored grid bound (``_grid.py``, ``GRID_CELLS`` columns per lateral axis)."""


def check_method(method) -> str:
    """Raise a ValueError naming the choices unless ``method`` is one of ``METHODS``."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(
            f"method must be one of 'volume' (eq. 11), 'box' (eigen-aligned box bound), "
            f"'min' (the smaller of the two, the default) or 'grid' (eq. 11 and the "
            f"anchored grid bound); got {method!r}."
        )
    return method


def _log_method_bound(mu, cov, center, radius, method: str, iters: int):
    """Unclipped log pair bound of ``method`` for broadcastable mu, center (..., 3)."""
    from ._box import _log_method  # imported here: _box builds on this module

    return _log_method(mu, cov, center, radius, method, iters)


def mixture_collision_bound(
    weights, mus, covs, center, radius, *, iters: int = NEWTON_ITERS, method: str = "min"
):
    """Bound for a mixture of action hypotheses: ``min(1, sum_a w_a bound_a)`` (eq. 7).

    Each hypothesis' bound is clipped at 1 before weighting.

    Args:
      weights: (A,) action probabilities p(c | F, p) (nonnegative, summing to <= 1).
      mus: (A, 3) means per hypothesis, m.
      covs: (A, 3, 3) or (A, 3) covariances per hypothesis, m^2.
      center: (3,) fixed sphere centre, m.
      radius: () sum of radii, m.
      iters: Newton iterations (static).
      method: pair bound: "volume" (eq. 11), "box" (docs/design.md §5.13), "min" (the smaller
        of the two rigorous bounds; default) or "grid" (eq. 11 and the anchored grid bound).

    Returns:
      () bound in [0, 1].
    """
    check_method(method)
    weights = jnp.asarray(weights)
    if method == "volume":
        per = jax.vmap(lambda m_, c_: sphere_collision_bound(m_, c_, center, radius, iters=iters))(
            mus, covs
        )
    else:
        mus, covs, center, radius = _prepare_raw(mus, covs, center, radius)
        lb = _log_method_bound(mus, covs, center, radius, method, iters)
        per = jnp.exp(jnp.minimum(lb, 0.0))
    return jnp.minimum(jnp.sum(weights.astype(per.dtype) * per), 1.0)


def _prepare_raw(mu, cov, center, radius):
    """Validated float arrays of one dtype; mu and center must end in a 3-vector."""
    mu, cov = as_float(mu, "mu"), as_float(cov, "cov")
    center, radius = as_float(center, "center"), as_float(radius, "radius")
    dtype = jnp.result_type(mu, center, radius)
    mu, center, radius, cov = (a.astype(dtype) for a in (mu, center, radius, cov))
    if mu.shape[-1:] != (3,) or center.shape[-1:] != (3,):
        raise ValueError(
            f"mu and center must end in a 3-vector, got {mu.shape} and {center.shape}."
        )
    return mu, cov, center, radius


def _pair_bounds(robot_spheres, means, covs, radii, method: str, iters: int):
    """(R, A, H) pair bounds of ``method``, each clipped at 1, at one time."""
    robot_spheres = jnp.asarray(robot_spheres)
    means = jnp.asarray(means, robot_spheres.dtype)
    covs = jnp.asarray(covs, robot_spheres.dtype)
    center = robot_spheres[:, None, None, :3]  # (R, 1, 1, 3)
    radius = robot_spheres[:, None, None, 3] + jnp.asarray(radii, means.dtype)  # (R, 1, H)
    R, (A, H) = robot_spheres.shape[0], means.shape[:2]
    mu = jnp.broadcast_to(means, (R, A, H, 3))
    rb = jnp.broadcast_to(radius, (R, A, H))
    cb = jnp.broadcast_to(center, mu.shape)
    if method == "volume":
        f = cov_factors(covs)  # entries (A, H)
        fb = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (R, A, H)), f)
        _, maha = _x_max_and_maha(mu, fb, cb, rb, iters)
        lb = _log_bound(maha, fb, rb)
    else:
        lb = _log_method_bound(mu, covs, cb, rb, method, iters)
    return jnp.exp(jnp.minimum(lb, 0.0))  # (R, A, H)


def collision_bound_matrix(
    robot_spheres,
    weights,
    means,
    covs,
    radii,
    *,
    iters: int = NEWTON_ITERS,
    method: str = "min",
):
    """Mixture bounds for every robot sphere x human sphere pair at one time.

    Args:
      robot_spheres: (R, 4) robot sphere centres (m) and radii (m).
      weights: (A,) action probabilities.
      means: (A, H, 3) human sphere centre means per action, m.
      covs: (A, H, 3, 3) or (A, H, 3) covariances, m^2.
      radii: (H,) human sphere radii, m.
      iters: Newton iterations (static).
      method: "volume" (eq. 11), "box" (docs/design.md §5.13), "min" (default) or "grid".

    Returns:
      (R, H) bounds in [0, 1].
    """
    check_method(method)
    per = _pair_bounds(robot_spheres, means, covs, radii, method, iters)  # (R, A, H)
    w = jnp.asarray(weights, per.dtype)
    return jnp.minimum(jnp.einsum("a,rah->rh", w, per), 1.0)


def max_collision_bound(
    robot_spheres,
    weights,
    means,
    covs,
    radii,
    *,
    iters: int = NEWTON_ITERS,
    method: str = "min",
):
    """Worst pair per waypoint: ``max_{j,k,l} sum_c p(c) P_c`` (eq. 7 reformulated).

    Args:
      robot_spheres: (T, R, 4) robot spheres at T waypoints.
      weights: (A,) action probabilities.
      means: (A, T, H, 3) human sphere centre means, m.
      covs: (A, T, H, 3, 3) or (A, T, H, 3) covariances, m^2.
      radii: (H,) human sphere radii, m.
      iters: Newton iterations (static).
      method: "volume" (eq. 11), "box" (docs/design.md §5.13), "min" (default) or "grid".

    Returns:
      ``(bound, argmax)``: bound (T,) in [0, 1]; argmax (T, 2) int, the (robot sphere,
      human sphere) indices attaining it.
    """
    check_method(method)
    robot_spheres = jnp.asarray(robot_spheres)
    if robot_spheres.ndim != 3 or robot_spheres.shape[-1] != 4:
        raise ValueError(f"robot_spheres must have shape (T, R, 4), got {robot_spheres.shape}.")
    means = jnp.asarray(means)
    covs = jnp.asarray(covs)
    T = robot_spheres.shape[0]
    if means.ndim != 4 or means.shape[1] != T or means.shape[-1] != 3:
        raise ValueError(f"means must have shape (A, {T}, H, 3), got {means.shape}.")
    per_t = jax.vmap(
        lambda rs, mu, cv: collision_bound_matrix(
            rs, weights, mu, cv, radii, iters=iters, method=method
        ),
        in_axes=(0, 1, 1),
    )(robot_spheres, means, covs)  # (T, R, H)
    flat = per_t.reshape(T, -1)
    idx = jnp.argmax(flat, axis=1)
    H = per_t.shape[2]
    return flat[jnp.arange(T), idx], jnp.stack([idx // H, idx % H], axis=1)


def isotropic_shortcut_bound(mu, cov, center, radius):
    """The authors' released shortcut ``x = o + r (mu - o)/||mu - o||`` in eq. 11.

    Kept only for comparison: for anisotropic covariances it is NOT an upper bound on the
    collision probability (see the tests and README).

    Args: as ``sphere_collision_bound``.

    Returns:
      () the shortcut's value ``min(1, 4/3 pi r^3 N(x_shortcut))``.
    """
    mu, f, center, radius = _prepare(mu, cov, center, radius)
    m = tuple(mu[..., i] - center[..., i] for i in range(3))
    nm = jnp.sqrt(_dot3(m, m))
    inside = nm <= radius
    scale = jnp.where(inside, 0.0, radius / jnp.where(inside, 1.0, nm) - 1.0)
    d = tuple(scale * mi for mi in m)  # x - mu with x = o + r m / |m|
    # Mahalanobis via the adjugate: S^-1 = adj(S) / det(S).
    maha = _dot3(d, _sym_matvec(f.adj, d)) / jnp.where(f.det > 0, f.det, 1.0)
    return jnp.exp(jnp.minimum(_log_bound(maha, f, radius), 0.0))
