"""The anchored grid bound on Gaussian-vs-ball collision: tight where plans live.

A sphere centre ``c ~ N(mu, S)`` hits a fixed ball (centre ``o``, radius ``r``) when
``||c - o|| <= r``. In the eigen-frame of ``S`` (``box_factors``: ``S = U diag(s^2) U^T``) the
coordinates ``y = U^T (c - o)`` are independent, ``y_i ~ N(m_i, s_i^2)`` with
``m = U^T (mu - o)``, and the ball is still the ball ``||y|| <= r``.

**Cover.** Pick one axis ``c`` (the chord axis) and the two others ``a, b`` (the lateral
axes). Cut ``[-r, r]`` along ``a`` at edges ``-r = e_0 <= ... <= e_k = r`` and along ``b`` at
``f_0 <= ... <= f_k`` the same way. In the column ``[e_i, e_i+1] x [f_j, f_j+1]`` every ball
point has ``y_c^2 <= r^2 - d_ij^2``, with ``d_ij^2`` the smallest ``y_a^2 + y_b^2`` over the
column's cross-section (0 on an axis that the cell straddles, else the nearer edge squared,
summed over a and b). So the ``k^2`` boxes
``[e_i, e_i+1] x [f_j, f_j+1] x [-h_ij, h_ij]``, ``h_ij = sqrt(max(r^2 - d_ij^2, 0))``, cover the
ball; they are disjoint up to boundaries, and each has the probability of a product of
three independent normal intervals. Hence

    P <= sum_ij P_a([e_i, e_i+1]) P_b([f_j, f_j+1]) P_c([-h_ij, h_ij]).

This holds for **every** choice of axes and of sorted edges that start at ``-r`` and end at
``r``; the choice below only makes it tight. With ``k = 1`` the one box is the cube of the
box bound (``_box.py``), and every column lies in that cube, so the grid bound never
exceeds the box bound. Taking each column's chord at its farthest point instead
(``d_ij^2`` the largest ``y_a^2 + y_b^2``, the boxes inside the ball) gives a rigorous
**lower** bound: the tests and the benchmarks bracket the truth with it.

**Anchoring.** Where the ball is far out in the tail of the Gaussian, its probability
sits in a small cap around ``y*``, the ball's point of largest density: ``y* = m`` when
``||m|| <= r``, else ``y*_i = m_i / (1 + lam s_i^2)`` with ``lam > 0`` such that
``||y*|| = r`` (the stationarity condition of ``min (y - m)^T diag(s^-2) (y - m)`` on the
sphere; the same point as eq. 11's ``x_max``). Around it, the density restricted to the
ball falls off along axis i like a Gaussian of standard deviation
``t_i = s_i / sqrt(1 + lam s_i^2)`` (the Lagrangian's curvature ``1 / s_i^2 + lam``). So:
- the chord axis ``c`` is the axis most aligned with the ball's normal at ``y*``
  (largest ``|y*_i|``; for a mean inside the ball, the axis of smallest ``s_i``), and the
  probability along it is integrated exactly, column by column;
- the lateral edges are the quantiles of ``N(y*_i, t_i^2)`` truncated to ``[-r, r]``, so
  every column holds a similar share of the cap's mass.
How close it comes to the truth, against the box bound and eq. 11, is measured in
docs/grid-bound.md.

**Numerics and gradients.** The intervals are ``_box``'s log-domain intervals (both ends
reflected into the lower tail), summed with a log-sum-exp. ``lam`` comes from a few
Newton steps on ``1 / ||y*(lam)|| - 1 / r`` (exact in one step for isotropic ``S``); its
accuracy does not matter for rigour, only for tightness. The edges, the axis choice and
the chords are held constant under differentiation (``stop_gradient``): for fixed edges
the sum is an upper bound at every mean, so the gradient is that of a valid bound which
touches this one at the current point. Gradients flow to ``mu`` and ``center``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.special import logsumexp, ndtr, ndtri

from ._box import BoxFactors, _broadcast_pairs, _inputs, _log_interval, _project, box_factors

__all__ = [
    "GRID_CELLS",
    "log_grid_bound_pairs",
    "sphere_grid_bound",
    "sphere_grid_lower_bound",
]

GRID_CELLS = 8
"""Default columns per lateral axis (k; k^2 columns per pair)."""
_LAM_ITERS = 6


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a positive Python int (columns per axis, static), got {k!r}.")
    return int(k)


def _lagrange(m, s, r, iters: int = _LAM_ITERS):
    """``lam >= 0`` with ``||m / (1 + lam s^2)|| = r`` (0 when ``||m|| <= r``); m, s 3-tuples."""
    nm = jnp.sqrt(sum(x * x for x in m))
    s2 = [x * x for x in s]
    tiny = jnp.finfo(nm.dtype).tiny
    # isotropic start: 1 / ||y|| = (1 + lam s^2) / ||m||, with the largest variance
    top = jnp.maximum(jnp.maximum(s2[0], s2[1]), s2[2])
    lam = jnp.maximum(nm / r - 1.0, 0.0) / jnp.maximum(top, tiny)
    for _ in range(iters):
        g = [1.0 / (1.0 + lam * v) for v in s2]
        y2 = sum((mi * gi) ** 2 for mi, gi in zip(m, g))
        ny = jnp.sqrt(jnp.maximum(y2, tiny))
        h = 1.0 / ny - 1.0 / r
        dh = sum((mi * mi) * v * gi**3 for mi, v, gi in zip(m, s2, g)) / ny**3
        lam = jnp.maximum(lam - h / jnp.maximum(dh, tiny), 0.0)
    return jnp.where(nm > r, lam, 0.0)


def _axes(y, s, lam) -> tuple:
    """The eigen-axis indices (...,) of (a, b, c) from the anchor ``y*`` (3-tuple):
    ``c`` the chord axis, ``a, b`` the lateral ones (module docstring)."""
    score = [jnp.where(lam > 0, jnp.abs(yi), -si) for yi, si in zip(y, s)]
    c = jnp.argmax(jnp.stack(score, -1), axis=-1)
    return ((c + 1) % 3, (c + 2) % 3, c)


def _pick(t, o):
    """Entry ``o`` (...,) of the 3-tuple t of (...,) arrays."""
    return jnp.take_along_axis(jnp.stack(t, -1), o[..., None], -1)[..., 0]


def _edges(y, s, lam, r, k: int):
    """(..., k + 1) sorted lateral edges from ``-r`` to ``r``: quantiles of the cap's
    local Gaussian ``N(y, t^2)``, ``t = s / sqrt(1 + lam s^2)``, truncated to ``[-r, r]``."""
    dt = r.dtype
    t = s / jnp.sqrt(1.0 + lam * s * s)
    t = jnp.maximum(t, 1e-6 * r + jnp.finfo(dt).tiny)
    lo, hi = ndtr((-r - y) / t), ndtr((r - y) / t)
    q = lo[..., None] + (hi - lo)[..., None] * jnp.linspace(0.0, 1.0, k + 1, dtype=dt)
    e = y[..., None] + t[..., None] * ndtri(jnp.clip(q, 0.0, 1.0))
    uniform = r[..., None] * jnp.linspace(-1.0, 1.0, k + 1, dtype=dt)
    e = jnp.where(jnp.isfinite(e), e, uniform)
    e = jnp.where((hi - lo)[..., None] > 1e-6, e, uniform)
    e = jnp.clip(e, -r[..., None], r[..., None])
    e = lax.cummax(e, axis=e.ndim - 1)  # sorted
    return e.at[..., 0].set(-r).at[..., -1].set(r)


def _near2(e):
    """(..., k) smallest squared coordinate over each cell [e_i, e_i+1]."""
    lo, hi = e[..., :-1], e[..., 1:]
    return jnp.where((lo <= 0) & (hi >= 0), 0.0, jnp.minimum(lo * lo, hi * hi))


def _far2(e):
    """(..., k) largest squared coordinate over each cell."""
    return jnp.maximum(e[..., :-1] ** 2, e[..., 1:] ** 2)


class _Layout(NamedTuple):
    """Where the columns go (held constant under differentiation): the eigen-axis index
    of each of (a, b, c) (...,), and the lateral edges (..., k + 1) along a and b."""

    order: tuple
    ea: jax.Array
    eb: jax.Array


def _layout(m, s, r, k: int) -> _Layout:
    """The anchored layout for offsets m and standard deviations s (3-tuples of (...,))."""
    sg = lax.stop_gradient
    m = tuple(sg(x) for x in m)
    lam = _lagrange(m, s, r)
    y = [mi / (1.0 + lam * si * si) for mi, si in zip(m, s)]
    order = _axes(y, s, lam)
    ya, yb = (_pick(y, o) for o in order[:2])
    sa, sb = (_pick(s, o) for o in order[:2])
    return _Layout(order, sg(_edges(ya, sa, lam, r, k)), sg(_edges(yb, sb, lam, r, k)))


def _columns(m, s, r, lay: _Layout, lower: bool = False):
    """Log of the summed column probabilities (...,) for a fixed layout (module
    docstring); ``lower``: the inner columns."""
    (ma, mb, mc), (sa, sb, sc) = ([_pick(t, o) for o in lay.order] for t in (m, s))
    ea, eb = lay.ea, lay.eb
    la = _log_interval(ea[..., :-1], ea[..., 1:], ma[..., None], sa[..., None])  # (..., k)
    lb = _log_interval(eb[..., :-1], eb[..., 1:], mb[..., None], sb[..., None])
    sq = _far2 if lower else _near2
    h2 = r[..., None, None] ** 2 - (sq(ea)[..., :, None] + sq(eb)[..., None, :])  # (..., k, k)
    h = lax.stop_gradient(jnp.sqrt(jnp.maximum(h2, 0.0)))
    lc = _log_interval(-h, h, mc[..., None, None], sc[..., None, None])
    lc = jnp.where(h2 > 0, lc, -jnp.inf)  # columns outside the ball hold none of it
    return logsumexp(la[..., :, None] + lb[..., None, :] + lc, axis=(-2, -1))


def _broadcast(mu, f: BoxFactors, center, radius):
    """Eigen-frame offsets m, standard deviations s (3-tuples) and r, of one shape."""
    m = _project(mu, f, center)
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in (*m, *f.s, radius)))
    b = lambda x: jnp.broadcast_to(x, shape)  # noqa: E731
    return tuple(map(b, m)), tuple(map(b, f.s)), b(radius)


def _log_grid(mu, f: BoxFactors, center, radius, k: int, lower: bool = False):
    """Unclipped log grid bound (...,) for broadcast mu, center (..., 3), f and radius (...,).

    ``lower``: the inner columns (a rigorous lower bound) instead of the cover."""
    m, s, r = _broadcast(mu, f, center, radius)
    return _columns(m, s, r, _layout(m, s, r, k), lower)


def log_grid_bound_pairs(mu, factors: BoxFactors, center, radius, *, k: int = GRID_CELLS):
    """Unclipped log of the anchored grid bound for broadcast batches of pairs.

    The planner's kernel, with the conventions of ``log_box_bound_pairs``: factors are
    ``box_factors`` computed once, gradients flow to ``mu`` and ``center`` only.

    Args:
      mu: (..., 3) means, m.
      factors: ``box_factors`` of (...,) covariances.
      center: (..., 3) sphere centres, m.
      radius: (...,) summed radii, m (> 0).
      k: columns per lateral axis (static; k^2 columns).

    Returns:
      (...,) log bound, never below ``log P(||c - center|| <= radius)`` (up to rounding).
    """
    return _log_grid(*_broadcast_pairs(mu, factors, center, radius), _check_k(k))


def sphere_grid_bound(mu, cov, center, radius, *, k: int = GRID_CELLS):
    """Anchored grid bound on ``P(||c - center|| <= radius)``, ``c ~ N(mu, cov)``.

    ``k^2`` eigen-aligned columns cover the ball, placed where its probability sits
    (module docstring); never above the box bound, never below the true probability (up
    to rounding).

    Args:
      mu: (3,) mean of the uncertain sphere centre, m.
      cov: (3, 3) covariance or (3,) diagonal variances, m^2.
      center: (3,) centre of the fixed sphere, m.
      radius: () sum of the two sphere radii, m (>= 0).
      k: columns per lateral axis (static, >= 1; 1 is the box bound).

    Returns:
      () bound in [0, 1].

    Example:
      >>> from iamp_jax import kernels
      >>> args = ([0.4, 0, 0], [0.01, 0.01, 0.02], [0, 0, 0], 0.15)
      >>> float(kernels.sphere_grid_bound(*args)) < float(kernels.sphere_box_bound(*args))
      True
    """
    k = _check_k(k)
    mu, cov, center, radius = _inputs(mu, cov, center, radius)
    return jnp.exp(jnp.minimum(_log_grid(mu, box_factors(cov), center, radius, k), 0.0))


def sphere_grid_lower_bound(mu, cov, center, radius, *, k: int = 32):
    """A rigorous lower bound on ``P(||c - center|| <= radius)``: the inner columns.

    The columns of ``sphere_grid_bound`` cut to their smallest chord lie inside the ball
    (module docstring), so their summed probability never exceeds the truth. With the
    upper bound it brackets the truth (used by the tests and ``bench/bench_bound.py``).

    Args: as ``sphere_grid_bound`` (k default 32).

    Returns:
      () lower bound in [0, 1].
    """
    k = _check_k(k)
    mu, cov, center, radius = _inputs(mu, cov, center, radius)
    lb = _log_grid(mu, box_factors(cov), center, radius, k, lower=True)
    return jnp.exp(jnp.minimum(lb, 0.0))
