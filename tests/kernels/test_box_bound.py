"""Eigen-aligned box, staircase and min bounds (docs/design.md §5.13) against Monte Carlo and exact
references; the closed-form 3x3 eigensolver against numpy."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iamp_jax import kernels
from iamp_jax.kernels._box import _log_box, _log_staircase
from iamp_jax.kernels._eigh3 import eigh3

MC_N = 100_000


def rotation(rng):
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q


def cov_from(Q, sig):
    return Q @ np.diag(np.asarray(sig, float) ** 2) @ Q.T


def near_case(rng):
    """docs/design.md §8 regime: r 8-20 cm, sigma 2-15 cm, rotated, centre 0-10 cm outside."""
    S = cov_from(rotation(rng), rng.uniform(0.02, 0.15, 3))
    r = rng.uniform(0.08, 0.20)
    u = rng.normal(size=3)
    return u / np.linalg.norm(u) * (r + rng.uniform(0.0, 0.10)), S, np.zeros(3), r


def mc_probability(rng, mu, S, o, r, n=MC_N):
    """(p, standard error) of ||c - o|| <= r for c ~ N(mu, S) (S PSD, possibly singular)."""
    S = np.asarray(S, float)
    w, U = np.linalg.eigh(S if S.ndim == 2 else np.diag(S))
    z = rng.standard_normal((n, 3)) * np.sqrt(np.maximum(w, 0.0)) @ U.T + (np.asarray(mu) - o)
    p = np.mean(np.einsum("ij,ij->i", z, z) <= r * r)
    return p, np.sqrt(max(p * (1 - p), 1.0 / n) / n)


box_batch = jax.jit(jax.vmap(kernels.sphere_box_bound))
min_batch = jax.jit(jax.vmap(kernels.sphere_min_bound))
vol_batch = jax.jit(jax.vmap(kernels.sphere_collision_bound))


@functools.cache
def stair_batch(k):
    return jax.jit(jax.vmap(functools.partial(kernels.sphere_staircase_bound, k=k)))


factors_jit = jax.jit(kernels.box_factors)
log_box_shared = jax.jit(_log_box)


@functools.cache
def log_stair_shared(k):
    return jax.jit(lambda m, f, c, r: _log_staircase(m, f, c, r, k))


def check_staircase_within_box(mu, S, o, r, ks):
    """With one shared eigen-frame: staircase(k) <= box, and staircase(1) == box. (Across
    separately compiled programs a repeated eigenvalue may get a different, equally valid,
    basis of its eigenspace, and so a different bound.)"""
    args = [np.asarray(a, np.float32) for a in (mu, S, o, r)]
    f = factors_jit(args[1])
    lb = float(log_box_shared(args[0], f, args[2], args[3]))
    for k in ks:
        ls = float(log_stair_shared(k)(args[0], f, args[2], args[3]))
        assert ls <= lb + 1e-5 * max(1.0, abs(lb)), (k, ls, lb)
        if k == 1:
            np.testing.assert_allclose(ls, lb, rtol=1e-5, atol=1e-6)


def all_bounds(mu, S, o, r, ks=(4,)):
    """Dict of float32 bounds for one pair (batched as one element: no recompiles)."""
    args = [np.asarray(a, np.float32)[None] for a in (mu, S, o, r)]
    out = {"box": box_batch(*args)[0], "min": min_batch(*args)[0]}
    out.update({f"stair{k}": stair_batch(k)(*args)[0] for k in ks})
    return {k: float(v) for k, v in out.items()}


# ----------------------------------------------------------------------------- eigensolver


def _eig_case(rng, mode, n):
    Q = np.stack([rotation(rng) for _ in range(n)])
    a = rng.uniform(0.02, 0.15, n)
    sig = {
        "random": lambda: rng.uniform(0.02, 0.15, (n, 3)),
        "needle": lambda: np.stack([a * 100, a, a * rng.uniform(1, 2, n)], 1),
        "two_equal": lambda: np.stack([a, a, rng.uniform(0.02, 0.15, n)], 1),
        "isotropic": lambda: np.stack([a, a, a], 1),
        "near_repeated": lambda: np.stack([a, a * (1 + 1e-4), 2 * a], 1),
        "near_singular": lambda: np.stack([a, 0.5 * a, 1e-4 * a], 1),
    }[mode]()
    return Q @ (sig[:, :, None] ** 2 * np.transpose(Q, (0, 2, 1)))


def _eigh3_np(A):
    e = tuple(jnp.asarray(A[:, i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
    w, u = jax.jit(eigh3)(e)
    return np.stack(w, -1).astype(float), np.stack(u, -1).reshape(-1, 3, 3).astype(float)


@pytest.mark.parametrize(
    "mode", ["random", "needle", "two_equal", "isotropic", "near_repeated", "near_singular"]
)
def test_eigh3_matches_numpy_float32(mode):
    rng = np.random.default_rng(3)
    A = _eig_case(rng, mode, 500).astype(np.float32)
    w, U = _eigh3_np(A)
    ref = np.linalg.eigvalsh(A.astype(float))
    norm = np.abs(ref).max(1, keepdims=True)
    # backward stable: eigenvalues to 1e-5 of ||S||, relative per eigenvalue when well-conditioned
    assert np.max(np.abs(w - ref) / norm) < 1e-5
    if mode in ("random", "two_equal", "isotropic", "near_repeated"):
        assert np.max(np.abs(w - ref) / np.abs(ref)) < 1e-5
    assert np.all(np.diff(w, axis=1) >= -1e-6 * norm)
    Ut = np.transpose(U, (0, 2, 1))
    np.testing.assert_allclose(Ut @ U, np.broadcast_to(np.eye(3), U.shape), atol=1e-5)
    rec = U @ (w[:, :, None] * Ut)
    assert np.max(np.abs(rec - A) / norm[:, :, None]) < 1e-5


def test_eigh3_exact_cases():
    # exactly scalar: U = I; diagonal: eigenvalues exact; zero matrix: finite
    for A in (np.eye(3) * 0.04, np.diag([0.09, 0.01, 0.04]), np.zeros((3, 3))):
        w, U = _eigh3_np(A[None].astype(np.float32))
        np.testing.assert_allclose(w[0], np.sort(np.diag(A)), rtol=1e-6, atol=0)
        np.testing.assert_allclose(np.abs(U[0]) @ np.ones(3), np.ones(3), atol=1e-6)
    w, U = _eigh3_np((np.eye(3) * 0.04)[None].astype(np.float32))
    np.testing.assert_array_equal(U[0], np.eye(3))


def test_box_factors_diagonal_fast_path_and_full():
    f = kernels.box_factors(np.array([[0.01, 0.04, 0.0025]]))
    np.testing.assert_array_equal(np.stack(f.u, -1).reshape(3, 3), np.eye(3))
    np.testing.assert_allclose(np.stack(f.s, -1)[0], [0.1, 0.2, 0.05], rtol=1e-7)
    rng = np.random.default_rng(0)
    S = cov_from(rotation(rng), [0.03, 0.1, 0.07])
    g = kernels.box_factors(S)
    U, s = np.stack(g.u).reshape(3, 3), np.asarray(g.s)
    np.testing.assert_allclose(s, [0.03, 0.07, 0.1], rtol=1e-5)
    np.testing.assert_allclose(U @ np.diag(s**2) @ U.T, S, atol=1e-8)


# ------------------------------------------------------------------ rigour vs Monte Carlo


def test_never_below_monte_carlo_close_encounters():
    rng = np.random.default_rng(11)
    for _ in range(40):
        mu, S, o, r = near_case(rng)
        p, se = mc_probability(rng, mu, S, o, r)
        b = all_bounds(mu, S, o, r, ks=(4, 8))
        for name, v in b.items():
            assert v >= p - 3 * se, (name, v, p, mu, S, r)
        assert b["stair8"] <= b["box"] * (1 + 1e-5)


def _adversarial():
    rng = np.random.default_rng(5)
    c, s = np.cos(0.45), np.sin(0.45)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    Q = rotation(rng)
    o = np.zeros(3)
    return {
        # one std 100x the others, long axis oblique to the centre line
        "needle": (
            np.array([0.2, 0.0, 0.0]),
            Rz @ np.diag([0.2, 0.002, 0.002]) ** 2 @ Rz.T,
            o,
            0.1,
        ),
        "needle_rotated": (np.array([0.0, 0.15, 0.1]), cov_from(Q, [0.3, 0.003, 0.003]), o, 0.12),
        "near_singular": (np.array([0.12, 0.05, 0.0]), cov_from(Q, [0.08, 0.05, 1e-5]), o, 0.1),
        "singular_diag": (np.array([0.1, 0.05, 0.02]), np.array([0.05, 0.03, 0.0]) ** 2, o, 0.1),
        "isotropic_diag": (np.array([0.15, 0.1, 0.0]), np.full(3, 0.06**2), o, 0.12),
        "isotropic_full": (np.array([0.15, 0.1, 0.0]), np.eye(3) * 0.06**2, o, 0.12),
        "two_equal": (np.array([0.0, 0.12, 0.08]), cov_from(Q, [0.05, 0.05, 0.12]), o, 0.1),
        "two_equal_small": (np.array([0.1, 0.1, 0.0]), cov_from(Q, [0.12, 0.03, 0.03]), o, 0.1),
        "rotated_full": (np.array([0.2, -0.1, 0.05]), cov_from(Q, [0.02, 0.09, 0.15]), o, 0.15),
        "mu_inside": (np.array([0.03, 0.02, 0.0]), cov_from(Q, [0.04, 0.08, 0.12]), o, 0.1),
        "mu_at_center": (np.zeros(3), cov_from(Q, [0.05, 0.07, 0.2]), o, 0.1),
        "on_surface": (np.array([0.0, 0.0, 0.1]), cov_from(Q, [0.01, 0.02, 0.05]), o, 0.1),
        "wide": (np.array([0.3, 0.0, 0.0]), cov_from(Q, [1.0, 2.0, 3.0]), o, 0.1),
        "offset_centre": (
            np.array([1.2, 0.3, 0.9]),
            cov_from(Q, [0.05, 0.1, 0.02]),
            np.array([1.0, 0.2, 1.0]),
            0.15,
        ),
    }


@pytest.mark.parametrize("name", list(_adversarial()))
def test_never_below_monte_carlo_adversarial(name):
    mu, S, o, r = _adversarial()[name]
    p, se = mc_probability(np.random.default_rng(2), mu, S, o, r, n=200_000)
    b = all_bounds(mu, S, o, r, ks=(4, 8))
    for key, v in b.items():
        assert 0.0 <= v <= 1.0
        assert v >= p - 3 * se, (key, v, p)
    check_staircase_within_box(mu, S, o, r, ks=(1, 4))


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    log_sig=st.lists(st.floats(-3.0, -0.5), min_size=3, max_size=3),
    dist=st.floats(0.0, 0.5),
    r=st.floats(0.03, 0.3),
    k=st.sampled_from([4, 8]),
)
def test_never_below_monte_carlo_property(seed, log_sig, dist, r, k):
    rng = np.random.default_rng(seed)
    S = cov_from(rotation(rng), 10.0 ** np.array(log_sig))
    u = rng.normal(size=3)
    mu = u / np.linalg.norm(u) * dist
    p, se = mc_probability(rng, mu, S, np.zeros(3), r)
    b = all_bounds(mu, S, np.zeros(3), r, ks=(k,))
    for key, v in b.items():
        assert v >= p - 3 * se - 1e-6, (key, v, p)
    check_staircase_within_box(mu, S, np.zeros(3), r, ks=(1, k))


# --------------------------------------------------------------- tiny probabilities (log)


def iso_log_probability(d, sigma, r):
    """Exact log P(||c|| <= r), c ~ N(d e1, sigma^2 I): the noncentral chi (3 dof) CDF,
    P = Phi(R - D) - Phi(-R - D) - (phi(R - D) - phi(R + D)) / D, at 80 digits."""
    mpmath.mp.dps = 80
    R, D = mpmath.mpf(r) / sigma, mpmath.mpf(d) / sigma
    P = mpmath.ncdf(R - D) - mpmath.ncdf(-R - D) - (mpmath.npdf(R - D) - mpmath.npdf(R + D)) / D
    return float(mpmath.log(P))


def test_isotropic_reference_matches_monte_carlo():
    p, se = mc_probability(np.random.default_rng(0), [0.15, 0, 0], np.eye(3) * 0.01, 0, 0.1)
    assert abs(np.exp(iso_log_probability(0.15, 0.1, 0.1)) - p) < 3 * se


@pytest.mark.parametrize("full", [False, True])
def test_far_isotropic_log_bound_above_exact(full):
    rng = np.random.default_rng(4)
    sigma, r = 0.05, 0.1
    dists = np.array([0.12, 0.3, 0.6, 1.0, 1.5, 2.5])
    u = rng.normal(size=(len(dists), 3))
    mu = u / np.linalg.norm(u, axis=1, keepdims=True) * dists[:, None]
    exact = np.array([iso_log_probability(d, sigma, r) for d in dists])
    assert exact[-1] < -1000  # far below the float64 range of P itself
    cov = cov_from(rotation(rng), [sigma] * 3) if full else np.full(3, sigma**2)
    with jax.enable_x64(True):
        lb = np.asarray(kernels.log_box_bound_pairs(mu, kernels.box_factors(cov), 0.0 * mu, r))
    assert np.all(lb >= exact - 1e-9 * np.abs(exact))
    lb32 = np.asarray(
        kernels.log_box_bound_pairs(
            mu.astype(np.float32), kernels.box_factors(cov.astype(np.float32)), np.zeros(3), r
        )
    )
    assert np.all(np.isfinite(lb32))
    assert np.all(lb32 >= exact - 1e-4 * np.abs(exact))
    assert np.all(lb32 <= 0.0)


def _log_truth_uniform_ball(rng, mu, S, r, n=200_000):
    """log P by uniform sampling of the ball with the density rescaled by its sampled max:
    (log mean, log(mean - 3 se)), both in the log domain (no underflow)."""
    u = rng.normal(size=(n, 3))
    x = u / np.linalg.norm(u, axis=1, keepdims=True) * r * rng.uniform(0, 1, (n, 1)) ** (1 / 3)
    d = x - mu
    logf = -0.5 * np.einsum("ni,ij,nj->n", d, np.linalg.inv(S), d)
    logf -= 0.5 * np.log(np.linalg.det(S)) + 1.5 * np.log(2 * np.pi)
    M = logf.max()
    e = np.exp(logf - M)
    mean, se = e.mean(), e.std() / np.sqrt(n)
    logvol = np.log(4 / 3 * np.pi * r**3)
    return logvol + M + np.log(mean), logvol + M + np.log(max(mean - 3 * se, 1e-300))


def test_far_anisotropic_log_bound_above_log_truth(x64):
    rng = np.random.default_rng(8)
    box = jax.jit(kernels.log_box_bound_pairs)
    stair = jax.jit(functools.partial(kernels.sphere_staircase_bound, k=4))
    for _ in range(5):
        S = cov_from(rotation(rng), rng.uniform(0.03, 0.1, 3))
        u = rng.normal(size=3)
        mu = u / np.linalg.norm(u) * rng.uniform(0.6, 1.2)
        r = rng.uniform(0.08, 0.2)
        _, log_lo = _log_truth_uniform_ball(rng, mu, S, r)
        assert log_lo < np.log(1e-12)
        lb = float(box(mu, factors_jit(S), np.zeros(3), r))
        assert lb >= log_lo
        ls = float(np.log(stair(mu, S, np.zeros(3), r)))
        assert log_lo <= ls <= lb + 1e-9


# ------------------------------------------------------------------------------- sanity


def test_orderings_and_ranges(rng):
    for _ in range(40):
        mu, S, o, r = near_case(rng)
        mu = mu * rng.uniform(0.0, 4.0)
        args = [np.asarray(a, np.float32)[None] for a in (mu, S, o, r)]
        box = float(box_batch(*args)[0])
        vol = float(vol_batch(*args)[0])
        mn = float(min_batch(*args)[0])
        assert 0.0 <= box <= 1.0
        # float32 programs compiled apart round differently: compare to 1e-5
        assert mn <= vol * (1 + 1e-5) and mn <= box * (1 + 1e-5)
        np.testing.assert_allclose(mn, min(vol, box), rtol=1e-5, atol=1e-30)
        np.testing.assert_allclose(float(stair_batch(1)(*args)[0]), box, rtol=1e-5, atol=1e-30)
        assert float(stair_batch(4)(*args)[0]) <= box * (1 + 1e-5) + 1e-30
        check_staircase_within_box(mu, S, o, r, ks=(1, 4))


def test_singular_covariance_is_exact():
    var = np.array([0.05, 0.03, 0.0]) ** 2
    assert float(kernels.sphere_box_bound([0.05, 0, 0.3], var, [0, 0, 0], 0.1)) == 0.0
    assert 0.0 < float(kernels.sphere_box_bound([0.05, 0, 0.05], var, [0, 0, 0], 0.1)) < 1.0
    # the volume bound is trivial (1) for singular covariances; min takes the box
    b = float(kernels.sphere_min_bound([0.2, 0, 0.0], var, [0, 0, 0], 0.1))
    assert b == pytest.approx(float(kernels.sphere_box_bound([0.2, 0, 0.0], var, [0, 0, 0], 0.1)))


def test_diagonal_equals_full():
    var = np.array([0.01, 0.004, 0.02])
    mu, o = np.array([0.1, 0.1, -0.1]), np.zeros(3)
    for f in (box_batch, min_batch, stair_batch(4)):
        np.testing.assert_allclose(
            f(mu[None], var[None], o[None], np.array([0.15])),
            f(mu[None], np.diag(var)[None], o[None], np.array([0.15])),
            rtol=1e-5,
        )


def test_float32_default():
    b = kernels.sphere_box_bound([0.3, 0, 0], np.eye(3) * 0.01, [0, 0, 0], 0.1)
    assert b.dtype == jnp.float32


# ------------------------------------------------------------------------------ gradients


def test_log_box_gradient_matches_finite_differences(x64):
    rng = np.random.default_rng(9)
    fn = jax.jit(kernels.log_box_bound_pairs)
    g_mu = jax.jit(jax.grad(lambda m, f, c, r: kernels.log_box_bound_pairs(m, f, c, r).sum()))
    g_c = jax.jit(jax.grad(lambda c, f, m, r: kernels.log_box_bound_pairs(m, f, c, r).sum()))
    for i in range(12):
        cov = cov_from(rotation(rng), rng.uniform(0.02, 0.15, 3))
        if i % 3 == 0:
            cov = np.diag(cov).copy()
        f = kernels.box_factors(cov)
        c = rng.normal(size=3) * 0.2
        mu = c + rng.normal(size=3) * [0.02, 0.2, 0.6][i % 3]
        r = rng.uniform(0.08, 0.2)
        g = np.asarray(g_mu(mu, f, c, r))
        eps = 1e-6
        fd = [
            (float(fn(mu + e, f, c, r)) - float(fn(mu - e, f, c, r))) / (2 * eps)
            for e in np.eye(3) * eps
        ]
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(g_c(c, f, mu, r)), -g, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_log_box_gradient_finite_everywhere(dtype):
    with jax.enable_x64(dtype == np.float64):
        S = cov_from(rotation(np.random.default_rng(1)), [0.02, 0.05, 0.1]).astype(dtype)
        cases = [
            (np.zeros(3), S),  # mu == center
            (np.array([0.1, 0, 0]), S),  # on the cube face
            (np.array([30.0, -20.0, 5.0]), S),  # astronomically far
            (np.array([0.05, 0.0, 0.0]), np.array([0.01, 0.01, 0.0])),  # singular, inside
            (np.array([0.05, 0.0, 0.3]), np.array([0.01, 0.01, 0.0])),  # singular, outside
            (np.array([0.3, 0.0, 0.0]), np.full(3, 1e4)),  # huge variance
        ]
        grad = jax.jit(
            jax.grad(lambda m, f: kernels.log_box_bound_pairs(m, f, jnp.zeros(3, dtype), 0.1))
        )
        for mu, cov in cases:
            g = grad(jnp.asarray(mu, dtype), kernels.box_factors(cov.astype(dtype)))
            assert np.all(np.isfinite(np.asarray(g))), (mu, cov)
        gs = jax.jit(
            jax.grad(lambda m: kernels.sphere_staircase_bound(m, S, np.zeros(3), 0.1, k=3))
        )
        assert np.all(np.isfinite(np.asarray(gs(jnp.zeros(3, dtype)))))


def test_log_box_bound_pairs_broadcasts_and_matches_single(rng):
    mu = rng.normal(size=(4, 5, 3)) * 0.2
    covs = np.stack([cov_from(rotation(rng), rng.uniform(0.02, 0.15, 3)) for _ in range(5)])
    o = rng.normal(size=(4, 1, 3)) * 0.2
    r = rng.uniform(0.08, 0.2, (4, 1))
    lb = kernels.log_box_bound_pairs(mu, kernels.box_factors(covs), o, r)
    assert lb.shape == (4, 5)
    single = jax.jit(kernels.sphere_box_bound)
    for a in range(4):
        for h in range(5):
            b = float(single(mu[a, h], covs[h], o[a, 0], r[a, 0]))
            np.testing.assert_allclose(np.exp(float(lb[a, h])), b, rtol=2e-5, atol=1e-35)


# ------------------------------------------------------------------------ transformations


def test_jit_equals_eager_and_vmap_equals_loop(rng):
    cases = [near_case(rng) for _ in range(2)]
    mu, S, o, r = (np.stack(c).astype(np.float32) for c in zip(*cases))
    fns = {"box": kernels.sphere_box_bound, "min": kernels.sphere_min_bound}
    for name, f in fns.items():
        eager = np.array([float(f(mu[i], S[i], o[i], r[i])) for i in range(2)])
        fj = jax.jit(f)
        jitted = np.array([float(fj(mu[i], S[i], o[i], r[i])) for i in range(2)])
        vm = np.asarray(jax.vmap(f)(mu, S, o, r))
        np.testing.assert_allclose(jitted, eager, rtol=1e-5, err_msg=name)
        np.testing.assert_allclose(vm, eager, rtol=1e-5, err_msg=name)
    stair = functools.partial(kernels.sphere_staircase_bound, k=4)
    loop = [
        float(stair_batch(4)(mu[i : i + 1], S[i : i + 1], o[i : i + 1], r[i : i + 1])[0])
        for i in range(2)
    ]
    np.testing.assert_allclose(np.asarray(jax.vmap(stair)(mu, S, o, r)), loop, rtol=1e-5)
    np.testing.assert_allclose(float(jax.jit(stair)(mu[0], S[0], o[0], r[0])), loop[0], rtol=1e-5)
    f = kernels.box_factors(S)
    np.testing.assert_allclose(
        np.asarray(jax.jit(kernels.log_box_bound_pairs)(mu, f, o, r)),
        np.asarray(kernels.log_box_bound_pairs(mu, f, o, r)),
        rtol=1e-5,
    )
    fj = jax.jit(kernels.box_factors)(S)
    for a, b in zip(jax.tree_util.tree_leaves(fj), jax.tree_util.tree_leaves(f)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


# ------------------------------------------------------------- method= and body bound


def _pair(method):
    return {
        "volume": kernels.sphere_collision_bound,
        "box": kernels.sphere_box_bound,
        "min": kernels.sphere_min_bound,
    }[method]


@pytest.mark.parametrize("method", ["volume", "box", "min"])
def test_mixture_method(method, rng):
    mus = np.array([[0.2, 0, 0], [0, 0.25, 0.05], [0.1, 0.1, 0.1]])
    covs = np.stack([cov_from(rotation(rng), rng.uniform(0.02, 0.15, 3)) for _ in range(3)])
    w = np.array([0.3, 0.5, 0.2])
    o, r = np.zeros(3), 0.12
    single = [min(1.0, float(_pair(method)(m, c, o, r))) for m, c in zip(mus, covs)]
    got = float(kernels.mixture_collision_bound(w, mus, covs, o, r, method=method))
    np.testing.assert_allclose(got, min(1.0, w @ single), rtol=1e-5)


def test_matrix_and_max_method(rng):
    T, R, H, A = 2, 3, 4, 2
    robot = np.concatenate(
        [rng.uniform(-0.3, 0.3, (T, R, 3)), rng.uniform(0.03, 0.08, (T, R, 1))], -1
    )
    means = rng.uniform(-0.3, 0.3, (A, T, H, 3))
    covs = rng.uniform(0.02, 0.15, (A, T, H, 3)) ** 2  # diagonal
    radii = rng.uniform(0.04, 0.1, H)
    w = np.array([0.6, 0.4])
    mix = jax.jit(kernels.mixture_collision_bound, static_argnames=("method", "iters"))
    # jitted helpers (their agreement with the loop is the point; eager, vmap compiles op
    # by op)
    matrix = jax.jit(kernels.collision_bound_matrix, static_argnames=("method", "iters"))
    worst = jax.jit(kernels.max_collision_bound, static_argnames=("method", "iters"))
    for method in ("box", "min"):  # "volume": tests/kernels/test_collision.py
        loop = np.zeros((T, R, H))
        for t in range(T):
            for j in range(R):
                for h in range(H):
                    rad = robot[t, j, 3] + radii[h]
                    loop[t, j, h] = float(
                        mix(w, means[:, t, h], covs[:, t, h], robot[t, j, :3], rad, method=method)
                    )
        mat = matrix(robot[0], w, means[:, 0], covs[:, 0], radii, method=method)
        np.testing.assert_allclose(np.asarray(mat), loop[0], rtol=1e-5, atol=1e-12)
        bound, _ = worst(robot, w, means, covs, radii, method=method)
        np.testing.assert_allclose(np.asarray(bound), loop.reshape(T, -1).max(1), rtol=1e-5)
    default = matrix(robot[0], w, means[:, 0], covs[:, 0], radii)
    np.testing.assert_allclose(np.asarray(default), np.asarray(mat), rtol=1e-6)


def test_method_is_validated():
    msg = r"method must be one of 'volume' \(eq. 11\), 'box'"
    args = ([1.0], np.zeros((1, 3)), np.full((1, 3), 0.01), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match=msg):
        kernels.mixture_collision_bound(*args, method="cube")
    with pytest.raises(ValueError, match=msg):
        kernels.collision_bound_matrix(
            np.zeros((1, 4)), [1.0], np.zeros((1, 1, 3)), np.ones((1, 1, 3)), [0.1], method="x"
        )
    with pytest.raises(ValueError, match=msg):
        kernels.max_collision_bound(
            np.zeros((1, 1, 4)),
            [1.0],
            np.zeros((1, 1, 1, 3)),
            np.ones((1, 1, 1, 3)),
            [0.1],
            method="Min",
        )
    with pytest.raises(ValueError, match=msg):
        kernels.body_collision_bound(
            np.zeros((1, 4)), [1.0], np.zeros((1, 1, 3)), np.ones((1, 1, 3)), [0.1], method=None
        )


def _body_case(rng, R=3, A=2, H=4, T=None, scale=0.3, full=True):
    lead = () if T is None else (T,)
    robot = np.concatenate(
        [rng.uniform(-scale, scale, (*lead, R, 3)), rng.uniform(0.03, 0.08, (*lead, R, 1))], -1
    )
    shape = (A, *lead, H)
    means = rng.uniform(-scale, scale, (*shape, 3))
    sig = rng.uniform(0.02, 0.15, (*shape, 3))
    if full:
        Q = np.stack([rotation(rng) for _ in range(int(np.prod(shape)))]).reshape(*shape, 3, 3)
        covs = Q @ (sig[..., :, None] ** 2 * np.swapaxes(Q, -1, -2))
    else:
        covs = sig**2
    w = rng.dirichlet(np.ones(A))
    radii = rng.uniform(0.04, 0.1, H)
    return robot, w, means, covs, radii


def _body_brute_force(robot, w, means, covs, radii, method):
    A, H = means.shape[:2]
    R = robot.shape[0]
    pair = jax.jit(_pair(method))
    b = np.zeros((A, R, H))
    for a in range(A):
        for j in range(R):
            for h in range(H):
                rad = robot[j, 3] + radii[h]
                b[a, j, h] = min(1.0, float(pair(means[a, h], covs[a, h], robot[j, :3], rad)))
    return min(1.0, float(np.sum(w * np.minimum(1.0, b.sum(axis=(1, 2))))))


@pytest.mark.parametrize("method", ["volume", "box", "min"])
@pytest.mark.parametrize("scale", [0.3, 1.5])
def test_body_bound_matches_brute_force(method, scale):
    rng = np.random.default_rng(21)
    for full in (True, False):
        case = _body_case(rng, scale=scale, full=full)
        got = float(kernels.body_collision_bound(*case, method=method))
        np.testing.assert_allclose(got, _body_brute_force(*case, method), rtol=1e-5, atol=1e-12)


def test_body_bound_time_axis_and_jit(rng):
    robot, w, means, covs, radii = _body_case(rng, T=3, scale=0.6)
    body = jax.jit(kernels.body_collision_bound, static_argnames=("method", "iters"))
    got = np.asarray(body(robot, w, means, covs, radii))
    assert got.shape == (3,)
    for t in range(3):
        one = body(robot[t], w, means[:, t], covs[:, t], radii)
        np.testing.assert_allclose(got[t], float(one), rtol=1e-6)
    vm = jax.vmap(kernels.body_collision_bound, in_axes=(0, None, 1, 1, None))
    np.testing.assert_allclose(np.asarray(vm(robot, w, means, covs, radii)), got, rtol=1e-6)


# ----------------------------------------------------------------------------- validation


def test_input_errors():
    o = [0, 0, 0]
    with pytest.raises(ValueError, match=r"cov must have shape \(\.\.\., 3, 3\)"):
        kernels.sphere_box_bound([0.3, 0, 0], np.eye(2), o, 0.1)
    with pytest.raises(ValueError, match="cov contains NaN"):
        kernels.box_factors(np.full(3, np.nan))
    with pytest.raises(ValueError, match="mu contains NaN"):
        kernels.sphere_min_bound([np.nan, 0, 0], np.eye(3), o, 0.1)
    with pytest.raises(ValueError, match="3-vector"):
        kernels.sphere_staircase_bound([0.3, 0], np.eye(3), o, 0.1)
    with pytest.raises(ValueError, match="3-vector"):
        kernels.log_box_bound_pairs(np.zeros(2), kernels.box_factors(np.eye(3)), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match=r"radius must be >= 0 \(the sum of the two sphere radii"):
        kernels.sphere_box_bound([0.3, 0, 0], np.eye(3), o, -0.1)
    with pytest.raises(ValueError, match="diagonal variances must be >= 0"):
        kernels.box_factors([0.01, -0.01, 0.01])
    for k in (0, 2.0, True):
        with pytest.raises(ValueError, match="k must be a positive Python int"):
            kernels.sphere_staircase_bound([0.3, 0, 0], np.eye(3), o, 0.1, k=k)


def test_body_bound_shape_errors():
    good = (np.zeros((2, 4)), [1.0], np.zeros((1, 3, 3)), np.ones((1, 3, 3)), np.ones(3))
    with pytest.raises(ValueError, match=r"robot_spheres must have shape \(R, 4\) or \(T, R, 4\)"):
        kernels.body_collision_bound(np.zeros((2, 3)), *good[1:])
    with pytest.raises(ValueError, match=r"means must have shape \(A, H, 3\)"):
        kernels.body_collision_bound(good[0], good[1], np.zeros((3, 3)), *good[3:])
    with pytest.raises(ValueError, match=r"means must have shape \(A, 5, H, 3\)"):
        kernels.body_collision_bound(
            np.zeros((5, 2, 4)), good[1], np.zeros((1, 4, 3, 3)), np.ones((1, 4, 3, 3)), good[4]
        )
    with pytest.raises(ValueError, match=r"weights must have shape \(1,\)"):
        kernels.body_collision_bound(good[0], [0.5, 0.5], *good[2:])
    with pytest.raises(ValueError, match=r"radii must have shape \(3,\) \(one per human sphere\)"):
        kernels.body_collision_bound(*good[:4], np.ones(2))
