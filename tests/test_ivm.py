"""Import vector machine on real human-motion data from the sktime wheel (DESIGN.md 7)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from sklearn.svm import SVC

from conftest import sktime_dataset
from iamp_jax import kernels
from iamp_jax.predict import IVM, ivm_predict_proba


@pytest.fixture(scope="module")
def gunpoint():
    return sktime_dataset("GunPoint")


@pytest.fixture(scope="module")
def fitted(gunpoint):
    Xtr, ytr, _, _ = gunpoint
    return IVM().fit(Xtr, ytr)  # sigma and lam by cross-validation


def test_gunpoint_accuracy_beats_1nn_dtw_and_matches_svc(gunpoint, fitted):
    Xtr, ytr, Xte, yte = gunpoint
    acc = np.mean(fitted.predict(Xte) == yte)
    assert acc >= 0.95  # 1-NN DTW: 0.907
    # sklearn SVC on the same precomputed GAK Gram (same standardisation and sigma)
    m, s = fitted.params_.mean, fitted.params_.scale
    Ztr, Zte = (Xtr - np.asarray(m)) / np.asarray(s), (Xte - np.asarray(m)) / np.asarray(s)
    with jax.enable_x64(True):
        Ktr = np.asarray(kernels.gak_matrix(Ztr, Ztr, fitted.sigma_))
        Kte = np.asarray(kernels.gak_matrix(Zte, Ztr, fitted.sigma_))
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
    np.testing.assert_allclose(jax.jit(ivm_predict_proba)(fitted.params_, X), eager, rtol=1e-5)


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
