"""DTW against tslearn and dtaidistance (docs/design.md §7), plus transform tests."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tslearn.metrics as tm
from dtaidistance import dtw_ndim

from iamp_jax import kernels
from iamp_jax.kernels._rows import ROW_MAX, TILE


def count_eqns(jaxpr) -> int:
    """Equations of a jaxpr, those of its sub-jaxprs (scan and cond bodies) included."""
    total = 0
    for eqn in jaxpr.eqns:
        total += 1
        for sub in jax.core.jaxprs_in_params(eqn.params):
            total += count_eqns(sub)
    return total


def test_published_vectors():
    # tslearn's documented examples.
    assert float(kernels.dtw([[1.0], [2.0], [3.0]], [[1.0], [2.0], [2.0], [3.0]])) == 0.0
    np.testing.assert_allclose(
        float(kernels.dtw([[1.0], [2.0], [3.0]], [[1.0], [2.0], [2.0], [3.0], [4.0]])), 1.0
    )


@pytest.mark.parametrize("n,m,d", [(1, 1, 1), (1, 7, 2), (12, 17, 3), (15, 15, 30), (40, 9, 5)])
def test_pair_matches_oracles(x64, rng, n, m, d):
    x, y = rng.normal(size=(n, d)), rng.normal(size=(m, d))
    ours = float(kernels.dtw(x, y))
    np.testing.assert_allclose(ours, tm.dtw(x, y), rtol=1e-10)
    np.testing.assert_allclose(ours, dtw_ndim.distance(x, y), rtol=1e-10)


def test_matrix_matches_tslearn_float32(rng):
    X = rng.normal(size=(7, 11, 4)) + 1.5  # offset exercises the centring
    Y = rng.normal(size=(5, 14, 4)) + 1.5
    ours = np.asarray(kernels.dtw_matrix(X.astype(np.float32), Y.astype(np.float32)))
    assert ours.dtype == np.float32
    np.testing.assert_allclose(ours, tm.cdist_dtw(X, Y), rtol=2e-5)


def test_self_matrix_matches_dtaidistance(x64, rng):
    X = rng.normal(size=(9, 15, 30))
    ours = np.asarray(kernels.dtw_matrix(X, X))
    ref = dtw_ndim.distance_matrix_fast(X)
    iu = np.triu_indices(9, 1)
    np.testing.assert_allclose(ours[iu], ref[iu], rtol=1e-10)
    np.testing.assert_allclose(np.diag(ours), 0.0, atol=1e-6)
    np.testing.assert_allclose(ours, ours.T, rtol=1e-12)


@pytest.mark.parametrize("n,m,radius", [(10, 10, 0), (10, 10, 2), (8, 13, 1), (13, 8, 3)])
def test_sakoe_chiba_matches_tslearn(x64, rng, n, m, radius):
    x, y = rng.normal(size=(n, 2)), rng.normal(size=(m, 2))
    ref = tm.dtw(x, y, global_constraint="sakoe_chiba", sakoe_chiba_radius=radius)
    np.testing.assert_allclose(float(kernels.dtw(x, y, sakoe_chiba_radius=radius)), ref, rtol=1e-10)


def test_ragged_lengths_match_nan_padded_tslearn(x64, rng):
    lx, ly = np.array([5, 12, 9]), np.array([3, 10, 12, 7])
    X = rng.normal(size=(3, 12, 2))
    Y = rng.normal(size=(4, 12, 2))
    Xn, Yn = X.copy(), Y.copy()
    for a, length in enumerate(lx):
        Xn[a, length:] = np.nan
    for b, length in enumerate(ly):
        Yn[b, length:] = np.nan
    ours = kernels.dtw_matrix(X, Y, x_lengths=lx, y_lengths=ly)
    np.testing.assert_allclose(np.asarray(ours), tm.cdist_dtw(Xn, Yn), rtol=1e-10)


def test_long_series_and_fixed_compile_size(x64, rng):
    # Real datasets have T = 150 or more: the traced programme must not grow with T.
    x, y = rng.normal(size=(300, 2)), rng.normal(size=(280, 2))
    np.testing.assert_allclose(float(kernels.dtw(x, y)), tm.dtw(x, y), rtol=1e-10)

    def n_eqns(T):  # equations of the traced programme, sub-programmes included
        X = jnp.zeros((2, T, 3))
        return count_eqns(jax.make_jaxpr(kernels.dtw_matrix)(X, X).jaxpr)

    # Short series run row by row (one operation per column, up to ROW_MAX frames);
    # longer ones over anti-diagonals, whose programme does not grow with T.
    assert n_eqns(ROW_MAX + 1) == n_eqns(200)
    assert n_eqns(20) < n_eqns(ROW_MAX)


def test_jit_equals_eager_and_vmap_equals_loop(rng):
    X = rng.normal(size=(4, 9, 3)).astype(np.float32)
    Y = rng.normal(size=(6, 9, 3)).astype(np.float32)
    eager = kernels.dtw_matrix(X, Y)
    np.testing.assert_allclose(jax.jit(kernels.dtw_matrix)(X, Y), eager, rtol=1e-6)
    vm = jax.vmap(jax.vmap(kernels.dtw, (None, 0)), (0, None))(X, Y)
    np.testing.assert_allclose(vm, eager, rtol=1e-5)
    loop = np.array([[float(kernels.dtw(x, y)) for y in Y] for x in X])
    np.testing.assert_allclose(loop, eager, rtol=1e-5)


def test_gradient_matches_finite_differences(x64, rng):
    x, y = rng.normal(size=(6, 2)), rng.normal(size=(8, 2))
    g = np.asarray(jax.grad(kernels.dtw)(x, y))
    eps = 1e-6
    fd = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = eps
        fd[idx] = (float(kernels.dtw(x + e, y)) - float(kernels.dtw(x - e, y))) / (2 * eps)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_gradient_is_finite_at_zero_distance(rng):
    x = rng.normal(size=(5, 3)).astype(np.float32)
    g = jax.grad(kernels.dtw)(x, x)
    assert np.all(np.isfinite(g))


def test_float64_kept_under_x64(x64, rng):
    assert kernels.dtw(rng.normal(size=(3, 2)), rng.normal(size=(4, 2))).dtype == jnp.float64


def test_bad_input_errors(rng):
    with pytest.raises(ValueError, match=r"shape \(n, d\)"):
        kernels.dtw(np.zeros(5), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="same number of dimensions"):
        kernels.dtw_matrix(np.zeros((2, 5, 3)), np.zeros((2, 5, 2)))
    bad = rng.normal(size=(2, 5, 3))
    bad[0, 1, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        kernels.dtw_matrix(bad, bad)
    with pytest.raises(ValueError, match="x_lengths must lie"):
        kernels.dtw_matrix(np.zeros((2, 5, 1)), np.zeros((1, 5, 1)), x_lengths=[0, 6])
    with pytest.raises(ValueError, match="sakoe_chiba_radius must be >= 0"):
        kernels.dtw(np.zeros((3, 1)), np.zeros((3, 1)), sakoe_chiba_radius=-1)


@pytest.mark.parametrize("A,B", [(TILE + 13, TILE - 1), (2 * TILE + 1, 3)])
def test_tiles_and_self_matrix_match_dtaidistance(rng, A, B):
    # Several tiles with ragged edges; the self matrix computes only the upper tiles.
    X = rng.normal(size=(A, 15, 6))
    Y = rng.normal(size=(B, 11, 6))
    cross = np.asarray(kernels.dtw_matrix(X.astype(np.float32), Y.astype(np.float32)))
    np.testing.assert_allclose(cross, tm.cdist_dtw(X, Y), rtol=1e-5)
    self_ = np.asarray(kernels.dtw_matrix(X.astype(np.float32)))
    np.testing.assert_allclose(self_, dtw_ndim.distance_matrix(X, compact=False), rtol=1e-5,
                               atol=1e-6)  # fmt: skip
    assert np.all(np.diag(self_) == 0.0)
    np.testing.assert_array_equal(self_, self_.T)


def test_self_matrix_with_lengths_and_band(x64, rng):
    X = rng.normal(size=(7, 10, 2))
    lx = np.array([10, 4, 7, 1, 9, 10, 6])
    ours = np.asarray(kernels.dtw_matrix(X, x_lengths=lx))
    want = [[tm.dtw(X[a, : lx[a]], X[b, : lx[b]]) for b in range(7)] for a in range(7)]
    np.testing.assert_allclose(ours, want, rtol=1e-10, atol=1e-12)
    band = np.asarray(kernels.dtw_matrix(X, sakoe_chiba_radius=1))
    want = tm.cdist_dtw(X, global_constraint="sakoe_chiba", sakoe_chiba_radius=1)
    np.testing.assert_allclose(band, want, rtol=1e-10)
    with pytest.raises(ValueError, match="y_lengths needs Y"):
        kernels.dtw_matrix(X, y_lengths=lx)
