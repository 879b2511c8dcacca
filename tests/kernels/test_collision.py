"""Gaussian-vs-sphere collision bound (eqs. 10-11, Lemma 1) against Monte Carlo and search."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iamp_jax import kernels


def random_cov(rng, lo=0.02, hi=0.15):
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    sig = rng.uniform(lo, hi, 3)
    return Q @ np.diag(sig**2) @ Q.T


def density(x, mu, S):
    d = x - mu
    maha = np.einsum("...i,ij,...j->...", d, np.linalg.inv(S), d)
    return np.exp(-0.5 * maha) / np.sqrt((2 * np.pi) ** 3 * np.linalg.det(S))


def mc_probability(rng, mu, S, o, r, n=40_000):
    c = rng.multivariate_normal(mu, S, size=n)
    p = np.mean(np.linalg.norm(c - o, axis=1) <= r)
    return p, np.sqrt(max(p * (1 - p), 1.0 / n) / n)


def near_case(rng):
    """The docs/design.md §8 regime: r 8-20 cm, sigma 2-15 cm, mu just outside the sphere."""
    S = random_cov(rng)
    r = rng.uniform(0.08, 0.20)
    u = rng.normal(size=3)
    mu = u / np.linalg.norm(u) * (r + rng.uniform(0.0, 0.10))
    return mu, S, np.zeros(3), r


bound_batch = jax.jit(jax.vmap(kernels.sphere_collision_bound))
shortcut_batch = jax.jit(jax.vmap(kernels.isotropic_shortcut_bound))
x_max_batch = jax.jit(jax.vmap(kernels.sphere_x_max))


def near_cases(rng, count):
    cases = [near_case(rng) for _ in range(count)]
    return tuple(np.stack(c) for c in zip(*cases))


def test_x_max_is_on_surface_and_maximal(x64, rng):
    mu, S, o, r = near_cases(rng, 40)
    mu = mu * 1.5
    X = np.asarray(x_max_batch(mu, S, o, r))
    np.testing.assert_allclose(np.linalg.norm(X - o, axis=1), r, rtol=1e-8)
    for i in range(len(mu)):
        # dense search: the sphere surface and the interior
        u = rng.normal(size=(20_000, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        pts = np.concatenate([r[i] * u, r[i] * u * rng.uniform(0, 1, (20_000, 1)) ** (1 / 3)])
        assert density(X[i], mu[i], S[i]) >= density(pts, mu[i], S[i]).max() * (1 - 1e-9)


def test_x_max_is_mu_inside(rng):
    S = random_cov(rng)
    mu = np.array([0.01, -0.02, 0.03])
    np.testing.assert_allclose(kernels.sphere_x_max(mu, S, np.zeros(3), 0.1), mu, rtol=1e-6)


def test_bound_above_monte_carlo_many_cases(x64, rng):
    mu, S, o, r = near_cases(rng, 300)
    b = np.asarray(bound_batch(mu, S, o, r))
    below = 0
    for i in range(len(mu)):
        p, se = mc_probability(rng, mu[i], S[i], o[i], r[i], n=20_000)
        assert b[i] >= p - 4 * se, (mu[i], S[i], r[i], b[i], p)
        below += b[i] < p
    assert below <= 3  # only MC noise can put the estimate above the bound


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    log_sig=st.lists(st.floats(-2.5, -0.5), min_size=3, max_size=3),
    dist=st.floats(0.0, 0.6),
    r=st.floats(0.03, 0.3),
)
def test_bound_above_monte_carlo_property(seed, log_sig, dist, r):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    S = Q @ np.diag(10.0 ** (2 * np.array(log_sig))) @ Q.T
    u = rng.normal(size=3)
    mu = u / np.linalg.norm(u) * dist
    o = np.zeros(3)
    p, se = mc_probability(rng, mu, S, o, r, n=10_000)
    b = float(
        bound_batch(
            mu[None].astype(np.float32), S[None].astype(np.float32), o[None], np.float32([r])
        )[0]
    )
    assert b >= p - 4 * se - 1e-6


def needle_case():
    """A needle-shaped Gaussian whose long axis is oblique to the centre line."""
    c, s = np.cos(0.45), np.sin(0.45)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    S = R @ np.diag([0.2**2, 0.005**2, 0.01**2]) @ R.T
    return np.array([0.2, 0.0, 0.0]), S, np.zeros(3), 0.1


def test_isotropic_shortcut_is_not_a_bound(x64):
    # The authors' shortcut is never above ours, and it is not an upper bound.
    rng = np.random.default_rng(7)
    mu, S, o, r = near_cases(rng, 300)
    short = np.asarray(shortcut_batch(mu, S, o, r))
    ours = np.asarray(bound_batch(mu, S, o, r))
    assert np.all(short <= ours * (1 + 1e-9))
    mu, S, o, r = needle_case()
    p, se = mc_probability(np.random.default_rng(1), mu, S, o, r, n=200_000)
    assert p > 0.1
    assert float(kernels.isotropic_shortcut_bound(mu, S, o, r)) < 1e-10 < p - 4 * se
    assert float(kernels.sphere_collision_bound(mu, S, o, r)) >= p


def test_monotone_in_radius(rng):
    sweep = jax.jit(jax.vmap(kernels.sphere_collision_bound, (None, None, None, 0)))
    radii = np.linspace(0.02, 0.4, 30)
    for _ in range(20):
        mu, S, o, _ = near_case(rng)
        b = np.asarray(sweep(mu, S, o, radii))
        assert np.all(np.diff(b) >= -1e-6 * np.maximum(b[1:], 1e-30))


def test_diagonal_equals_full(rng):
    var = np.array([0.01, 0.004, 0.02])
    mu, o = np.array([0.3, 0.1, -0.1]), np.zeros(3)
    np.testing.assert_allclose(
        kernels.sphere_collision_bound(mu, var, o, 0.15),
        kernels.sphere_collision_bound(mu, np.diag(var), o, 0.15),
        rtol=1e-6,
    )


def test_ill_conditioned_float32_stays_sound(rng):
    # condition number 1e6 in float32: still converged and above the truth.
    S = np.diag([1e-6, 1e-3, 1.0]) * 0.01
    mu, o, r = np.array([0.25, 0.05, 0.02]), np.zeros(3), 0.12
    x32 = np.asarray(kernels.sphere_x_max(mu.astype(np.float32), S.astype(np.float32), o, r))
    with jax.enable_x64(True):
        x64_ = np.asarray(kernels.sphere_x_max(mu, S, o, r, iters=30))
    np.testing.assert_allclose(x32, x64_, atol=1e-4)


def test_singular_covariance_gives_trivial_bound():
    S = np.diag([0.01, 0.01, 0.0])
    b = kernels.sphere_collision_bound([0.5, 0, 0], S, [0, 0, 0], 0.1)
    assert float(b) == 1.0


def test_mixture_is_weighted_sum(rng):
    mus = np.array([[0.25, 0, 0], [0, 0.3, 0.05]])
    covs = np.stack([random_cov(rng), random_cov(rng)])
    w = np.array([0.3, 0.7])
    o, r = np.zeros(3), 0.12
    single = [float(kernels.sphere_collision_bound(m, c, o, r)) for m, c in zip(mus, covs)]
    np.testing.assert_allclose(
        float(kernels.mixture_collision_bound(w, mus, covs, o, r, method="volume")),
        min(1.0, w @ single),
        rtol=1e-5,
    )


def test_batched_helpers_match_loop(rng):
    T, R, H, A = 3, 4, 5, 2
    robot = np.concatenate(
        [rng.uniform(-0.3, 0.3, (T, R, 3)), rng.uniform(0.03, 0.08, (T, R, 1))], -1
    )
    means = rng.uniform(-0.3, 0.3, (A, T, H, 3))
    covs = np.stack([[[random_cov(rng) for _ in range(H)] for _ in range(T)] for _ in range(A)])
    radii = rng.uniform(0.04, 0.1, H)
    w = np.array([0.6, 0.4])
    # jitted helpers (their agreement with the loop is the point; eager, vmap compiles op
    # by op)
    bound, arg = jax.jit(kernels.max_collision_bound)(robot, w, means, covs, radii)
    mix = jax.jit(kernels.mixture_collision_bound)
    loop = np.zeros((T, R, H))
    for t in range(T):
        for j in range(R):
            for h in range(H):
                loop[t, j, h] = mix(
                    w, means[:, t, h], covs[:, t, h], robot[t, j, :3], robot[t, j, 3] + radii[h]
                )
    np.testing.assert_allclose(np.asarray(bound), loop.reshape(T, -1).max(1), rtol=1e-5, atol=1e-12)
    for t in range(T):
        np.testing.assert_allclose(loop[t, arg[t, 0], arg[t, 1]], loop[t].max(), rtol=1e-5)
    mat = jax.jit(kernels.collision_bound_matrix)(robot[0], w, means[:, 0], covs[:, 0], radii)
    np.testing.assert_allclose(np.asarray(mat), loop[0], rtol=1e-5, atol=1e-12)


def test_jit_vmap_and_gradients(x64, rng):
    mu, S, o, r = near_case(rng)
    mu = mu * 1.3
    f = kernels.sphere_collision_bound
    np.testing.assert_allclose(jax.jit(f)(mu, S, o, r), f(mu, S, o, r), rtol=1e-12)
    mus = np.stack([mu, mu * 1.1, mu * 0.2])
    vm = jax.vmap(f, (0, None, None, None))(mus, S, o, r)
    np.testing.assert_allclose(vm, [float(f(m, S, o, r)) for m in mus], rtol=1e-12)
    grad = jax.jit(jax.grad(f, argnums=(0, 1, 2, 3)))
    g = np.asarray(grad(mu, S, o, r)[0])
    fj = jax.jit(f)
    eps = 1e-7
    for i in range(3):
        e = np.zeros(3)
        e[i] = eps
        fd = (float(fj(mu + e, S, o, r)) - float(fj(mu - e, S, o, r))) / (2 * eps)
        np.testing.assert_allclose(g[i], fd, rtol=1e-4, atol=1e-10)
    # gradients stay finite inside the sphere and at mu == center
    for m in (np.zeros(3), np.array([0.01, 0.0, 0.0])):
        gi = grad(m, S, o, 0.1)
        assert all(np.all(np.isfinite(x)) for x in gi)


def test_float32_default(rng):
    b = kernels.sphere_collision_bound([0.3, 0, 0], np.eye(3) * 0.01, [0, 0, 0], 0.1)
    assert b.dtype == jnp.float32


def test_bad_shapes():
    with pytest.raises(ValueError, match=r"cov must have shape"):
        kernels.sphere_collision_bound([0.3, 0, 0], np.eye(2), [0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="3-vector"):
        kernels.sphere_collision_bound([0.3, 0], np.eye(3), [0, 0, 0], 0.1)
    with pytest.raises(ValueError, match=r"robot_spheres must have shape \(T, R, 4\)"):
        kernels.max_collision_bound(
            np.zeros((2, 4)), [1.0], np.zeros((1, 2, 1, 3)), np.zeros((1, 2, 1, 3)), [0.1]
        )


def test_nan_input_error():
    with pytest.raises(ValueError, match="cov contains NaN"):
        kernels.sphere_collision_bound([0.3, 0, 0], np.full(3, np.nan), [0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="mu contains NaN"):
        kernels.sphere_x_max([np.nan, 0, 0], np.eye(3), [0, 0, 0], 0.1)


def test_log_bound_pairs_value_and_envelope_gradient(x64):
    from iamp_jax.kernels._collision import _log_bound, _x_max_and_maha

    rng = np.random.default_rng(7)
    mu = jnp.asarray(rng.normal(size=(40, 3)) * 0.3)
    A = rng.normal(size=(40, 3, 3)) * 0.1
    cov = jnp.asarray(A @ A.transpose(0, 2, 1) + 0.01 * np.eye(3))
    f = kernels.cov_factors(cov)
    o = jnp.asarray(rng.normal(size=(40, 3)) * 0.3)
    r = jnp.full(40, 0.1)
    lb = kernels.log_bound_pairs(mu, f, o, r, iters=12)
    ref = jax.vmap(lambda m, c, oo, rr: kernels.sphere_collision_bound(m, c, oo, rr, iters=12))(
        mu, cov, o, r
    )
    below = np.asarray(ref) < 1
    np.testing.assert_allclose(np.exp(np.asarray(lb))[below], np.asarray(ref)[below], rtol=1e-9)

    def autodiff(o):
        _, maha = _x_max_and_maha(mu, f, o, r, 12)
        return _log_bound(maha, f, r).sum()

    g = jax.grad(lambda o: kernels.log_bound_pairs(mu, f, o, r, iters=12).sum())(o)
    np.testing.assert_allclose(np.asarray(g), np.asarray(jax.grad(autodiff)(o)), atol=1e-8)
    gm = jax.grad(lambda m: kernels.log_bound_pairs(m, f, o, r, iters=12).sum())(mu)
    np.testing.assert_allclose(np.asarray(gm), -np.asarray(g), atol=1e-12)
