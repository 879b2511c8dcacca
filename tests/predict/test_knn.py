"""The calibrated k-NN DTW classifier (``predict.DTWKNN``) and its place in eq. 3.

Oracle: with k = 1 and a flat prior its labels are tslearn's 1-NN DTW labels.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iamp_jax.human import synthetic
from iamp_jax.predict import DTWKNN, IntentionPredictor, PredictorConfig, knn_predict_proba
from iamp_jax.predict._calibration import expected_calibration_error


def _three_classes(n_per, seed, shift=1.2, T=9, d=2):
    """Noisy series of three classes (offset, slope, a bump) in ``d`` channels."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)[:, None]
    shapes = [np.zeros((T, d)) + shift, np.repeat(2 * shift * t, d, 1),
              np.repeat(shift * np.sin(np.pi * t) * 2, d, 1)]  # fmt: skip
    X = np.concatenate([s[None] + rng.normal(0, 0.6, (n_per, T, d)) for s in shapes])
    return X, np.repeat(np.arange(3), n_per)


def test_one_neighbour_and_a_flat_prior_give_tslearns_1nn_dtw_labels():
    from tslearn.neighbors import KNeighborsTimeSeriesClassifier

    X, y = _three_classes(15, 0)
    Xt, _ = _three_classes(10, 1)
    clf = DTWKNN(standardize="none", k_grid=(1,)).fit(X, y, class_prior=np.ones(3))
    oracle = KNeighborsTimeSeriesClassifier(n_neighbors=1, metric="dtw").fit(X, y)
    np.testing.assert_array_equal(clf.predict(Xt), oracle.predict(Xt))
    P = clf.predict_proba(Xt)
    np.testing.assert_allclose(P.sum(1), 1.0, rtol=1e-5)
    assert np.all(P >= clf.eps_ / 3 - 1e-7) and np.all(P <= 1.0 + 1e-6)


def test_probabilities_are_calibrated_on_new_data():
    X, y = _three_classes(40, 2, shift=0.5)
    Xt, yt = _three_classes(300, 3, shift=0.5)
    clf = DTWKNN().fit(X, y)
    P = clf.predict_proba(Xt)
    acc = np.mean(np.argmax(P, 1) == yt)
    assert 0.5 < acc < 0.98, acc  # overlapping classes: a calibration to get right
    nll = -np.mean(np.log(P[np.arange(len(yt)), yt]))
    assert nll < 0.9 * np.log(3), nll
    assert expected_calibration_error(P, yt) < 0.08
    # the held-out figures of the fit describe new data
    assert abs(clf.cv_accuracy_ - acc) < 0.12 and abs(clf.cv_nll_ - nll) < 0.2


def test_held_out_scores_never_use_the_windows_own_group():
    """Each group has its own label code: inside a group the nearest window tells the
    label, across groups it tells the wrong one. Scored across groups the fit knows it."""
    rng = np.random.default_rng(4)
    base = rng.normal(0, 1, (2, 6, 2)) * 3
    X, y, g = [], [], []
    for grp in range(2):
        for c in range(2):
            proto = base[(c + grp) % 2] + 0.8 * grp  # the class's look swaps with the group
            X.append(proto[None] + rng.normal(0, 0.1, (8, 6, 2)))
            y += [c] * 8
            g += [grp] * 8
    X, y, g = np.concatenate(X), np.array(y), np.array(g)
    within = DTWKNN().fit(X, y)
    across = DTWKNN().fit(X, y, groups=g)
    assert within.cv_accuracy_ > 0.95
    assert across.cv_accuracy_ < 0.3 and across.cv_nll_ > within.cv_nll_


def test_bad_input_is_refused():
    X, y = _three_classes(5, 5)
    with pytest.raises(ValueError, match="two classes"):
        DTWKNN().fit(X, np.zeros(len(X)))
    bad = X.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        DTWKNN().fit(bad, y)
    with pytest.raises(ValueError, match="class_prior"):
        DTWKNN().fit(X, y, class_prior=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="y must have shape"):
        DTWKNN().fit(X, y[:-1])
    with pytest.raises(ValueError, match="k_grid"):
        DTWKNN(k_grid=(0,))
    with pytest.raises(ValueError, match="not fitted"):
        DTWKNN().predict_proba(X)
    clf = DTWKNN().fit(X, y)
    with pytest.raises(ValueError, match="X must have shape"):
        clf.predict_proba(X[:, :-1])
    # the jitted path agrees with the method
    np.testing.assert_allclose(
        np.asarray(knn_predict_proba(clf.params_, X[:4])), clf.predict_proba(X[:4]), rtol=1e-6
    )


CFG = PredictorConfig(spgp_steps=10, ivm_lam=1e-3, ivm_now_weight=0.0, max_windows=48,
                      progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def task():
    db = synthetic.table_task(seed=2, order="(0,1)->(2,3)", n_subjects=4, demos_per_subject=1)
    return db.split_by_subject(["s03"])


def test_the_predictor_serves_the_chosen_classifier_and_saves_it(task, tmp_path):
    train, test = task
    auto = IntentionPredictor().fit(train, CFG)
    rep = auto.intention_report_
    assert rep and all(v["served"] in ("ivm", "knn") for v in rep.values())
    for key, v in rep.items():  # the lower held-out NLL serves
        assert v["ivm_nll"] is not None and v["knn_nll"] is not None
        assert (v["served"] == "knn") == (v["knn_nll"] < v["ivm_nll"])
        model = auto.models_[key]
        assert (model.knn is not None) == (v["served"] == "knn")
        assert (model.ivm is None) == (v["served"] == "knn")
    again = IntentionPredictor().fit(train, CFG)
    assert again.intention_report_ == rep  # deterministic for a seed
    knn = IntentionPredictor().fit(train, dataclasses.replace(CFG, intention="knn"))
    assert all(v["served"] == "knn" for v in knn.intention_report_.values())
    d = test[0]
    key = next(iter(rep))
    from iamp_jax.task import progress_states

    prog = progress_states(d.labels, test.n_actions)
    s = next(i for i in range(9, d.n_frames) if tuple(prog[i]) == key)
    out = knn.predict(d.positions[s - 9 : s + 1], list(key), valid=d.valid[s - 9 : s + 1])
    p = np.asarray(out.action_proba)
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-5)
    back = IntentionPredictor.load(knn.save(tmp_path / "knn.npz"))
    assert back.intention_report_ == knn.intention_report_
    b = back.predict(d.positions[s - 9 : s + 1], list(key), valid=d.valid[s - 9 : s + 1])
    np.testing.assert_allclose(np.asarray(b.action_proba), p, rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="intention must be one of"):
        PredictorConfig(intention="svm")
    with pytest.raises(ValueError, match="knn_max_refs must be an int >= 2"):
        PredictorConfig(knn_max_refs=1)
    # the references are capped (class-balanced) where a state has more windows
    few = IntentionPredictor().fit(
        train, dataclasses.replace(CFG, intention="knn", knn_max_refs=20)
    )
    assert all(m.knn.refs.shape[0] <= 20 for m in few.models_.values() if m.knn is not None)


def test_expected_calibration_error_by_hand():
    # bin 0.9: right at 0.9 (gap 0.1); bin 0.6: wrong at 0.6 (gap 0.6): (0.1 + 0.6) / 2
    P = np.array([[0.9, 0.1], [0.6, 0.4]])
    assert expected_calibration_error(P, np.array([0, 1])) == pytest.approx(0.35)
    assert expected_calibration_error(np.array([[1.0, 0.0]] * 3), np.zeros(3, int)) == 0.0
    with pytest.raises(ValueError, match=r"proba must be \(N, C\)"):
        expected_calibration_error(np.zeros((0, 2)), np.zeros(0))
