"""IntentionPredictor (eq. 4) on the synthetic 1x4 task, held-out subjects."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from iamp_jax.human import synthetic
from iamp_jax.predict import IntentionPredictor, PredictorConfig, evaluate

CFG = PredictorConfig(
    spgp_steps=40, ivm_sigma=5.0, ivm_lam=1e-3, ivm_now_weight=0.5, max_windows=120, progress=False
)


@pytest.fixture(scope="module")
def sequential():
    db = synthetic.table_task(seed=0, order="0->1->2->3", n_subjects=4, demos_per_subject=2)
    train, test = db.split_by_subject(["s03"])
    return IntentionPredictor().fit(train, CFG), test


def test_sequential_next_action_and_hand_mhd(sequential):
    pred, test = sequential
    res = evaluate(pred, test, step=4)
    assert res["next_true_p_gt_0.9"] > 0.95  # true next action > 0.9 almost everywhere
    assert res["mhd_cm"] <= 6.7, res  # the paper's 1x4 figure
    assert res["windows"] > 50


def test_prediction_shapes_probabilities_and_dropouts(sequential):
    pred, test = sequential
    d = test[0]
    pos = d.truth[30:40].copy()
    valid = np.ones((10, 10), bool)
    valid[3:7] = False  # a dropout inside the window
    pos[3:7] = np.nan
    out = pred.predict(pos, [0, 0, 0, 0], valid=valid)
    assert out.mean.shape == (4, 15, 10, 3) and out.var.shape == (4, 15, 10, 3)
    np.testing.assert_allclose(float(out.action_proba.sum()), 1.0, rtol=1e-5)
    np.testing.assert_allclose(float(out.next_action_proba.sum()), 1.0, rtol=1e-5)
    assert np.all(np.isfinite(out.mean)) and np.all(np.asarray(out.var) > 0)
    assert out.dt == pytest.approx(1 / 15)


def test_available_actions_condition_the_mixture_without_recompiling(sequential):
    pred, test = sequential
    x = test[0].truth[20:30]
    full = pred.predict(x, [0, 0, 0, 0])
    events = []

    def listener(name, *_a, **_k):
        events.append(name)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        masks = ([True, True, False, False], [False, False, True, True], [False] * 3 + [True])
        parts = [pred.predict(x, [0, 0, 0, 0], available=np.array(m)) for m in masks]
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert "/jax/core/compile/backend_compile_duration" not in events  # the mask is traced
    key = pred._serve([0, 0, 0, 0])[0]
    table = np.asarray(pred.next_tables_[key])
    seen = np.zeros(4, bool)
    seen[np.asarray(pred.models_[key].class_index)] = True
    assert seen.any() and not seen.all()  # 0 -> 1 -> 2 -> 3: state 0000 sees action 0 only
    full_p = np.asarray(full.action_proba)
    for m, part in zip(masks, parts):
        m = np.array(m)
        got = np.asarray(part.action_proba)
        catch = np.where(seen, 0.0, full_p)  # the catch-all keeps its weight
        kept = np.where(m & seen, full_p, 0.0)
        cond = kept / kept.sum() if kept.sum() > 0 else m / m.sum()
        np.testing.assert_allclose(got, catch + (1 - catch.sum()) * cond, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(got.sum(), 1.0, rtol=1e-5)
        assert np.all(got[~m & seen] == 0)  # no weight on a seen action the task forbids
        assert np.all(got[~seen] >= full_p[~seen] * (1 - 1e-5))  # the catch-all keeps its own
        if (m & seen).any():  # and gains nothing while a seen action is available
            np.testing.assert_allclose(got[~seen], full_p[~seen], rtol=1e-5)
        nxt = np.asarray(part.action_proba) @ table  # eq. 1 follows the conditioned weights
        np.testing.assert_allclose(part.next_action_proba, nxt, rtol=1e-4, atol=1e-7)
        np.testing.assert_array_equal(part.mean, full.mean)  # the motion models are untouched
    with pytest.raises(ValueError, match="available marks no action"):
        pred.predict(x, [0, 0, 0, 0], available=np.zeros(4, bool))
    with pytest.raises(ValueError, match=r"\(4,\) bool mask"):
        pred.predict(x, [0, 0, 0, 0], available=[1, 0, 0, 0])


def test_unseen_progress_state_falls_back(sequential):
    pred, test = sequential
    d = test[0]
    out = pred.predict(d.positions[20:30], [0, 1, 1, 0], valid=d.valid[20:30])
    assert out.source == "nearest-progress"
    assert np.all(np.isfinite(out.mean))


def test_save_load_roundtrip_and_corruption(sequential, tmp_path):
    pred, test = sequential
    path = pred.save(tmp_path / "pred.npz")
    back = IntentionPredictor.load(path)
    d = test[0]
    a = pred.predict(d.truth[40:50], [1, 0, 0, 0])
    b = back.predict(d.truth[40:50], [1, 0, 0, 0])
    np.testing.assert_allclose(np.asarray(a.mean), np.asarray(b.mean), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(a.action_proba), np.asarray(b.action_proba), rtol=1e-6)
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 3] ^= 0x55
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="corrupt|not a readable"):
        IntentionPredictor.load(tmp_path / "bad.npz")


def test_bad_input(sequential):
    pred, test = sequential
    d = test[0]
    with pytest.raises(ValueError, match=r"positions must have shape \(10, 10, 3\)"):
        pred.predict(d.positions[20:30, :9], [0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"progress must have shape \(4,\)"):
        pred.predict(d.truth[20:30], [0, 0])
    with pytest.raises(ValueError, match="untracked in the whole window"):
        pred.predict(np.full((10, 10, 3), np.nan), [0, 0, 0, 0])
    with pytest.raises(ValueError, match="not fitted"):
        IntentionPredictor().predict(d.truth[20:30], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="needs a MotionDatabase"):
        IntentionPredictor().fit([d])
