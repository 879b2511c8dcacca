"""Eigen-aligned box and staircase bounds on Gaussian-vs-ball collision (docs/design.md §5.13).

A sphere centre ``c ~ N(mu, S)`` hits a fixed ball (centre ``o``, radius ``r``) when
``||c - o|| <= r``. Three rigorous upper bounds on ``P = P(||c - o|| <= r)`` live here,
beside eq. 11's volume bound of ``_collision.py``:

**Box bound.** Let ``S = U diag(s^2) U^T`` with ``U`` orthonormal (columns ``u_i``). For every
``y``, ``|u_i . y| <= ||y||``, so the ball lies in the cube
``C = {x : |u_i . (x - o)| <= r, i = 0, 1, 2}`` of side ``2r`` and ``P <= P(c in C)``. The
coordinates ``y_i = u_i . (c - o)`` are jointly Gaussian with mean ``m = U^T (mu - o)`` and
covariance ``U^T S U = diag(s^2)``: independent. Hence

    P <= prod_i [Phi((r - m_i) / s_i) - Phi((-r - m_i) / s_i)].

Any orthonormal eigenbasis works: where eigenvalues repeat, every basis of the eigenspace
diagonalises ``S``, so the arbitrary choice the eigensolver makes there keeps the bound
rigorous. A zero ``s_i`` makes ``y_i = m_i`` deterministic (factor 1 if ``|m_i| <= r``, else 0).

**Staircase bound.** Cover the ball by ``k^2`` boxes in the same eigen-frame, axes ``(a, b, c)``
(defined below): ``k`` equal slabs ``[x_j, x_j+1]`` of ``[-r, r]`` along ``a``. Within slab ``j``
every ball point has ``y_b^2 + y_c^2 <= r^2 - y_a^2 <= rho_j^2``, ``rho_j^2 = r^2 - min_slab y_a^2``
(the widest cross-section of the slab), so ``k`` equal slabs of ``[-rho_j, rho_j]`` along ``b``
cover it; within cell ``(j, l)``, ``|y_c| <= h_jl = sqrt(rho_j^2 - min_cell y_b^2)`` (the widest
chord over the cell). The cells are disjoint up to boundaries, so the sum of their
probabilities (each a product of three normal intervals, as above) is the probability of a
set containing the ball. With ``k = 1`` the one cell is the cube: the box bound.

Axis choice: ``a`` is the eigen-axis of largest standard deviation, ``b`` the middle one and
``c`` (never discretised: each cell takes its exact widest chord) the smallest. Slicing
across the long axes refines the cover where the mass is spread along the ball's surface.
On 150 close encounters (r 8-20 cm, sigma 2-15 cm) all six orders gave medians within 2% of
each other, and this one the smallest p90 (2.7x the truth at k = 4, 1.8x at k = 8, against
3.0x and 2.2x for the reverse order).

**Min bound.** Both the volume bound and the box bound are upper bounds, so their minimum is
one. The box bound wins near the ball (median about 2x the truth against 6-10x); the volume
bound wins far away along the box's diagonals, where the cube's corners reach out.

**Numerics.** Intervals are evaluated in the log domain with both ends reflected into the
lower tail: ``log(Phi(b) - Phi(a)) = log Phi(b) + log(1 - exp(log Phi(a) - log Phi(b)))``
after mapping ``(a, b) -> (-b, -a)`` when ``a + b > 0``, with ``log_ndtr`` and a two-branch
``log(1 - exp(d))``. Nothing underflows until the log itself leaves the float range. The
eigen-solve (``_eigh3``) is backward stable: its ``U diag(s^2) U^T`` equals ``S`` up to a few
ulps of ``||S||``, so the bounds are rigorous up to floating-point rounding; eigenvalues of
full covariances below ``16 eps lambda_max`` (pure rounding noise) are raised to that floor.
Gradients flow to ``mu`` and ``center`` (the analytic derivative of each interval, finite
everywhere, ``mu == center`` included); the factors are constants.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.special import log_ndtr, logsumexp

from ._collision import (
    _LOG_2PI,
    NEWTON_ITERS,
    _entries,
    _log_bound,
    _pair_bounds,
    _prepare_raw,
    _x_max_and_maha,
    check_method,
    cov_factors,
)
from ._eigh3 import eigh3
from ._validate import as_float, is_concrete

__all__ = [
    "BoxFactors",
    "box_factors",
    "log_box_bound_pairs",
    "log_box_screen_pairs",
    "sphere_box_bound",
    "sphere_staircase_bound",
    "sphere_min_bound",
    "body_collision_bound",
]

_LN2 = 0.6931471805599453
_CLIP = 1e15  # standardised interval ends beyond this are clipped (their tails are e^-5e29)


class BoxFactors(NamedTuple):
    """Eigen-frames of 3x3 covariances, struct-of-arrays (one array per entry)."""

    u: tuple
    """9 arrays (...,): row-major entries of ``U``; column ``j`` is the eigenvector of ``s[j]``."""
    s: tuple
    """3 arrays (...,): standard deviations along the columns of ``U``, m (ascending for full
    covariances; in the given order for diagonal ones)."""


def box_factors(cov) -> BoxFactors:
    """Eigen-frames of covariances for the box bound (closed form, no LAPACK).

    Full covariances go through the closed-form 3x3 eigensolver; diagonal ones take
    ``U = I`` exactly, with no eigen-solve. Gradients do not flow to ``cov``.

    Args:
      cov: (..., 3, 3) full covariances or (..., 3) diagonal variances, m^2 (positive
        semi-definite).

    Returns:
      ``BoxFactors`` with (...,) components.

    Raises:
      ValueError: for other shapes, NaN/inf, or negative diagonal variances.
    """
    cov = lax.stop_gradient(as_float(cov, "cov"))
    e = _entries(cov)  # raises for bad shapes
    if cov.shape[-2:] == (3, 3):
        w, u = eigh3(e)
        floor = 16.0 * jnp.finfo(w[2].dtype).eps * jnp.maximum(w[2], 0.0)
        s = tuple(jnp.sqrt(jnp.maximum(x, floor)) for x in w)
        return BoxFactors(u, s)
    if is_concrete(cov) and np.any(np.asarray(cov) < 0):
        raise ValueError(
            "diagonal variances must be >= 0 (they are squared standard deviations, m^2); "
            f"got a minimum of {float(np.min(np.asarray(cov)))}."
        )
    one, zero = jnp.ones_like(cov[..., 0]), jnp.zeros_like(cov[..., 0])
    u = (one, zero, zero, zero, one, zero, zero, zero, one)
    return BoxFactors(u, tuple(jnp.sqrt(jnp.maximum(cov[..., i], 0.0)) for i in range(3)))


def _log1mexp(d):
    """``log(1 - exp(d))`` for ``d < 0``, accurate at both ends (gradient-safe)."""
    near = d > -_LN2
    a = jnp.log(-jnp.expm1(jnp.where(near, d, -1.0)))
    b = jnp.log1p(-jnp.exp(jnp.where(near, -1.0, d)))
    return jnp.where(near, a, b)


@jax.custom_jvp
def _log_ndtr_diff(a, b):
    """``log(Phi(b) - Phi(a))`` for standardised ``a <= b``, computed in the shared tail.

    Its derivatives are analytic, ``d/db = phi(b) / (Phi(b) - Phi(a)) = exp(log phi(b) - f)``
    and ``d/da = -exp(log phi(a) - f)`` with ``f`` the value, so the backward pass costs two
    exps instead of the autodiff of two ``log_ndtr`` (all of whose branches XLA evaluates).
    """
    flip = a + b > 0
    lo, hi = jnp.where(flip, -b, a), jnp.where(flip, -a, b)
    lhi = log_ndtr(hi)
    d = jnp.minimum(log_ndtr(lo) - lhi, -jnp.finfo(lhi.dtype).tiny)  # rounding up: still a bound
    return lhi + _log1mexp(d)


@_log_ndtr_diff.defjvp
def _log_ndtr_diff_jvp(primals, tangents):
    a, b = primals
    da, db = tangents
    f = _log_ndtr_diff(a, b)
    ga = jnp.exp(-0.5 * (a * a + _LOG_2PI) - f)  # phi(a) / (Phi(b) - Phi(a))
    gb = jnp.exp(-0.5 * (b * b + _LOG_2PI) - f)
    return f, gb * db - ga * da


def _log_interval(lo, hi, m, s):
    """``log P(lo <= y <= hi)`` for ``y ~ N(m, s^2)``; ``s = 0`` means ``y = m`` exactly."""
    pos = s > 0
    inv = 1.0 / jnp.where(pos, s, 1.0)
    a = jnp.clip((lo - m) * inv, -_CLIP, _CLIP)
    b = jnp.clip((hi - m) * inv, -_CLIP, _CLIP)
    hit = (lo <= m) & (m <= hi)
    return jnp.where(pos, _log_ndtr_diff(a, b), jnp.where(hit, 0.0, -jnp.inf))


def _project(mu, f: BoxFactors, center):
    """``m = U^T (mu - center)`` as a 3-tuple of (...,) arrays."""
    d = tuple(mu[..., i] - center[..., i] for i in range(3))
    u = f.u
    return tuple(u[j] * d[0] + u[3 + j] * d[1] + u[6 + j] * d[2] for j in range(3))


def _log_box(mu, f: BoxFactors, center, radius):
    """Unclipped log box bound for broadcastable mu, center (..., 3), f and radius (...,)."""
    m = _project(mu, f, center)
    return sum(_log_interval(-radius, radius, mi, si) for mi, si in zip(m, f.s))


def log_box_bound_pairs(mu, factors: BoxFactors, center, radius):
    """Unclipped log of the eigen-aligned box bound for broadcast batches of pairs.

    ``log prod_i [Phi((r - m_i)/s_i) - Phi((-r - m_i)/s_i)]``, ``m = U^T (mu - center)``
    (docs/design.md §5.13), stable for tiny probabilities. The planner's kernel, with the
    conventions of ``log_bound_pairs``: factors are computed once (``box_factors``), and
    gradients flow to ``mu`` and ``center`` only (``factors`` and ``radius`` are constants).
    The gradient is finite everywhere, ``mu == center`` included.

    Args:
      mu: (..., 3) means, m.
      factors: ``box_factors`` of (...,) covariances.
      center: (..., 3) sphere centres, m.
      radius: (...,) summed radii, m.

    Returns:
      (...,) log bound (<= 0; -inf where a zero-variance coordinate misses the cube).
    """
    return _log_box(*_broadcast_pairs(mu, factors, center, radius))


def _broadcast_pairs(mu, factors, center, radius):
    """The pair kernels' inputs broadcast to one batch shape: ``(mu, factors, center,
    radius)``, with gradients stopped at the factors and the radius. Raises for means or
    centres that do not end in a 3-vector."""
    mu, center = jnp.asarray(mu), jnp.asarray(center)
    if mu.shape[-1:] != (3,) or center.shape[-1:] != (3,):
        raise ValueError(
            f"mu and center must end in a 3-vector, got {mu.shape} and {center.shape}."
        )
    shape = jnp.broadcast_shapes(mu.shape[:-1], center.shape[:-1], jnp.shape(radius))
    for leaf in jax.tree_util.tree_leaves(factors):
        shape = jnp.broadcast_shapes(shape, jnp.shape(leaf))
    mu = jnp.broadcast_to(mu, (*shape, 3))
    center = jnp.broadcast_to(center, (*shape, 3))
    radius = jnp.broadcast_to(lax.stop_gradient(jnp.asarray(radius, mu.dtype)), shape)
    f = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(lax.stop_gradient(x), shape), factors)
    return mu, f, center, radius


def log_box_screen_pairs(mu, factors: BoxFactors, center, radius):
    """A cheap upper bound (...,) on the log box bound: no error function, for screening
    many pairs at once.

    Per eigen-axis, with ``z = max(0, |m_i| - r) / s_i`` the standardised distance from the
    mean to the nearer end of the cube's side, the interval's probability is at most the
    density at that end times the side, ``phi(z) 2 r / s_i``, and, for z > 0, the tail beyond
    it, ``Phi(-z) <= phi(z) / z`` (the Mills ratio bound); and at most 1. The product over
    the three axes bounds the box bound, hence ``P``. Same broadcasting as
    ``log_box_bound_pairs``; no gradient is meant to flow (a screen).
    """
    m = _project(mu, factors, center)
    tiny = jnp.finfo(jnp.result_type(radius)).tiny
    out = 0.0
    for mi, si in zip(m, factors.s):
        gap = jnp.maximum(jnp.abs(mi) - radius, 0.0)
        pos = si > 0
        sd = jnp.where(pos, si, 1.0)
        z = gap / sd
        width = jnp.log(jnp.maximum(2.0 * radius / sd, tiny))
        mills = -jnp.log(jnp.maximum(z, tiny))
        log_i = -0.5 * (z * z + _LOG_2PI) + jnp.where(z > 0, jnp.minimum(width, mills), width)
        log_i = jnp.minimum(log_i, 0.0)
        out = out + jnp.where(pos, log_i, jnp.where(gap > 0, -jnp.inf, 0.0))
    return out


def _inputs(mu, cov, center, radius):
    """Validated float arrays of one dtype (radius checked >= 0 when concrete)."""
    mu, cov, center, radius = _prepare_raw(mu, cov, center, radius)
    if is_concrete(radius) and np.any(np.asarray(radius) < 0):
        raise ValueError(
            "radius must be >= 0 (the sum of the two sphere radii, m); got "
            f"{float(np.min(np.asarray(radius)))}."
        )
    return mu, cov, center, radius


def sphere_box_bound(mu, cov, center, radius):
    """Eigen-aligned box bound on ``P(||c - center|| <= radius)``, ``c ~ N(mu, cov)``.

    docs/design.md §5.13: the ball lies in the cube of side ``2 radius`` aligned with the
    covariance's eigenvectors, where the coordinates are independent. Never below the true
    probability (up to rounding); singular covariances are handled exactly.

    Args:
      mu: (3,) mean of the uncertain sphere centre, m.
      cov: (3, 3) covariance or (3,) diagonal variances, m^2.
      center: (3,) centre of the fixed sphere, m.
      radius: () sum of the two sphere radii, m (>= 0).

    Returns:
      () bound in [0, 1].

    Example:
      >>> from iamp_jax import kernels
      >>> b = kernels.sphere_box_bound([0.3, 0, 0], [0.01, 0.01, 0.02], [0, 0, 0], 0.2)
      >>> 0.0 < float(b) < float(kernels.sphere_collision_bound([0.3, 0, 0],
      ...     [0.01, 0.01, 0.02], [0, 0, 0], 0.2))
      True
    """
    mu, cov, center, radius = _inputs(mu, cov, center, radius)
    return jnp.exp(jnp.minimum(_log_box(mu, box_factors(cov), center, radius), 0.0))


def _sort_desc(m, s):
    """Sort (m_i, s_i) pairs by s descending with a 3-element network."""
    pairs = list(zip(m, s))

    def cswap(i, j):
        (mi, si), (mj, sj) = pairs[i], pairs[j]
        sw = si < sj
        pairs[i] = (jnp.where(sw, mj, mi), jnp.where(sw, sj, si))
        pairs[j] = (jnp.where(sw, mi, mj), jnp.where(sw, si, sj))

    cswap(0, 1)
    cswap(1, 2)
    cswap(0, 1)
    return pairs


def _staircase_geometry(k: int):
    """Static cell geometry as fractions of r: x edges (k+1,), y edges (k, k+1), h (k, k)."""
    t = np.linspace(-1.0, 1.0, k + 1)
    lo, hi = t[:-1], t[1:]
    tmin2 = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo * lo, hi * hi))  # (k,)
    rho = np.sqrt(1.0 - tmin2)  # widest disc radius per slab / r
    y = rho[:, None] * t[None, :]  # (k, k+1)
    h = rho[:, None] * np.sqrt(1.0 - tmin2[None, :])  # widest chord per cell / r
    return t, y, h


def _log_staircase(mu, f: BoxFactors, center, radius, k: int):
    (ma, sa), (mb, sb), (mc, sc) = _sort_desc(_project(mu, f, center), f.s)
    t, y, h = _staircase_geometry(k)
    dt = radius.dtype
    r = radius[..., None]
    ex = r * jnp.asarray(t, dt)  # (..., k+1)
    lx = _log_interval(ex[..., :-1], ex[..., 1:], ma[..., None], sa[..., None])  # (..., k)
    r2 = radius[..., None, None]
    ey = r2 * jnp.asarray(y, dt)  # (..., k, k+1)
    ly = _log_interval(ey[..., :-1], ey[..., 1:], mb[..., None, None], sb[..., None, None])
    hz = r2 * jnp.asarray(h, dt)
    lz = _log_interval(-hz, hz, mc[..., None, None], sc[..., None, None])  # (..., k, k)
    return logsumexp(lx[..., :, None] + ly + lz, axis=(-2, -1))


def sphere_staircase_bound(mu, cov, center, radius, *, k: int = 4):
    """Staircase bound: ``k^2`` eigen-aligned boxes covering the ball, summed.

    Tighter than ``sphere_box_bound`` (equal to it for ``k = 1``) at about ``k^2`` times its
    cost; meant for the few pairs where tightness matters. Slabs run along the eigen-axis of
    largest standard deviation, then the middle one; the smallest is covered by each cell's
    widest chord (see the module docstring for why the union contains the ball).

    Args:
      mu: (3,) mean, m.
      cov: (3, 3) covariance or (3,) diagonal variances, m^2.
      center: (3,) centre of the fixed sphere, m.
      radius: () sum of radii, m (>= 0).
      k: slabs per axis (static, >= 1).

    Returns:
      () bound in [0, 1].
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a positive Python int (slabs per axis, static), got {k!r}.")
    mu, cov, center, radius = _inputs(mu, cov, center, radius)
    lb = _log_staircase(mu, box_factors(cov), center, radius, int(k))
    return jnp.exp(jnp.minimum(lb, 0.0))


def sphere_min_bound(mu, cov, center, radius, *, iters: int = NEWTON_ITERS):
    """``min(volume bound of eq. 11, box bound)``: the tighter of the two rigorous bounds.

    Args:
      mu: (3,) mean, m.
      cov: (3, 3) covariance or (3,) diagonal variances, m^2.
      center: (3,) centre of the fixed sphere, m.
      radius: () sum of radii, m (>= 0).
      iters: Newton iterations of the volume bound (static).

    Returns:
      () bound in [0, 1].
    """
    mu, cov, center, radius = _inputs(mu, cov, center, radius)
    return jnp.exp(jnp.minimum(_log_method(mu, cov, center, radius, "min", iters), 0.0))


def _log_method(mu, cov, center, radius, method: str, iters: int):
    """Unclipped log bound of ``method`` for broadcastable arrays (validated method)."""
    logs = []
    if method in ("volume", "min", "grid"):
        f = cov_factors(cov)
        _, maha = _x_max_and_maha(mu, f, center, radius, iters)
        logs.append(_log_bound(maha, f, radius))
    if method in ("box", "min"):
        logs.append(_log_box(mu, box_factors(cov), center, radius))
    if method == "grid":
        from ._grid import GRID_CELLS, _log_grid  # _grid builds on this module

        logs.append(_log_grid(mu, box_factors(cov), center, radius, GRID_CELLS))
    return logs[0] if len(logs) == 1 else jnp.minimum(logs[0], logs[1])


def body_collision_bound(
    robot_spheres, weights, means, covs, radii, *, method: str = "min", iters: int = NEWTON_ITERS
):
    """Union bound on P(any robot sphere touches any human sphere) at one time.

    docs/design.md §5.7.

    ``min(1, sum_a w_a min(1, sum_{r,h} b_{a,r,h}))`` where ``b_{a,r,h}`` is the pair bound
    (of ``method``, clipped at 1) of robot sphere ``r`` and human sphere ``h`` under action
    hypothesis ``a``: by the union bound, ``P_a(any pair) <= sum_{r,h} P_a(pair)``, and the
    mixture probability is ``sum_a w_a P_a``.

    With a leading time axis (robot_spheres (T, R, 4), means (A, T, H, 3), covs
    (A, T, H, 3[, 3])) the bound is computed per time and returned as (T,); this equals
    ``jax.vmap(body_collision_bound, in_axes=(0, None, 1, 1, None))``.

    Args:
      robot_spheres: (R, 4) robot sphere centres (m) and radii (m), or (T, R, 4).
      weights: (A,) action probabilities (nonnegative, summing to <= 1).
      means: (A, H, 3) human sphere centre means per action, m, or (A, T, H, 3).
      covs: (A, H, 3, 3) or (A, H, 3) covariances, m^2 (or with T after A).
      radii: (H,) human sphere radii, m.
      method: "volume" (eq. 11), "box" (docs/design.md §5.13), "min" (the smaller; default) or
        "grid" (the smaller of eq. 11 and the anchored grid bound, ``_grid.py``).
      iters: Newton iterations of the volume bound (static).

    Returns:
      () bound in [0, 1], or (T,) with a time axis.
    """
    check_method(method)
    robot_spheres = as_float(robot_spheres, "robot_spheres")
    means = as_float(means, "means").astype(robot_spheres.dtype)
    covs = as_float(covs, "covs").astype(robot_spheres.dtype)
    weights = as_float(weights, "weights").astype(robot_spheres.dtype)
    timed = robot_spheres.ndim == 3
    if robot_spheres.ndim not in (2, 3) or robot_spheres.shape[-1] != 4:
        raise ValueError(
            f"robot_spheres must have shape (R, 4) or (T, R, 4) (centre xyz and radius), "
            f"got {robot_spheres.shape}."
        )
    want = means.ndim == (4 if timed else 3) and means.shape[-1] == 3
    if timed:
        want = want and means.shape[1] == robot_spheres.shape[0]
    if not want:
        t = f"{robot_spheres.shape[0]}, " if timed else ""
        raise ValueError(
            f"means must have shape (A, {t}H, 3) to match robot_spheres {robot_spheres.shape}, "
            f"got {means.shape}."
        )
    if weights.shape != means.shape[:1]:
        raise ValueError(f"weights must have shape ({means.shape[0]},), got {weights.shape}.")
    if jnp.shape(radii) != means.shape[-2:-1]:
        raise ValueError(
            f"radii must have shape ({means.shape[-2]},) (one per human sphere), "
            f"got {jnp.shape(radii)}."
        )

    def one(rs, mu, cv):
        per = _pair_bounds(rs, mu, cv, radii, method, iters)  # (R, A, H), each <= 1
        per_a = jnp.minimum(jnp.sum(per, axis=(0, 2)), 1.0)
        return jnp.minimum(jnp.sum(weights * per_a), 1.0)

    if timed:
        return jax.vmap(one, in_axes=(0, 1, 1))(robot_spheres, means, covs)
    return one(robot_spheres, means, covs)
