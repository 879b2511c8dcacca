"""Point data as a first-class input: POINT_1, from_points, points_database, to_points."""

from __future__ import annotations

import os

import numpy as np
import pytest

from iamp_jax import human
from iamp_jax.human import POINT_1, Skeleton, synthetic
from iamp_jax.human._skeleton import TRACKING_MARGIN, cover_count

# ---- the POINT_1 skeleton and degenerate segments --------------------------------------


def test_point_1_has_one_hand_sphere_of_10_cm():
    assert POINT_1.joints == ("hand",) and POINT_1.hands == (0,) and POINT_1.n_joints == 1
    ja, jb, u, rad = POINT_1.sphere_weights()
    np.testing.assert_array_equal(ja, [0])
    np.testing.assert_array_equal(jb, [0])
    np.testing.assert_array_equal(u, [0.0])
    np.testing.assert_allclose(rad, [0.10])
    # the presets' hand capsule radius plus the tracking margin
    sk = human.KINECT_UPPER_10
    hand_seg = sk.segments.index((7, 9))
    assert rad[0] == pytest.approx(sk.segment_radii[hand_seg] + TRACKING_MARGIN)


def test_point_sphere_gaussians_are_the_joint_gaussians():
    from iamp_jax.planner import human_spheres
    from iamp_jax.predict import HumanPrediction

    rng = np.random.default_rng(0)
    mean = rng.normal(0, 0.3, (2, 15, 1, 3)).astype(np.float32)
    var = rng.uniform(1e-4, 4e-3, (2, 15, 1, 3)).astype(np.float32)
    w = np.array([0.6, 0.4], np.float32)
    pred = HumanPrediction(w, w, mean, var, dt=1 / 15)
    hs = human_spheres(pred, POINT_1, (np.arange(15) + 1) / 15)
    assert hs.means.shape == (2, 15, 1, 3)
    np.testing.assert_allclose(np.asarray(hs.means), mean, atol=1e-6)
    np.testing.assert_allclose(np.asarray(hs.covs), var, atol=1e-7)  # u = 0: not halved
    np.testing.assert_allclose(np.asarray(hs.radii), [0.10])


def test_degenerate_segments_in_a_mixed_skeleton():
    assert cover_count(0.1, 0.0) == 1
    sk = Skeleton(
        "arm_and_hand", ("elbow", "hand"), ((0, 1), (1, 1)), (0.05, 0.1), (4, 1), (1,),
        (0.15, 0.0),
    )  # fmt: skip
    ja, jb, u, rad = sk.sphere_weights()
    np.testing.assert_array_equal(ja, [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(jb, [1, 1, 1, 1, 1])
    np.testing.assert_allclose(u, [0, 1 / 3, 2 / 3, 1, 0])
    np.testing.assert_allclose(rad[-1], 0.1)
    with pytest.raises(ValueError, match=r"is one point \(a sphere at joint 1\); give it"):
        Skeleton("bad", ("elbow", "hand"), ((0, 1), (1, 1)), (0.05, 0.1), (4, 2), (1,))
    with pytest.raises(ValueError, match="a degenerate segment \\(j, j\\) takes max length 0"):
        Skeleton("bad", ("hand",), ((0, 0),), (0.1,), (1,), (0,), (0.05,))
    with pytest.raises(ValueError, match="a segment of two joints one > 0"):
        Skeleton("bad", ("a", "b"), ((0, 1),), (0.1,), (1,), (0,), (0.0,))
    with pytest.raises(ValueError, match="is not a pair of joints of 1"):
        Skeleton("bad", ("hand",), ((0, 1),), (0.1,), (1,), (0,))


# ---- from_points -----------------------------------------------------------------------


@pytest.mark.parametrize("d", [1, 2, 3])
def test_from_points_pads_to_3d_with_zeros(d):
    rng = np.random.default_rng(d)
    x = rng.normal(size=(12, d))
    demo = human.from_points(x, labels=1, fps=30.0, subject="p1")
    assert demo.positions.shape == (12, 1, 3) and demo.valid.shape == (12, 1)
    np.testing.assert_array_equal(demo.positions[:, 0, :d], x)
    np.testing.assert_array_equal(demo.positions[:, 0, d:], 0.0)
    np.testing.assert_array_equal(demo.labels, np.ones(12))
    assert demo.fps == 30.0 and demo.subject == "p1" and demo.valid.all()


def test_from_points_takes_t_1_3_labels_objects_and_truth():
    x = np.arange(15.0).reshape(5, 1, 3)
    labels = np.array([0, 0, 1, 1, 2])
    demo = human.from_points(x, labels, objects=[0.5, 0.1], truth=x[:, 0, :2])
    np.testing.assert_array_equal(demo.positions, x)
    np.testing.assert_array_equal(demo.labels, labels)
    np.testing.assert_array_equal(demo.objects, [[0.5, 0.1, 0.0]])
    np.testing.assert_array_equal(demo.truth[:, 0, :2], x[:, 0, :2])
    np.testing.assert_array_equal(demo.truth[:, 0, 2], 0.0)


def test_nan_rows_are_invalid():
    x = np.ones((6, 2))
    x[1, 0] = np.nan  # one coordinate makes the whole frame untracked
    x[3] = np.nan
    x[4, 1] = np.inf
    demo = human.from_points(x, 0, valid=[True, True, True, True, True, False])
    np.testing.assert_array_equal(demo.valid[:, 0], [True, False, True, False, False, False])
    assert np.all(np.isnan(demo.positions[~demo.valid[:, 0], 0]))
    np.testing.assert_array_equal(demo.positions[0, 0], [1.0, 1.0, 0.0])
    x3 = np.ones((4, 3))
    demo3 = human.from_points(x3, 0, valid=[True, False, True, True])
    assert np.isnan(demo3.positions[1, 0]).all() and np.all(x3 == 1.0)  # the input is kept
    # features and windows fill the gaps like any skeleton's
    F = human.features(demo, POINT_1, human.FeatureConfig(object_offsets=False))
    assert F.shape == (6, 9) and np.all(np.isfinite(F))


@pytest.mark.parametrize(
    "points,kw,match",
    [
        (np.zeros(10), {}, r"must have shape \(T, d\).*pass x\[:, None\]"),
        (np.zeros((10, 4)), {}, r"have 4 coordinates per frame.*points\[:, :3\]"),
        (np.zeros((10, 0)), {}, "have 0 coordinates per frame"),
        (np.zeros((10, 2, 3)), {}, r"must have J = 1.*human.to_points"),
        (np.zeros((0, 3)), {}, "have no frames"),
        (np.zeros((10, 3)), dict(labels=[0, 1]), r"labels must be one int or have shape \(10,\)"),
        (np.zeros((10, 3)), dict(valid=np.ones(9, bool)), r"valid must have shape \(10,\)"),
        (np.zeros((10, 3)), dict(truth=np.zeros((9, 3))), "truth has 9 frames but points have"),
        (np.zeros((10, 3)), dict(objects=np.zeros((2, 5))), "objects have 5 coordinates"),
    ],
)
def test_from_points_errors_say_what_to_do(points, kw, match):
    kw = {"labels": 0, **kw}
    with pytest.raises(ValueError, match=match):
        human.from_points(points, **kw)


# ---- points_database -------------------------------------------------------------------


def test_points_database_from_ragged_lists():
    rng = np.random.default_rng(0)
    series = [rng.normal(size=(10, 2)), rng.normal(size=(7,)), rng.normal(size=(12, 1, 3))]
    db = human.points_database(series, [0, 1, 1], fps=20.0, subjects=["a", "b", "b"])
    assert db.skeleton is POINT_1 and len(db) == 3 and db.action_names == ("action_0", "action_1")
    assert [d.n_frames for d in db] == [10, 7, 12] and db.subjects == ("a", "b")
    np.testing.assert_array_equal(
        db[1].positions[:, 0], np.pad(series[1][:, None], ((0, 0), (0, 2)))
    )
    assert all(d.fps == 20.0 for d in db) and list(db[2].labels) == [1] * 12


def test_points_database_from_arrays_lengths_and_string_labels():
    X = np.random.default_rng(1).normal(size=(4, 9))
    X[2, 6:] = np.nan  # padding of a shorter series
    db = human.points_database(X, ["walk", "reach", "walk", "reach"], lengths=[9, 9, 6, 3])
    assert db.action_names == ("reach", "walk")
    assert [int(d.labels[0]) for d in db] == [1, 0, 1, 0]
    assert [d.n_frames for d in db] == [9, 9, 6, 3] and all(d.valid.all() for d in db)
    assert db.subjects == ("",)
    np.testing.assert_array_equal(db[3].positions[:, 0, 0], X[3, :3])
    db3 = human.points_database(np.zeros((2, 5, 3)), 2, action_names=("a", "b", "c"), subjects="s")
    assert [int(d.labels[0]) for d in db3] == [2, 2] and db3.subjects == ("s",)
    named = human.points_database(X, ["walk"] * 4, action_names=["reach", "walk"])
    assert named.action_names == ("reach", "walk") and int(named[0].labels[0]) == 1


@pytest.mark.parametrize(
    "series,kw,match",
    [
        (np.zeros(5), {}, r"array \(n, T, d\) or \(n, T\), got an array of shape \(5,\)"),
        ([], {}, "series is empty"),
        (np.zeros((2, 5)), dict(labels=[0, 1, 0]), r"one label per series \(2,\)"),
        (np.zeros((2, 5)), dict(labels=[0.5, 1]), "int action indices or strings"),
        (np.zeros((2, 5)), dict(labels=["a", "b"], action_names=["a"]), r"labels \['b'\] are not"),
        (np.zeros((2, 5)), dict(lengths=[5]), r"lengths must be \(2,\) ints"),
        (np.zeros((2, 5)), dict(lengths=[5, 6]), r"lengths\[1\] = 6 must lie in 1..5"),
        (np.zeros((2, 5)), dict(subjects=["a"]), r"one id per series \(2\)"),
        ([np.zeros((5, 2)), np.zeros((5, 4))], {}, "series 1: points have 4 coordinates"),
    ],
)
def test_points_database_errors_say_what_to_do(series, kw, match):
    kw = {"labels": 0, **kw}
    with pytest.raises(ValueError, match=match):
        human.points_database(series, **kw)


def _gunpoint(split: str):
    """(X, y) of sktime's bundled GunPoint, ``split`` "TRAIN" or "TEST" (skip without it)."""
    sktime = pytest.importorskip("sktime")
    root = os.path.join(os.path.dirname(sktime.__file__), "datasets/data/GunPoint")
    return human.load_ts(os.path.join(root, f"GunPoint_{split}.ts"))


def test_gunpoint_from_the_sktime_wheel_loads():
    X, y = _gunpoint("TRAIN")
    assert X.shape == (50, 150, 1)
    db = human.points_database(X, y, fps=30.0)
    assert len(db) == 50 and db.action_names == ("1", "2") and db.skeleton is POINT_1
    d = db[0]
    assert d.positions.shape == (150, 1, 3) and d.valid.all()
    np.testing.assert_array_equal(d.positions[:, 0, 0], X[0, :, 0])
    np.testing.assert_array_equal(d.positions[:, 0, 1:], 0.0)
    assert [db.action_names[int(x.labels[0])] for x in db] == list(y)
    W = human.windows(db, db.skeleton, human.FeatureConfig(object_offsets=False), stride=50)
    assert W.F_prev.shape[1:] == (10, 9) and W.xi_next.shape[1:] == (15, 1, 3)


def test_predictor_beats_constant_velocity_on_real_hand_motion():
    """Real hand motion (sktime's GunPoint, the x of an actor's right hand): trained on
    the archive's training series, the mixture mean over the next 15 frames of every 6th
    test series is within 0.75x constant velocity's MHD (the issue's target; the full
    benchmark measured 0.58x) and beats holding still."""
    from iamp_jax.predict import IntentionPredictor, PredictorConfig, evaluate

    (Xtr, ytr), (Xte, yte) = _gunpoint("TRAIN"), _gunpoint("TEST")
    train = human.points_database(Xtr, ytr, fps=30.0)
    test = human.points_database(Xte[::6], yte[::6], fps=30.0)
    cfg = PredictorConfig(progress=False, max_windows=120, spgp_steps=30)
    res = evaluate(IntentionPredictor().fit(train, cfg), test, step=3)
    assert res["reference"] == "observed" and res["windows"] > 500
    assert res["mhd_vs_cv"] <= 0.75, res
    assert res["mhd_cm"] < res["mhd_hold_cm"], res


# ---- to_points ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "side,grid_y", [("right", (0.06, 0.1, 0.14, 0.18)), ("left", (-0.18, -0.14, -0.1, -0.06))]
)
def test_to_points_keeps_the_moving_hand(side, grid_y):
    cfg = synthetic.TableTaskConfig.narrow(grid_y=grid_y, n_subjects=2, demos_per_subject=1)
    db = synthetic.table_task(cfg, seed=0)
    pts = human.to_points(db)
    j = db.skeleton.index(f"hand_{side}")
    assert pts.skeleton is POINT_1 and pts.action_names == db.action_names
    assert pts.meta["to_points"] == dict(skeleton="KINECT_UPPER_10", joints=[f"hand_{side}"] * 2)
    assert pts.meta["generator"] == db.meta["generator"]
    for p, d in zip(pts, db, strict=True):
        np.testing.assert_array_equal(p.positions[:, 0], d.positions[:, j])
        np.testing.assert_array_equal(p.truth[:, 0], d.truth[:, j])
        np.testing.assert_array_equal(p.valid[:, 0], d.valid[:, j])
        np.testing.assert_array_equal(p.inferred[:, 0], d.inferred[:, j])
        np.testing.assert_array_equal(p.objects, d.objects)
        np.testing.assert_array_equal(p.labels, d.labels)
        assert p.subject == d.subject and p.fps == d.fps


def test_to_points_without_truth_and_by_joint():
    db = synthetic.table_task(
        synthetic.TableTaskConfig.narrow(grid_y=(0.06, 0.1, 0.14, 0.18)),
        seed=1, n_subjects=1, demos_per_subject=1,
    )  # fmt: skip
    d = db[0]
    noisy = human.MotionDatabase(
        (human.Demonstration(d.positions, d.labels, valid=d.valid, subject="x"),), db.skeleton
    )
    assert human.to_points(noisy).meta["to_points"]["joints"] == ["hand_right"]
    by_name = human.to_points(db, joint="head")
    by_index = human.to_points(db, joint=0)
    np.testing.assert_array_equal(by_name[0].truth, by_index[0].truth)
    np.testing.assert_array_equal(by_name[0].truth[:, 0], d.truth[:, 0])
    with pytest.raises(ValueError, match="unknown joint 'nose'"):
        human.to_points(db, joint="nose")
    with pytest.raises(ValueError, match=r"an index in \[0, 10\) of KINECT_UPPER_10, got 10"):
        human.to_points(db, joint=10)
    handless = Skeleton("two", ("a", "b"), ((0, 1),), (0.05,), (2,), ())
    two = human.MotionDatabase((human.Demonstration(d.positions[:, :2], d.labels),), handless)
    with pytest.raises(ValueError, match="lists no hand joints; pass joint="):
        human.to_points(two)


def test_point_database_save_load_round_trip(tmp_path):
    db = human.to_points(synthetic.table_task(n_subjects=2, demos_per_subject=1, seed=2))
    back = human.MotionDatabase.load(db.save(tmp_path / "points.npz"))
    assert back.skeleton == POINT_1 and back.action_names == db.action_names
    assert back.meta["to_points"] == db.meta["to_points"]
    assert back.meta["subjects"] == db.meta["subjects"]
    for a, b in zip(db, back, strict=True):
        for k in ("positions", "labels", "valid", "inferred", "objects", "truth"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        assert (a.fps, a.subject) == (b.fps, b.subject)


def test_docstring_examples():
    import doctest

    from iamp_jax.human import _points

    res = doctest.testmod(_points, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0 and res.failed == 0
