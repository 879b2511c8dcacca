"""FITC against dense numpy equations, Snelson's data (GPflow reference), and exact GPs."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import DATA
from iamp_jax import kernels


def se(a, b, ls=1.0, var=1.0):
    return var * np.exp(-0.5 * (a[:, None] - b[None, :]) ** 2 / ls**2)


def dense_fitc(Kuu, Kuf, kff, y, nv, Kus, kss, jitter=1e-6):
    """The FITC equations with explicit inverses (Snelson & Ghahramani 2006), float64."""
    Kuu = Kuu + jitter * np.mean(np.diag(Kuu)) * np.eye(len(Kuu))
    Kuu_inv = np.linalg.inv(Kuu)
    Qff = Kuf.T @ Kuu_inv @ Kuf
    lam = kff - np.diag(Qff) + nv
    Kfitc = Qff + np.diag(lam)
    y2 = y.reshape(len(y), -1)
    sign, logdet = np.linalg.slogdet(Kfitc)
    assert sign > 0
    lml = sum(
        -0.5 * c @ np.linalg.solve(Kfitc, c) - 0.5 * logdet - 0.5 * len(c) * np.log(2 * np.pi)
        for c in y2.T
    )
    Sigma = np.linalg.inv(Kuu + Kuf @ np.diag(1 / lam) @ Kuf.T)
    mean = Kus.T @ Sigma @ Kuf @ (y2 / lam[:, None])
    var = kss - np.diag(Kus.T @ Kuu_inv @ Kus) + np.diag(Kus.T @ Sigma @ Kus)
    return lml, mean, var


@pytest.fixture
def problem(rng):
    N, M, S = 40, 8, 13
    X = np.sort(rng.uniform(-3, 3, N))
    Z = np.linspace(-3, 3, M)
    Xs = np.linspace(-4, 4, S)
    y = np.stack([np.sin(X), np.cos(2 * X)], 1) + 0.1 * rng.normal(size=(N, 2))
    return dict(
        Kuu=se(Z, Z, 0.8, 1.3),
        Kuf=se(Z, X, 0.8, 1.3),
        kff=np.full(N, 1.3),
        y=y,
        nv=0.05,
        Kus=se(Z, Xs, 0.8, 1.3),
        kss=np.full(S, 1.3),
    )


def test_matches_dense_equations(x64, problem):
    p = problem
    lml_ref, mean_ref, var_ref = dense_fitc(**p)
    lml = kernels.fitc_log_marginal_likelihood(p["Kuu"], p["Kuf"], p["kff"], p["y"], p["nv"])
    mean, var = kernels.fitc_predict(
        p["Kuu"], p["Kuf"], p["kff"], p["y"], p["nv"], p["Kus"], p["kss"], jitter=1e-6
    )
    np.testing.assert_allclose(float(lml), lml_ref, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(mean), mean_ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.asarray(var), var_ref, rtol=1e-7, atol=1e-9)


def test_multi_output_equals_per_column(x64, problem):
    p = problem
    args = (p["Kuu"], p["Kuf"], p["kff"])
    both = kernels.fitc_log_marginal_likelihood(*args, p["y"], p["nv"])
    cols = sum(kernels.fitc_log_marginal_likelihood(*args, p["y"][:, c], p["nv"]) for c in range(2))
    np.testing.assert_allclose(float(both), float(cols), rtol=1e-12)
    mean, var = kernels.fitc_predict(*args, p["y"], p["nv"], p["Kus"], p["kss"])
    mean0, var0 = kernels.fitc_predict(*args, p["y"][:, 0], p["nv"], p["Kus"], p["kss"])
    assert mean.shape == (13, 2) and mean0.shape == (13,) and var.shape == (13,)
    np.testing.assert_allclose(mean[:, 0], mean0, rtol=1e-12)
    np.testing.assert_allclose(var, var0, rtol=1e-12)


def test_snelson_gpflow_reference(x64):
    snelson = DATA / "snelson"  # Snelson & Ghahramani's toy set (tests/data/README.md)
    X = np.loadtxt(snelson / "snelson_train_inputs.dat")
    Y = np.loadtxt(snelson / "snelson_train_outputs.dat")
    Xs = np.loadtxt(snelson / "snelson_test_inputs.dat")
    assert len(X) == 200 and len(Xs) == 301
    Z = np.linspace(X.min(), X.max(), 15)
    lml = kernels.fitc_log_marginal_likelihood(
        se(Z, Z), se(Z, X), np.ones(200), Y, 0.1, jitter=1e-6
    )
    np.testing.assert_allclose(float(lml), -88.52148756, atol=1e-7)
    mean, var = kernels.fitc_predict(
        se(Z, Z), se(Z, X), np.ones(200), Y, 0.1, se(Z, Xs), np.ones(301)
    )
    assert np.all(np.isfinite(mean)) and np.all(var > 0)


def test_exact_gp_when_pseudo_inputs_are_the_data(x64, rng):
    N = 12
    X = rng.uniform(-2, 2, N)
    y = np.sin(X) + 0.1 * rng.normal(size=N)
    Xs = np.linspace(-3, 3, 7)
    K = se(X, X)
    nv = 0.04
    Ky = K + nv * np.eye(N)
    exact_mean = se(Xs, X) @ np.linalg.solve(Ky, y)
    exact_var = 1.0 - np.sum(se(Xs, X) * np.linalg.solve(Ky, se(X, Xs)).T, 1)
    sign, logdet = np.linalg.slogdet(Ky)
    exact_lml = -0.5 * y @ np.linalg.solve(Ky, y) - 0.5 * logdet - 0.5 * N * np.log(2 * np.pi)
    lml = kernels.fitc_log_marginal_likelihood(K, K, np.ones(N), y, nv, jitter=1e-10)
    mean, var = kernels.fitc_predict(K, K, np.ones(N), y, nv, se(X, Xs), np.ones(7), jitter=1e-10)
    np.testing.assert_allclose(float(lml), exact_lml, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(mean), exact_mean, atol=1e-6)
    np.testing.assert_allclose(np.asarray(var), exact_var, atol=1e-6)


def test_gradients_wrt_every_input_match_fd(x64, problem):
    p = problem
    names = ["Kuu", "Kuf", "kff", "y", "nv"]

    def f(*a):
        return kernels.fitc_log_marginal_likelihood(*a)

    args = [jnp.asarray(p[k]) for k in names]
    grads = jax.grad(f, argnums=tuple(range(5)))(*args)
    for i, (a, g) in enumerate(zip(args, grads)):
        assert np.all(np.isfinite(g)), names[i]
        d = np.asarray(jax.random.normal(jax.random.PRNGKey(i), a.shape))
        if names[i] == "Kuu":
            d = d + d.T  # stay symmetric
        eps = 1e-6
        up = [x if j != i else x + eps * d for j, x in enumerate(args)]
        dn = [x if j != i else x - eps * d for j, x in enumerate(args)]
        fd = (float(f(*up)) - float(f(*dn))) / (2 * eps)
        np.testing.assert_allclose(float(jnp.sum(g * d)), fd, rtol=1e-5, atol=1e-6)
    # and the predictive mean w.r.t. the test covariances
    gm = jax.grad(lambda kus: jnp.sum(kernels.fitc_predict(*args, kus, p["kss"])[0]))(p["Kus"])
    assert np.all(np.isfinite(gm))


def test_float32_and_jit(problem):
    p = {
        k: (np.asarray(v, np.float32) if isinstance(v, np.ndarray) else v)
        for k, v in problem.items()
    }
    f = jax.jit(kernels.fitc_predict)
    mean, var = f(p["Kuu"], p["Kuf"], p["kff"], p["y"], p["nv"], p["Kus"], p["kss"])
    assert mean.dtype == jnp.float32
    with jax.enable_x64(True):
        mref, vref = kernels.fitc_predict(
            *(problem[k] for k in ["Kuu", "Kuf", "kff", "y", "nv", "Kus", "kss"])
        )
    np.testing.assert_allclose(mean, mref, atol=2e-3)
    np.testing.assert_allclose(var, vref, atol=2e-3)


def test_shape_errors(problem):
    p = problem
    with pytest.raises(ValueError, match="K_uf must have shape"):
        kernels.fitc_log_marginal_likelihood(p["Kuu"], p["Kuf"][:-1], p["kff"], p["y"], p["nv"])
    with pytest.raises(ValueError, match="kdiag_ff must have shape"):
        kernels.fitc_log_marginal_likelihood(p["Kuu"], p["Kuf"], p["kff"][:-1], p["y"], p["nv"])
    with pytest.raises(ValueError, match="y must have shape"):
        kernels.fitc_log_marginal_likelihood(p["Kuu"], p["Kuf"], p["kff"], p["y"][:-1], p["nv"])
    with pytest.raises(ValueError, match="K_uu must be square"):
        kernels.fitc_log_marginal_likelihood(p["Kuu"][:-1], p["Kuf"], p["kff"], p["y"], p["nv"])
    with pytest.raises(ValueError, match="noise_var must be > 0"):
        kernels.fitc_log_marginal_likelihood(p["Kuu"], p["Kuf"], p["kff"], p["y"], 0.0)
    with pytest.raises(ValueError, match="K_us must have shape"):
        kernels.fitc_predict(p["Kuu"], p["Kuf"], p["kff"], p["y"], p["nv"], p["Kus"][:-1], p["kss"])
    with pytest.raises(ValueError, match="kdiag_ss must have shape"):
        kernels.fitc_predict(p["Kuu"], p["Kuf"], p["kff"], p["y"], p["nv"], p["Kus"], p["kss"][:-1])


def test_nan_input_error(problem):
    p = problem
    y = p["y"].copy()
    y[3, 1] = np.nan
    with pytest.raises(ValueError, match="y contains NaN"):
        kernels.fitc_log_marginal_likelihood(p["Kuu"], p["Kuf"], p["kff"], y, p["nv"])
