"""Window features: training == online (no leakage), ragged input, no recompiles, balance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iamp_jax import human
from iamp_jax.human import synthetic
from iamp_jax.human._features import _featurise
from iamp_jax.predict import IVM, SPGP
from iamp_jax.predict._predictor import _balanced
from iamp_jax.predict._spgp import _optimise


@pytest.fixture(scope="module")
def db():
    return synthetic.table_task(n_subjects=2, demos_per_subject=2, seed=3)


def test_training_features_equal_online_features(db):
    cfg = human.FeatureConfig()
    W = human.windows(db, db.skeleton, cfg)
    rng = np.random.default_rng(0)
    for k in rng.choice(len(W.frame), 40, replace=False):
        d, s = db[W.demo[k]], W.frame[k]
        w = slice(s - cfg.n_p + 1, s + 1)
        F, pose = human.window_features(
            np.nan_to_num(d.positions[w]), d.valid[w], d.fps, d.objects, db.skeleton.hands, cfg
        )
        np.testing.assert_allclose(W.F_prev[k], np.asarray(F), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(W.xi_now[k], np.asarray(pose)[-1], atol=1e-6)


def test_training_features_do_not_see_the_future(db):
    """Changing every frame after a window leaves its features unchanged."""
    cfg = human.FeatureConfig()
    d = db[0]
    s = 40
    W = human.windows(d, db.skeleton, cfg)
    pos = d.positions.copy()
    pos[s + 1 :] += 0.3
    d2 = dataclasses.replace(d, positions=pos)
    W2 = human.windows(d2, db.skeleton, cfg)
    k = int(np.flatnonzero(W.frame == s)[0])
    np.testing.assert_array_equal(W.F_prev[k], W2.F_prev[k])
    assert not np.allclose(W.xi_next[k], W2.xi_next[k])  # the targets did change


def test_relative_positions_transfer_across_a_shift(db):
    """Body-relative features of a person shifted by 20 cm equal the unshifted ones."""
    cfg = human.FeatureConfig(object_offsets=False)
    d = db[0]
    shifted = dataclasses.replace(d, positions=d.positions + np.array([0.2, -0.1, 0.05]))
    a = human.windows(d, db.skeleton, cfg).F_prev
    b = human.windows(shifted, db.skeleton, cfg).F_prev
    np.testing.assert_allclose(a, b, atol=1e-4)  # float32 differencing
    absolute = dataclasses.replace(cfg, positions="absolute")
    a = human.windows(d, db.skeleton, absolute).F_prev
    b = human.windows(shifted, db.skeleton, absolute).F_prev
    assert not np.allclose(a, b, atol=1e-3)
    with pytest.raises(ValueError, match="positions must be one of"):
        human.FeatureConfig(positions="polar")


def test_windows_compile_once_for_any_demonstration_lengths(db):
    cfg = human.FeatureConfig(n_p=6, n_f=5)  # a fresh static config: a fresh cache entry
    before = _featurise._cache_size()
    demos = [
        dataclasses.replace(d, positions=d.positions[:T], labels=d.labels[:T],
                            valid=d.valid[:T], inferred=d.inferred[:T], truth=d.truth[:T])
        for d, T in zip(db, (40, 57, 83, 101))
    ]  # fmt: skip
    human.windows(demos, db.skeleton, cfg)
    human.windows(demos[:2], db.skeleton, cfg)
    assert _featurise._cache_size() - before == 1


def test_feature_groups_match_the_columns(db):
    cfg = human.FeatureConfig()
    groups, names = human.feature_groups(cfg, 10, 2, 4)
    F = human.windows(db[0], db.skeleton, cfg).F_prev
    assert groups.shape == (F.shape[-1],)
    assert names == ("positions", "velocities", "accelerations", "offsets")
    assert np.bincount(groups).tolist() == [30, 30, 30, 24]


def _ragged(seed=0, n=24):
    rng = np.random.default_rng(seed)
    y = np.arange(n) % 2
    X = [
        np.cumsum(rng.normal(0.2 * (2 * c - 1), 0.1, size=(int(T), 2)), axis=0)
        for c, T in zip(y, rng.integers(6, 15, n))
    ]
    return X, y


def test_ivm_ragged_list_equals_padded_with_lengths():
    X, y = _ragged()
    a = IVM(sigma=2.0, lam=1e-3, max_import=10).fit(X, y)
    L = np.array([len(x) for x in X])
    P = np.full((len(X), L.max(), 2), 7.0)  # junk padding: must be ignored
    for i, x in enumerate(X):
        P[i, : len(x)] = x
    b = IVM(sigma=2.0, lam=1e-3, max_import=10).fit(P, y, lengths=L)
    np.testing.assert_allclose(a.predict_proba(X), b.predict_proba(P, lengths=L), atol=1e-5)
    assert a.predict(X).tolist() == y.tolist()
    with pytest.raises(ValueError, match="lengths must lie in"):
        IVM(sigma=2.0, lam=1e-3).fit(P, y, lengths=L + 100)


def test_ivm_selects_by_group_and_on_a_validation_set():
    X, y = _ragged(n=36)
    groups = np.repeat(np.arange(6), 6)
    kw = dict(max_import=8, cv_folds=3, sigma_grid=(0.5, 2.0), lam_grid=(1e-2, 1e-4))
    clf = IVM(now_grid=(0.0,), **kw).fit(X, y, groups=groups)
    assert len(clf.selection_) == 4 and (clf.sigma_, clf.lam_, 0.0) in clf.selection_
    # with four weights: all four at the middle bandwidth, then the other bandwidth
    clf = IVM(**kw).fit(X, y, groups=groups)
    assert len(clf.selection_) == (4 + 1) * 2
    assert (clf.sigma_, clf.lam_, clf.now_weight_) in clf.selection_
    Xv, yv = _ragged(seed=1, n=10)
    clf = IVM(max_import=8, sigma_grid=(0.5, 2.0), lam_grid=(1e-2, 1e-4)).fit(
        X, y, validation=(Xv, yv)
    )
    assert (clf.predict(Xv) == yv).mean() >= 0.8
    with pytest.raises(ValueError, match="select_by"):
        IVM(select_by="auc")
    with pytest.raises(ValueError, match="validation labels"):
        IVM(max_import=8).fit(X, y, validation=(Xv, yv + 5))


def test_ivm_global_scaling_keeps_a_constant_channel_small():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(20, 8, 3))
    X[..., 2] = 0.75 + 1e-3 * rng.normal(size=(20, 8))  # a nearly constant height
    from iamp_jax.predict._series import scaling

    _, s_global = scaling(X, None, "global")
    _, s_channel = scaling(X, None, "channel")
    assert np.allclose(s_global, s_global[0]) and s_global[0] > 0.5
    assert s_channel[2] < 0.01  # z-scoring would blow it up by > 100x


def test_spgp_ragged_and_one_compile_per_shape():
    X, _ = _ragged(n=20)
    Y = np.array([x[-1, 0] for x in X])
    before = _optimise._cache_size()
    m = SPGP(kernel="gak", n_pseudo=8, steps=5, sigma_grid=(1.0,)).fit(X, Y)
    SPGP(kernel="gak", n_pseudo=8, steps=5, sigma_grid=(1.0,), seed=1).fit(X, Y + 1.0)
    assert _optimise._cache_size() - before == 1
    mean, var = m.predict(X[:3])
    assert mean.shape == (3, 1) and np.all(var > 0)
    se = SPGP(kernel="se", n_pseudo=8, steps=5).fit(X, Y)  # resampled to the longest
    assert se.resample_length_ == max(len(x) for x in X)
    assert se.predict(X[:2])[0].shape == (2, 1)


def test_balanced_window_sampling():
    rng = np.random.default_rng(0)
    labels = np.repeat([0, 1, 2], [900, 60, 40])
    idx = np.arange(len(labels))
    sel = _balanced(idx, labels, 300, rng)
    counts = np.bincount(labels[sel])
    assert len(sel) == 288 and counts[1] == 60 and counts[2] == 40 and counts[0] == 188
    assert len(np.unique(sel)) == len(sel)
    assert len(_balanced(idx[:20], labels[:20], 300, rng)) == 20


@pytest.mark.slow
def test_ivm_prior_shift_restores_the_population_posterior():
    X, y = _ragged(n=30)
    clf = IVM(sigma=2.0, lam=1e-3, max_import=10).fit(X, y)
    shifted = IVM(sigma=2.0, lam=1e-3, max_import=10).fit(X, y, class_prior=[0.9, 0.1])
    P, Q = clf.predict_proba(X), shifted.predict_proba(X)
    ratio = (Q[:, 0] / Q[:, 1]) / (P[:, 0] / P[:, 1])
    np.testing.assert_allclose(ratio, 9.0, rtol=1e-3)  # prior odds 9 vs the training 1
    with pytest.raises(ValueError, match="class_prior"):
        IVM(sigma=2.0, lam=1e-3).fit(X, y, class_prior=[1.0, 0.0])
