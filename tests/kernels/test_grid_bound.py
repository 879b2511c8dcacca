"""The anchored grid bound (``kernels/_grid.py``): never below the truth, bracketed by its
own rigorous lower bound, tight in the tail, gradients, and the cheap box screen."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

from iamp_jax import kernels
from iamp_jax.kernels._box import _log_box
from iamp_jax.kernels._grid import _broadcast, _columns, _layout, _log_grid

N_CASES = 10_000


def _rotations(rng, n):
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]


def _cases(n, seed=0):
    """n random pairs across the regimes: sd 1 mm - 30 cm per axis (needles: ratios up to
    300), means from inside the ball to 60 cm beyond it, summed radii 2-30 cm; every 7th
    case near-singular (one sd 1e-5 of the largest), every 11th on the surface."""
    rng = np.random.default_rng(seed)
    sig = 10.0 ** rng.uniform(-3.0, -0.5, (n, 3))
    sig[::7, 0] = 1e-5 * sig[::7].max(axis=1)
    Q = _rotations(rng, n)
    cov = Q @ (sig[:, :, None] ** 2 * np.transpose(Q, (0, 2, 1)))
    r = rng.uniform(0.02, 0.3, n)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    dist = r + rng.uniform(-1.0, 0.6, n) * np.where(rng.uniform(size=n) < 0.3, r, 1.0)
    dist[::11] = r[::11]
    mu = u * np.maximum(dist, 0.0)[:, None]
    return mu, cov, np.zeros_like(mu), r


@jax.jit
def _upper(mu, cov, c, r):
    return _log_grid(mu, kernels.box_factors(cov), c, r, 8)


@jax.jit
def _lower(mu, cov, c, r):
    return _log_grid(mu, kernels.box_factors(cov), c, r, 32, lower=True)


@jax.jit
def _box_and_screen(mu, cov, c, r):
    f = kernels.box_factors(cov)
    return _log_box(mu, f, c, r), kernels.log_box_screen_pairs(mu, f, c, r)


def _lower64(mu, cov, c, r):
    with jax.enable_x64(True):
        return np.asarray(_lower(mu, cov, c, r), np.float64)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_never_below_its_rigorous_lower_bound(dtype):
    """10^4 pairs: the upper bound (k = 8, in float32 and float64) never falls below the
    inner-column lower bound (k = 32, float64), which never exceeds the truth."""
    args = _cases(N_CASES)
    lo = _lower64(*args)
    with jax.enable_x64(dtype == np.float64):
        up = np.asarray(_upper(*(a.astype(dtype) for a in args)), np.float64)
    assert np.all(np.isfinite(up) | (up == -np.inf))
    assert np.all(up <= 1e-6)
    tol = 1e-9 if dtype == np.float64 else 2e-3
    live = lo > -600
    assert np.all(up[live] >= lo[live] - tol * np.maximum(1.0, np.abs(lo[live])))
    # the bracket is narrow: the check above is not vacuous
    near = live & (lo > np.log(1e-8))
    assert near.sum() > 2000
    assert np.median(up[near] - lo[near]) < np.log(3.0)


def test_bracket_contains_monte_carlo():
    rng = np.random.default_rng(3)
    mu, cov, c, r = (a[:60] for a in _cases(60, seed=3))
    lo, up = np.exp(_lower64(mu, cov, c, r)), np.exp(np.asarray(_upper(mu, cov, c, r)))
    n = 200_000
    for i in range(60):
        w, U = np.linalg.eigh(cov[i])
        z = rng.standard_normal((n, 3)) * np.sqrt(np.maximum(w, 0)) @ U.T + mu[i] - c[i]
        p = np.mean(np.einsum("ij,ij->i", z, z) <= r[i] ** 2)
        se = np.sqrt(max(p * (1 - p), 1 / n) / n)
        assert lo[i] <= p + 4 * se and up[i] >= p - 4 * se, (i, lo[i], p, up[i])


def _iso_log_probability(d, sigma, r):
    """Exact log P(||c|| <= r), c ~ N(d e1, sigma^2 I) (noncentral chi, 3 dof), 80 digits."""
    mpmath.mp.dps = 80
    R, D = mpmath.mpf(r) / sigma, mpmath.mpf(d) / sigma
    P = mpmath.ncdf(R - D) - mpmath.ncdf(-R - D) - (mpmath.npdf(R - D) - mpmath.npdf(R + D)) / D
    return float(mpmath.log(P))


def test_isotropic_exact_is_bracketed_far_into_the_tail():
    sigma, r = 0.05, 0.1
    dists = np.array([0.12, 0.2, 0.3, 0.5, 0.8])
    exact = np.array([_iso_log_probability(d, sigma, r) for d in dists])
    mu = np.stack([dists, 0 * dists, 0 * dists], 1)
    cov = np.broadcast_to(np.eye(3) * sigma**2, (5, 3, 3))
    c, rr = np.zeros_like(mu), np.full(5, r)
    lo = _lower64(mu, cov, c, rr)
    with jax.enable_x64(True):
        up = np.asarray(_upper(mu, cov, c, rr))
    assert np.all(lo <= exact + 1e-9 * np.abs(exact))
    assert np.all(up >= exact - 1e-9 * np.abs(exact))
    assert np.all(up[:4] - exact[:4] < np.log(2.5))  # within 2.5x of the truth to 1e-16
    assert np.all(up - exact < np.log(4.0))  # and 4x at 1e-45


def test_never_above_the_box_bound_and_k1_is_the_box():
    mu, cov, c, r = (jnp.asarray(a, jnp.float32) for a in _cases(2000, seed=5))
    f = kernels.box_factors(cov)
    box = np.asarray(_log_box(mu, f, c, r))
    for k in (1, 4, 8):
        g = np.asarray(jax.jit(lambda *a, k=k: _log_grid(*a, k))(mu, f, c, r))
        assert np.all(g <= box + 1e-5 * np.maximum(1.0, np.abs(box))), k
        if k == 1:
            np.testing.assert_allclose(g, box, rtol=1e-5, atol=1e-5)


def _planner_regime(n, seed):
    """Pairs like the planner's binding ones: sd 1-10 cm per axis, rotated, the ball
    (summed radii 8-25 cm) 5-40 cm beyond the mean."""
    rng = np.random.default_rng(seed)
    sig = rng.uniform(0.01, 0.10, (n, 3))
    Q = _rotations(rng, n)
    cov = Q @ (sig[:, :, None] ** 2 * np.transpose(Q, (0, 2, 1)))
    r = rng.uniform(0.08, 0.25, n)
    u = rng.normal(size=(n, 3))
    mu = u / np.linalg.norm(u, axis=1, keepdims=True) * (r + rng.uniform(0.05, 0.4, n))[:, None]
    return mu, cov, np.zeros_like(mu), r


def test_tight_in_the_tail():
    """Far pairs of the planner's regime (probability 1e-8 - 1e-3): the k = 8 bound is a
    median under 2.5x (p90 under 5x) its lower bound, where the box bound is over 10x (the
    looseness issue 9/12 measured). (Needles with sd ratios of 100 or more are looser: see
    the benchmarks page.)"""
    args = _planner_regime(4000, seed=7)
    lo = _lower64(*args)
    up = np.asarray(_upper(*(a.astype(np.float32) for a in args)), np.float64)
    box, _ = (np.asarray(x, np.float64) for x in _box_and_screen(*args))
    tail = (lo > np.log(1e-8)) & (lo < np.log(1e-3))
    assert tail.sum() > 300
    assert np.median(up[tail] - lo[tail]) < np.log(2.5)
    assert np.percentile(up[tail] - lo[tail], 90) < np.log(5.0)
    assert np.median(box[tail] - lo[tail]) > np.log(10.0)


def test_box_screen_never_below_the_box_bound():
    args = _cases(N_CASES, seed=9)
    box, screen = (np.asarray(x) for x in _box_and_screen(*args))
    ok = np.isfinite(box)
    assert np.all(screen[ok] >= box[ok] - 1e-4 * np.maximum(1.0, np.abs(box[ok])))
    assert np.all(screen[~ok] == -np.inf)


def test_singular_diagonal_is_exact_on_the_flat_axis():
    # zero variance along z: the centre's z is 0.05, inside the ball's z-range
    b = kernels.sphere_grid_bound([0.05, 0.0, 0.05], [0.02**2, 0.02**2, 0.0], [0, 0, 0], 0.1)
    lo = kernels.sphere_grid_lower_bound([0.05, 0.0, 0.05], [0.02**2, 0.02**2, 0.0], [0, 0, 0], 0.1)
    assert 0.0 < float(lo) <= float(b) <= 1.0
    miss = kernels.sphere_grid_bound([0.0, 0.0, 0.2], [0.02**2, 0.02**2, 0.0], [0, 0, 0], 0.1)
    assert float(miss) == 0.0


def test_gradient_matches_finite_differences_with_the_layout_held(x64):
    """The gradient is that of the column sum with the layout (axes, edges) held at the
    current point: a valid bound at every mean that touches the bound here."""
    rng = np.random.default_rng(11)
    mu, cov, c, r = _planner_regime(12, seed=11)
    grad = jax.jit(jax.grad(lambda m, f, cc, rr: kernels.log_grid_bound_pairs(m, f, cc, rr)))
    for i in range(12):
        f = kernels.box_factors(cov[i])
        m0 = mu[i] + rng.normal(size=3) * 0.01
        lay = _layout(*_broadcast(m0, f, c[i], r[i]), 8)

        def held(m, lay=lay, f=f, i=i):
            return float(_columns(*_broadcast(m, f, c[i], r[i]), lay))

        eps = 1e-6
        fd = [(held(m0 + e) - held(m0 - e)) / (2 * eps) for e in np.eye(3) * eps]
        np.testing.assert_allclose(np.asarray(grad(m0, f, c[i], r[i])), fd, rtol=1e-5, atol=1e-6)


def test_bad_k_and_inputs():
    for k in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="k must be a positive"):
            kernels.sphere_grid_bound([0.3, 0, 0], [0.01] * 3, [0, 0, 0], 0.1, k=k)
    with pytest.raises(ValueError):
        kernels.sphere_grid_bound([0.3, 0, 0], [0.01] * 3, [0, 0, 0], -0.1)
    with pytest.raises(ValueError):
        kernels.sphere_grid_bound([np.nan, 0, 0], [0.01] * 3, [0, 0, 0], 0.1)


def test_planner_config_validates_the_grid_settings():
    from iamp_jax.planner import PlannerConfig

    with pytest.raises(ValueError, match="bound must be 'grid', 'min' or 'volume'"):
        PlannerConfig(bound="staircase")
    for name in ("grid_cells", "cost_grid_cells"):
        for bad in (0, 2.5, True):
            with pytest.raises(ValueError, match=f"{name} must be a positive int"):
                PlannerConfig(**{name: bad})


def test_pair_kernel_shape_errors():
    f = kernels.box_factors(np.full(3, 0.01))
    with pytest.raises(ValueError, match="3-vector"):
        kernels.log_grid_bound_pairs(np.zeros(2), f, np.zeros(3), 0.1)
