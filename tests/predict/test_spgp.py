"""SPGP (FITC with learned hyperparameters): recovery, variance growth, exact-GP limit."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from iamp_jax import kernels
from iamp_jax.predict import SPGP, spgp_predict
from iamp_jax.predict._spgp import KAPPA_MIN


@pytest.fixture(scope="module")
def sine():
    rng = np.random.default_rng(0)
    X = np.sort(rng.uniform(-3, 3, 200))
    Y = np.stack([np.sin(2 * X), 3 * np.cos(X)], 1) + 0.1 * rng.normal(size=(200, 2))
    return X[:, None], Y, SPGP(kernel="se", n_pseudo=20, steps=150).fit(X[:, None], Y)


def test_recovers_function_and_variance_grows_away(sine):
    X, Y, m = sine
    Xs = np.linspace(-5, 5, 101)[:, None]
    mean, var = m.predict(Xs)
    inside = np.abs(Xs[:, 0]) < 2.8
    truth = np.stack([np.sin(2 * Xs[:, 0]), 3 * np.cos(Xs[:, 0])], 1)
    rmse = np.sqrt(np.mean((mean[inside] - truth[inside]) ** 2, axis=0))
    assert np.all(rmse < [0.06, 0.15]), rmse
    assert np.all(var[~inside].mean(0) > 10 * var[inside].mean(0))
    # per-channel variance follows the channel scale (3x amplitude -> ~9x variance)
    ratio = var[:, 1] / var[:, 0]
    assert np.all((ratio > 5) & (ratio < 15))
    assert 0.003 < m.noise_var_ < 0.05  # standardised noise ~ 0.01/var(sin) ~ 0.02


def test_matches_fitc_kernel_and_exact_gp_when_m_equals_n(x64):
    rng = np.random.default_rng(1)
    X = rng.uniform(-2, 2, (15, 1))
    Y = np.sin(X[:, 0]) + 0.05 * rng.normal(size=15)
    m = SPGP(kernel="se", n_pseudo=15, steps=60).fit(X, Y)
    p = m.params_
    amp, ls = float(np.exp(p.log_amp)), float(np.exp(p.log_width))
    nv = m.noise_var_
    xs_mean, xs_scale = float(p.x_mean[0]), float(p.x_scale[0])
    Z = (X - xs_mean) / xs_scale
    Xq = np.linspace(-2.5, 2.5, 9)[:, None]
    Q = (Xq - xs_mean) / xs_scale

    def k(a, b):
        return amp * np.exp(-0.5 * (a - b.T) ** 2 / ls**2)

    ys = (Y - float(p.y_mean[0])) / float(p.y_scale[0])
    Ky = k(Z, Z) + nv * np.eye(15)
    exact_mean = k(Q, Z) @ np.linalg.solve(Ky, ys)
    exact_var = amp - np.sum(k(Q, Z) * np.linalg.solve(Ky, k(Z, Q)).T, 1)
    mean, var = m.predict(Xq)
    sy = float(p.y_scale[0])
    np.testing.assert_allclose(mean[:, 0], exact_mean * sy + float(p.y_mean[0]), atol=2e-3)
    np.testing.assert_allclose(var[:, 0], exact_var * sy**2, atol=2e-3)
    # and the kernels' fitc_predict on the same matrices
    Zu = np.asarray(p.Z, np.float64)
    fm, fv = kernels.fitc_predict(
        k(Zu, Zu), k(Zu, Z), np.full(15, amp), ys, nv, k(Zu, Q), np.full(9, amp)
    )
    np.testing.assert_allclose(mean[:, 0], np.asarray(fm) * sy + float(p.y_mean[0]), atol=2e-3)
    np.testing.assert_allclose(var[:, 0], np.asarray(fv) * sy**2, atol=2e-3)


@pytest.mark.slow
def test_gak_kernel_on_windows():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1, 8)
    phase = rng.uniform(0, 2 * np.pi, 60)
    X = np.sin(2 * np.pi * t[None, :] + phase[:, None])[..., None]  # (60, 8, 1) windows
    Y = np.sin(2 * np.pi * 1.2 + phase)  # the value a bit ahead
    m = SPGP(kernel="gak", n_pseudo=30, steps=40).fit(X[:45], Y[:45])
    mean, var = m.predict(X[45:])
    assert np.sqrt(np.mean((mean[:, 0] - Y[45:]) ** 2)) < 0.5 * np.std(Y)
    assert np.all(var > 0)


def test_predict_is_jittable(sine):
    X, _, m = sine
    a = spgp_predict(m.params_, X[:4].astype(np.float32))
    b = jax.jit(spgp_predict)(m.params_, X[:4].astype(np.float32))
    np.testing.assert_allclose(a[0], b[0], rtol=1e-5)


def test_bad_input(sine):
    X, Y, m = sine
    with pytest.raises(ValueError, match="not fitted"):
        SPGP().predict(X)
    with pytest.raises(ValueError, match="rows but Y has"):
        SPGP(kernel="se").fit(X, Y[:-1])
    bad = Y.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="Y contains NaN"):
        SPGP(kernel="se").fit(X, bad)
    with pytest.raises(ValueError, match="learn_pseudo=True needs kernel='se'"):
        SPGP(kernel="gak", learn_pseudo=True)
    with pytest.raises(ValueError, match="fitted on"):
        m.predict(np.zeros((3, 2)))


def _two_noise_levels(n, seed):
    """One function on two channels with noise sd 0.05 and 0.5 (shared standardised noise
    cannot fit both)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-3, 3, (n, 2))
    f = np.sin(X[:, 0]) + 0.5 * X[:, 1]
    return X, np.stack([f + 0.05 * rng.normal(size=n), f + 0.5 * rng.normal(size=n)], 1)


def test_group_loo_scale_equals_dense_conditioning(x64):
    X, Y = _two_noise_levels(48, 3)
    groups = np.repeat(np.arange(8), 6)
    m = SPGP(kernel="se", n_pseudo=16, steps=60, variance_scale="group_loo")
    m.fit(X, Y, groups=groups)
    p = m.params_
    amp, ls = float(np.exp(p.log_amp)), float(np.exp(p.log_width))
    Xs = (X - np.asarray(p.x_mean, np.float64)) / np.asarray(p.x_scale, np.float64)
    Ys = (Y - Y.mean(0)) / Y.std(0)
    Z = np.asarray(p.Z, np.float64)

    def k(a, b):
        return amp * np.exp(-0.5 * ((a[:, None] - b[None]) ** 2).sum(-1) / ls**2)

    Kuu = k(Z, Z) + 1e-6 * amp * np.eye(len(Z))
    Qff = k(Xs, Z) @ np.linalg.solve(Kuu, k(Z, Xs))
    C = Qff + np.diag(amp - np.diag(Qff) + m.noise_var_)  # the FITC prior of the rows
    z2 = np.zeros_like(Ys)
    for g in range(8):
        b, r = groups == g, groups != g
        mean = C[np.ix_(b, r)] @ np.linalg.solve(C[np.ix_(r, r)], Ys[r])
        cov = C[np.ix_(b, b)] - C[np.ix_(b, r)] @ np.linalg.solve(C[np.ix_(r, r)], C[np.ix_(r, b)])
        z2[b] = (Ys[b] - mean) ** 2 / np.diag(cov)[:, None]
    hardest = max(z2[groups == g].mean() for g in range(8)) / z2.mean()
    assert hardest > 1.0
    np.testing.assert_allclose(m.var_scale_, z2.mean(0) * hardest, rtol=1e-4)
    assert m.var_scale_[0] < 1.0 < 1.5 < m.var_scale_[1]  # the quiet narrows, the noisy widens
    # one row at a time (groups=None): the same fit, leave-one-out from the diagonal
    one = SPGP(kernel="se", n_pseudo=16, steps=60, variance_scale="group_loo").fit(X, Y)
    Ci = np.linalg.inv(C)
    loo = (Ci @ Ys) ** 2 / np.diag(Ci)[:, None]  # r_i^2 / v_i, r = (C^-1 y)_i / (C^-1)_ii
    np.testing.assert_allclose(one.var_scale_, np.maximum(KAPPA_MIN, loo.mean(0)), rtol=1e-4)


def test_group_loo_scale_calibrates_the_noisy_channel_on_new_data():
    X, Y = _two_noise_levels(300, 4)
    Xn, Yn = _two_noise_levels(2000, 5)
    plain = SPGP(kernel="se", n_pseudo=30, steps=100).fit(X, Y)
    scaled = SPGP(kernel="se", n_pseudo=30, steps=100, variance_scale="group_loo").fit(X, Y)
    assert plain.params_.var_scale is None and np.all(plain.var_scale_ == 1)
    m0, v0 = plain.predict(Xn, noise=True)
    m1, v1 = scaled.predict(Xn, noise=True)
    np.testing.assert_allclose(m0, m1, atol=1e-6)  # the mean is untouched
    np.testing.assert_allclose(v1, v0 * scaled.var_scale_, rtol=1e-5)
    inside = lambda m, v: np.mean(np.abs(Yn - m) <= 1.96 * np.sqrt(v), axis=0)  # noqa: E731
    before, after = inside(m0, v0), inside(m1, v1)
    assert before[1] < 0.9  # one shared noise is too narrow for the noisy channel
    assert 0.93 < after[1] < 0.98, after  # 300 rows estimate the scale to about 10 %
    assert before[0] > 0.985  # ... and too wide for the quiet one
    assert 0.93 < after[0] < 0.98, after  # which the scale narrows to nominal


def test_group_loo_needs_two_groups(sine):
    X, Y, _ = sine
    with pytest.raises(ValueError, match="variance_scale must be"):
        SPGP(variance_scale="cv")
    with pytest.raises(ValueError, match="groups must have shape"):
        SPGP(kernel="se", variance_scale="group_loo").fit(X, Y, groups=np.zeros(3))
    with pytest.raises(ValueError, match="at least two groups"):
        SPGP(kernel="se", variance_scale="group_loo").fit(X, Y, groups=np.zeros(len(X)))
