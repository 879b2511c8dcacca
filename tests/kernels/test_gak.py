"""Global alignment kernel against tslearn (docs/design.md §7); PSD and log-domain stability."""

from __future__ import annotations

import jax
import numpy as np
import pytest
import tslearn.metrics as tm
from hypothesis import given, settings
from hypothesis import strategies as st

from iamp_jax import kernels
from iamp_jax.kernels import _rows
from iamp_jax.kernels._rows import TILE


def test_published_vectors():
    # tslearn's documented examples: 0.839..., 0.273...
    np.testing.assert_allclose(
        float(kernels.gak([[1.0], [2.0], [3.0]], [[1.0], [2.0], [2.0], [3.0]], 2.0)),
        tm.gak([1, 2, 3], [1.0, 2.0, 2.0, 3.0], sigma=2.0),
        rtol=1e-6,
    )
    assert (
        abs(float(kernels.gak([[1.0], [2.0], [3.0]], [[1.0], [2.0], [2.0], [3.0]], 2.0)) - 0.839)
        < 1e-3
    )
    assert (
        abs(float(kernels.gak([[1.0], [2.0], [3.0]], [[1.0], [2.0], [2.0], [3.0], [4.0]])) - 0.273)
        < 1e-3
    )


@pytest.mark.parametrize("sigma", [0.5, 2.0, 8.0])
def test_matrix_matches_tslearn(x64, rng, sigma):
    X = rng.normal(size=(6, 10, 3))
    Y = rng.normal(size=(4, 13, 3))
    np.testing.assert_allclose(
        np.asarray(kernels.gak_matrix(X, Y, sigma)), tm.cdist_gak(X, Y, sigma=sigma), rtol=1e-9
    )


def test_pair_matches_tslearn_float32(rng):
    x, y = rng.normal(size=(15, 30)), rng.normal(size=(12, 30))
    np.testing.assert_allclose(
        float(kernels.gak(x.astype(np.float32), y.astype(np.float32), 8.0)),
        tm.gak(x, y, sigma=8.0),
        rtol=1e-4,
    )


def test_ragged_lengths_match_tslearn(x64, rng):
    X = rng.normal(size=(3, 9, 2))
    lx = np.array([4, 9, 6])
    Xn = X.copy()
    for a, length in enumerate(lx):
        Xn[a, length:] = np.nan
    ours = kernels.gak_matrix(X, X, 1.5, x_lengths=lx, y_lengths=lx)
    np.testing.assert_allclose(np.asarray(ours), tm.cdist_gak(Xn, sigma=1.5), rtol=1e-9)


def test_long_windows_do_not_underflow(rng):
    # float32 and T = 600: the linear-domain recursion would underflow/overflow.
    X = rng.normal(size=(3, 600, 3)).astype(np.float32)
    log_g = np.asarray(kernels.log_gak_matrix(X, X, 1.0))
    assert np.all(np.isfinite(log_g))
    np.testing.assert_allclose(np.diag(log_g), 0.0, atol=1e-3)
    assert np.all(log_g <= 1e-3)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_series=st.integers(2, 12),
    length=st.integers(1, 12),
    sigma=st.floats(0.3, 5.0),
)
def test_gram_is_psd(seed, n_series, length, sigma):
    X = np.random.default_rng(seed).normal(size=(n_series, length, 2))
    with jax.enable_x64(True):
        G = np.asarray(kernels.gak_matrix(X, X, sigma))
    np.testing.assert_allclose(G, G.T, atol=1e-12)
    assert np.linalg.eigvalsh(G).min() >= -1e-9
    assert np.all((G >= 0) & (G <= 1 + 1e-12))


@pytest.mark.slow
def test_gradient_finite_and_matches_fd(x64, rng):
    x, y = rng.normal(size=(5, 2)), rng.normal(size=(6, 2))
    g = np.asarray(jax.grad(kernels.gak)(x, y, 1.3))
    eps = 1e-6
    e = np.zeros_like(x)
    e[2, 1] = eps
    fd = (float(kernels.gak(x + e, y, 1.3)) - float(kernels.gak(x - e, y, 1.3))) / (2 * eps)
    np.testing.assert_allclose(g[2, 1], fd, rtol=1e-5)
    gs = jax.grad(lambda s: kernels.gak(x, y, s))(1.3)
    assert np.isfinite(gs)


def test_jit_and_vmap(rng):
    X = rng.normal(size=(3, 8, 2)).astype(np.float32)
    ref = kernels.gak_matrix(X, X, 2.0)
    np.testing.assert_allclose(jax.jit(kernels.gak_matrix)(X, X, 2.0), ref, rtol=1e-6)
    vm = jax.vmap(jax.vmap(kernels.gak, (None, 0, None)), (0, None, None))(X, X, 2.0)
    np.testing.assert_allclose(vm, ref, rtol=1e-5)


def test_bad_sigma():
    with pytest.raises(ValueError, match="sigma must be > 0"):
        kernels.gak(np.zeros((3, 1)), np.zeros((3, 1)), 0.0)


def test_sigma_heuristic_matches_tslearn_definition(rng):
    X = rng.normal(size=(20, 15, 3))
    ours = kernels.gak_sigma(X, n_samples=500, seed=1)
    ref = tm.sigma_gak(X, n_samples=500, random_state=1)
    # Different random draws of frames; the medians agree closely for 500 samples.
    np.testing.assert_allclose(ours, ref, rtol=0.05)
    with pytest.raises(ValueError, match=r"shape \(A, n, d\)"):
        kernels.gak_sigma(np.zeros((3, 4)))


def _log_gak_reference(x, y, sigma):
    """float64 log-domain GAK recursion (Cuturi), independent of the library's engines."""
    d2 = ((x[:, None, :] - y[None, :, :]) ** 2).sum(-1)
    a = d2 / (2 * sigma**2)
    c = a + np.log(2.0 - np.exp(-a))  # -log of the local kernel
    n, m = c.shape
    V = np.full((n + 1, m + 1), np.inf)
    V[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            prev = np.array([V[i - 1, j], V[i, j - 1], V[i - 1, j - 1]])
            lo = prev.min()
            V[i, j] = c[i - 1, j - 1] + lo - np.log(np.exp(lo - prev).sum())
    return -V[n, m]


@pytest.mark.parametrize("A,B", [(TILE + 13, TILE - 1), (2 * TILE + 1, 3)])
def test_tiles_and_self_gram_match_tslearn(rng, A, B):
    X = rng.normal(size=(A, 15, 6))
    Y = rng.normal(size=(B, 11, 6))
    f32 = lambda Z: Z.astype(np.float32)  # noqa: E731
    cross = np.asarray(kernels.gak_matrix(f32(X), f32(Y), 3.0))
    np.testing.assert_allclose(cross, tm.cdist_gak(X, Y, sigma=3.0), rtol=2e-4, atol=1e-7)
    self_ = np.asarray(kernels.gak_matrix(f32(X), sigma=3.0))
    np.testing.assert_allclose(self_, tm.cdist_gak(X, sigma=3.0), rtol=2e-4, atol=1e-7)
    np.testing.assert_array_equal(np.diag(self_), 1.0)
    np.testing.assert_array_equal(self_, self_.T)


def test_small_bandwidth_takes_the_exact_log_domain_fallback(rng):
    # At sigma = 0.3 the linear-domain values of far pairs fall far below float32's range;
    # those tiles are recomputed in the log domain, so the log kernel stays exact.
    X = rng.normal(size=(5, 12, 3))
    Y = rng.normal(size=(4, 10, 3))
    sigma = 0.3
    want = np.array([[_log_gak_reference(x, y, sigma) for y in Y] for x in X])
    assert want.min() < np.log(1e-38) - 50  # far outside float32 in the linear domain
    Xf, Yf = X.astype(np.float32), Y.astype(np.float32)
    got = np.asarray(kernels.log_gak_matrix(Xf, Yf, sigma, normalize=False))
    np.testing.assert_allclose(got, want, rtol=1e-5)
    # The linear sweep itself reports that it left the trusted range.
    g = np.einsum("nd,md->nm", Xf[0], Yf[0])[:, None, :, None]
    xx = (Xf[0] ** 2).sum(-1)[:, None, None, None]
    yy = (Yf[0] ** 2).sum(-1)[None, :, None]
    _, ok = _rows._sweep(g, xx, yy, soft=True, sigma=sigma, mask=None, x_valid=None, y_valid=None)
    assert not bool(ok)
    # And at a usual bandwidth it does not.
    _, ok = _rows._sweep(g, xx, yy, soft=True, sigma=8.0, mask=None, x_valid=None, y_valid=None)
    assert bool(ok)


def test_row_engine_matches_the_reference_in_float32(rng):
    X = rng.normal(size=(6, 15, 4))
    Y = rng.normal(size=(3, 9, 4))
    want = np.array([[_log_gak_reference(x, y, 2.0) for y in Y] for x in X])
    got = kernels.log_gak_matrix(X.astype(np.float32), Y.astype(np.float32), 2.0, normalize=False)
    np.testing.assert_allclose(np.asarray(got), want, rtol=2e-6)


def test_gradient_through_the_self_gram(x64, rng):
    X = rng.normal(size=(3, 7, 2))

    def f(X):
        return kernels.gak_matrix(X, sigma=1.7).sum()

    g = np.asarray(jax.grad(f)(X))
    e = np.zeros_like(X)
    e[1, 3, 0] = 1e-6
    fd = (float(f(X + e)) - float(f(X - e))) / 2e-6
    np.testing.assert_allclose(g[1, 3, 0], fd, rtol=1e-5)


def test_precomputed_normalisers(rng):
    X = rng.normal(size=(4, 9, 3)).astype(np.float32)
    Y = rng.normal(size=(5, 7, 3)).astype(np.float32)
    norms = kernels.log_gak_self(Y, 2.0)
    cross = kernels.log_gak_matrix(Y, None, 2.0, normalize=False)
    np.testing.assert_allclose(np.asarray(norms), np.diag(np.asarray(cross)), rtol=1e-5)
    np.testing.assert_allclose(
        np.asarray(kernels.gak_matrix(X, Y, 2.0, y_log_self=norms)),
        np.asarray(kernels.gak_matrix(X, Y, 2.0)),
        rtol=1e-5,
    )
    with pytest.raises(ValueError, match="y_log_self must have shape"):
        kernels.gak_matrix(X, Y, 2.0, y_log_self=norms[:3])
