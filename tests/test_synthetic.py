"""The calibrated synthetic demonstrator (DESIGN.md 6 figures)."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax.human import KINECT_UPPER_10, synthetic
from iamp_jax.task import TaskOrder, segments

SK = KINECT_UPPER_10


@pytest.fixture(scope="module")
def db():
    return synthetic.table_task(seed=0, n_subjects=6, demos_per_subject=4)


def test_deterministic_per_seed(db):
    again = synthetic.table_task(seed=0, n_subjects=6, demos_per_subject=4)
    for a, b in zip(db, again):
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(np.nan_to_num(a.positions), np.nan_to_num(b.positions))
    other = synthetic.table_task(seed=1, n_subjects=6, demos_per_subject=4)
    assert not np.allclose(db[0].truth[:20], other[0].truth[:20])


@pytest.mark.parametrize("arrangement,n", [("1x4", 4), ("2x2", 4), ("2x4", 8)])
def test_orders_follow_the_spec(arrangement, n):
    cfg = synthetic.TableTaskConfig(arrangement=arrangement, n_subjects=3, demos_per_subject=3)
    db = synthetic.table_task(cfg, seed=2)
    assert db.n_actions == n
    order = cfg.task_order
    allowed = set(order.orders())
    for d in db:
        seq = tuple(cfg.ids[lab] for lab, _, _ in segments(d.labels))
        assert seq in allowed


def test_sequential_order_is_followed():
    db = synthetic.table_task(seed=0, order="0->1->2->3", n_subjects=2, demos_per_subject=2)
    for d in db:
        assert [lab for lab, _, _ in segments(d.labels)] == [0, 1, 2, 3]


def test_body_proportions_and_reach_figures(db):
    for d in db[:4]:
        tr = d.truth
        upper = np.linalg.norm(
            tr[:, SK.index("elbow_right")] - tr[:, SK.index("shoulder_right")], axis=1
        )
        fore = np.linalg.norm(
            tr[:, SK.index("wrist_right")] - tr[:, SK.index("elbow_right")], axis=1
        )
        H_upper, H_fore = upper[0] / 0.186, fore[0] / 0.146
        np.testing.assert_allclose(H_upper, H_fore, rtol=1e-6)
        assert 1.55 <= H_upper <= 1.90
        np.testing.assert_allclose(upper, upper[0], rtol=1e-6)
    peaks = []
    for d in db:
        v = np.linalg.norm(np.diff(d.truth[:, list(SK.hands)], axis=0), axis=-1) * d.fps
        # the fastest frame of the moving hand in each labelled segment
        for _, a, b in segments(d.labels):
            peaks.append(v[a : b - 1].max())
    med = np.median(peaks)
    assert 0.35 <= med <= 0.65, med  # recorded: 0.44-0.60 m/s


def test_noise_model_figures(db):
    valid = np.concatenate([d.valid[:, 0] for d in db])
    assert 0.02 <= 1 - valid.mean() <= 0.09  # 4.7% whole-skeleton dropouts
    # dropouts come in runs of about a second
    runs = []
    for d in db:
        r = 0
        for ok in d.valid[:, 0]:
            if not ok:
                r += 1
            elif r:
                runs.append(r)
                r = 0
    assert 8 <= np.mean(runs) <= 25
    d = db[0]
    err = d.positions - d.truth
    ok = d.valid & ~d.inferred
    jitter = np.diff(err, axis=0)  # bias cancels frame to frame
    both = ok[1:] & ok[:-1]
    body = np.std(jitter[both[:, 1], 1], axis=0) / np.sqrt(2)
    hand = np.std(jitter[both[:, 9], 9], axis=0) / np.sqrt(2)
    assert np.all((body > 0.0015) & (body < 0.007)), body
    assert np.all((hand > 0.005) & (hand < 0.014)), hand
    assert np.all(np.isnan(d.positions[~d.valid]))


def test_clean_mode_and_bad_config():
    db = synthetic.table_task(seed=0, noise=False, n_subjects=1, demos_per_subject=1)
    np.testing.assert_array_equal(db[0].positions, db[0].truth)
    with pytest.raises(ValueError, match="unknown arrangement"):
        synthetic.table_task(arrangement="3x3")
    with pytest.raises(ValueError, match="uses actions"):
        synthetic.table_task(arrangement="2x2", order="0->1->2->3")
    assert isinstance(synthetic.TableTaskConfig().task_order, TaskOrder)
