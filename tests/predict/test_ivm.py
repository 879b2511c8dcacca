"""Import vector machine on real human-motion data from the sktime wheel (docs/design.md §7)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from sklearn.svm import SVC

from helpers import sktime_dataset
from iamp_jax import kernels
from iamp_jax.predict import IVM, ivm_predict_proba


@pytest.fixture(scope="module")
def gunpoint():
    return sktime_dataset("GunPoint")


@pytest.fixture(scope="module")
def fitted(gunpoint):
    Xtr, ytr, _, _ = gunpoint
    return IVM().fit(Xtr, ytr)  # sigma and lam by cross-validation


@pytest.mark.slow
def test_gunpoint_accuracy_beats_1nn_dtw_and_matches_svc(gunpoint, fitted):
    Xtr, ytr, Xte, yte = gunpoint
    acc = np.mean(fitted.predict(Xte) == yte)
    assert acc >= 0.95  # 1-NN DTW: 0.907
    # sklearn SVC on the same precomputed Gram (same standardisation, sigma and weight)
    m, s = fitted.params_.mean, fitted.params_.scale
    Ztr, Zte = (Xtr - np.asarray(m)) / np.asarray(s), (Xte - np.asarray(m)) / np.asarray(s)
    w, s_now = float(fitted.params_.now_weight), float(fitted.params_.now_sigma)
    k = fitted.params_.now_frames

    def se_now(A, B):  # the current-pose term of the fitted kernel
        a, b = A[:, -k:].mean(1).reshape(len(A), -1), B[:, -k:].mean(1).reshape(len(B), -1)
        return np.exp(-(((a[:, None] - b[None]) ** 2).sum(-1)) / (2 * s_now**2))

    with jax.enable_x64(True):
        gak = lambda A, B: np.asarray(kernels.gak_matrix(A, B, fitted.sigma_))  # noqa: E731
        Ktr = (1 - w) * gak(Ztr, Ztr) + w * se_now(Ztr, Ztr)
        Kte = (1 - w) * gak(Zte, Ztr) + w * se_now(Zte, Ztr)
    svc = max(
        np.mean(SVC(kernel="precomputed", C=c).fit(Ktr, ytr).predict(Kte) == yte)
        for c in (0.1, 1.0, 10.0, 100.0)
    )
    assert acc >= svc - 0.03, (acc, svc)
    # the import set is a strict subset of the training set
    assert 0 < len(fitted.import_indices_) < len(Xtr)
    assert len(set(fitted.import_indices_.tolist())) == len(fitted.import_indices_)


def test_probabilities_are_calibrated(gunpoint, fitted):
    _, ytr, Xte, yte = gunpoint
    P = fitted.predict_proba(Xte)
    np.testing.assert_allclose(P.sum(1), 1.0, rtol=1e-5)
    y = np.searchsorted(fitted.classes_, yte)
    ll = -np.mean(np.log(P[np.arange(len(y)), y] + 1e-12))
    prior = np.bincount(np.searchsorted(fitted.classes_, ytr)) / len(ytr)
    ll_const = -np.mean(np.log(prior[y]))
    assert ll < ll_const
    # the greedy objective decreases
    assert np.all(np.diff(fitted.objective_) <= 1e-9)


def test_multiclass_basic_motions():
    Xtr, ytr, Xte, yte = sktime_dataset("BasicMotions")  # 4 classes, 6-D motion sensors
    m = IVM(sigma=None, lam=1e-4, max_import=40).fit(Xtr, ytr)
    assert len(m.classes_) == 4
    assert np.mean(m.predict(Xte) == yte) >= 0.9


def test_predict_function_is_jittable(gunpoint, fitted):
    X = gunpoint[2][:5].astype(np.float32)
    eager = ivm_predict_proba(fitted.params_, X)
    jitted = jax.jit(ivm_predict_proba)(fitted.params_, X)
    # float32, op by op against one fused program: the sums round differently
    np.testing.assert_allclose(jitted, eager, rtol=1e-5, atol=1e-5)


def test_dtw_kernel_option_warns_on_non_psd_gram(gunpoint):
    Xtr, ytr, _, _ = gunpoint
    # exp(-(DTW/s)^2) at s = the median DTW distance has 16 negative eigenvalues here
    with pytest.warns(UserWarning, match="negative eigenvalues"):
        m = IVM(kernel="dtw", sigma=3.4, lam=1e-3, max_import=10).fit(Xtr, ytr)
    assert m.predict(Xtr[:3]).shape == (3,)


def test_bad_input(gunpoint):
    Xtr, ytr, _, _ = gunpoint
    with pytest.raises(ValueError, match="not fitted"):
        IVM().predict(Xtr)
    with pytest.raises(ValueError, match="at least two classes"):
        IVM(sigma=1.0, lam=1e-3).fit(Xtr[:5], np.zeros(5))
    bad = Xtr[:6].copy()
    bad[0, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        IVM(sigma=1.0, lam=1e-3).fit(bad, ytr[:6])
    with pytest.raises(ValueError, match=r"y must have shape \(6,\)"):
        IVM(sigma=1.0, lam=1e-3).fit(Xtr[:6], ytr[:5])
    with pytest.raises(ValueError, match="kernel must be"):
        IVM(kernel="rbf")
    for steps in (0, 2.0):
        with pytest.raises(ValueError, match="refit_steps must be an int >= 1"):
            IVM(refit_steps=steps)
    m = IVM(sigma=5.0, lam=1e-3, max_import=5).fit(Xtr[:20], ytr[:20])
    with pytest.raises(ValueError, match="dimensions"):
        m.predict(np.zeros((2, 150, 3)))


def test_selection_falls_back_when_no_fold_can_score():
    # each subject performs one class only: every subject fold lacks a class in training
    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, 8, 2)).astype(np.float32)
    y = np.repeat([0, 1, 2], 10)
    X += y[:, None, None] * 0.8
    with pytest.warns(UserWarning, match="not validated"):
        clf = IVM(max_import=10).fit(X, y, groups=y)
    assert clf.selection_ is None and clf.sigma_ > 0
    assert np.mean(clf.predict(X) == y) > 0.9


def test_now_vectors_average_the_last_valid_frames():
    from iamp_jax.predict import now_vectors

    rng = np.random.default_rng(1)
    Z = rng.normal(size=(4, 9, 3))
    L = np.array([9, 5, 2, 1])
    got = np.asarray(now_vectors(Z, L, 3))
    want = [Z[i, max(0, n - 3) : n].mean(0) for i, n in enumerate(L)]
    np.testing.assert_allclose(got, want, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(now_vectors(Z, None, 1)), Z[:, -1], rtol=1e-6)


def _late_evidence(n, rng):
    """Series whose class shows only in the last frame; the earlier frames are noise."""
    y = rng.integers(0, 3, n)
    X = rng.normal(0.0, 1.0, size=(n, 12, 2))
    X[:, -1] = 0.7 * np.stack([np.cos(2.1 * y), np.sin(2.1 * y)], 1)
    X[:, -1] += rng.normal(0.0, 0.3, size=(n, 2))
    return X.astype(np.float32), y


@pytest.mark.slow
def test_current_pose_term_is_chosen_when_the_last_frame_carries_the_class():
    rng = np.random.default_rng(0)
    Xtr, ytr = _late_evidence(90, rng)
    Xte, yte = _late_evidence(90, rng)
    series_only = IVM(max_import=30, now_grid=(0.0,)).fit(Xtr, ytr)
    chosen = IVM(max_import=30).fit(Xtr, ytr)
    assert chosen.now_weight_ > 0.0
    acc_series = np.mean(series_only.predict(Xte) == yte)
    acc_chosen = np.mean(chosen.predict(Xte) == yte)
    assert acc_chosen >= acc_series + 0.08, (acc_chosen, acc_series)  # measured 0.96 vs 0.84


def test_pure_current_pose_kernel_ignores_earlier_frames():
    rng = np.random.default_rng(2)
    Xtr, ytr = _late_evidence(40, rng)
    clf = IVM(sigma=2.0, lam=1e-3, now_weight=1.0, max_import=10).fit(Xtr, ytr)
    X = Xtr[:6].copy()
    Y = X.copy()
    Y[:, :-1] += rng.normal(size=Y[:, :-1].shape).astype(np.float32)
    np.testing.assert_allclose(clf.predict_proba(X), clf.predict_proba(Y), atol=1e-6)
    # with the current-pose vector on channel 0 only, channel 1 is ignored everywhere
    only0 = IVM(sigma=2.0, lam=1e-3, now_weight=1.0, now_channels=[0], max_import=10)
    only0.fit(Xtr, ytr)
    W = X.copy()
    W[..., 1] += 3.0 * rng.normal(size=W[..., 1].shape).astype(np.float32)
    np.testing.assert_allclose(only0.predict_proba(X), only0.predict_proba(W), atol=1e-6)
    with pytest.raises(ValueError, match="now_channels"):
        IVM(sigma=2.0, lam=1e-3, now_channels=[5]).fit(Xtr, ytr)
    with pytest.raises(ValueError, match="now_weight"):
        IVM(now_weight=1.5)
    with pytest.raises(ValueError, match="now_frames"):
        IVM(now_frames=0)


def test_selection_compiles_one_refit_program_per_slot_count():
    # the grown import sets differ in size per fold and bandwidth; padded to the slot
    # count (and every fold's training rows to one width), the warm-started lam path
    # reuses one compiled Newton step; the final fit on all rows adds the second
    from iamp_jax.predict import _ivm

    rng = np.random.default_rng(3)
    X = rng.normal(size=(63, 10, 2)).astype(np.float32)
    y = np.arange(63) % 3
    X += 0.6 * y[:, None, None]
    before = _ivm._newton._cache_size()
    # every fold trains on >= 36 rows, so all growths have 30 slots; tol stops them early
    clf = IVM(max_import=30, now_grid=(0.0,), tol=1e-2).fit(X, y, groups=np.arange(63) % 7)
    assert clf.selection_ is not None and len(clf.selection_) == 3 * 5
    assert len(clf.import_indices_) < 30
    assert _ivm._newton._cache_size() - before <= 2


def _small_gram(n=48, seed=5):
    rng = np.random.default_rng(seed)
    y = np.arange(n) % 3
    V = rng.normal(size=(n, 2)) + 1.5 * np.eye(3)[y][:, :2]
    K = np.exp(-0.5 * ((V[:, None] - V[None]) ** 2).sum(-1))
    return K, y


def test_growth_on_the_training_rows_alone_equals_the_weighted_growth():
    # a fold's fit on its training rows (padded with zero-weight, never-chosen rows) is
    # the fit on the whole Gram with the held-out rows weighted 0
    K, y = _small_gram()
    train = np.arange(len(y)) % 4 != 0
    clf = IVM(max_import=12, tol=1e-6)
    clf.classes_ = np.unique(y)
    with jax.enable_x64(True):
        idx, alpha, mask, hist = clf._grow(K, y, train.astype(float), 1e-2, train)
        rows = np.flatnonzero(train)
        sub = np.r_[rows, np.full(4, rows[0])]  # 4 padding rows
        r = (np.arange(len(sub)) < len(rows)).astype(float)
        idx2, alpha2, mask2, hist2 = clf._grow(K[np.ix_(sub, sub)], y[sub], r, 1e-2, r > 0)
    assert mask.sum() == mask2.sum() > 1
    np.testing.assert_array_equal(sub[idx2[mask2 > 0]], idx[mask > 0])
    np.testing.assert_allclose(alpha2, alpha, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(hist2, hist, rtol=1e-10)
