"""Human data model: skeletons, demonstrations, database persistence, features, loaders."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from iamp_jax import human
from iamp_jax.human import FULL_BODY_21, KINECT_UPPER_10, Demonstration, MotionDatabase


def toy_demo(T=30, J=10, seed=0, **kw):
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(T, J, 3)) * 0.1
    labels = np.repeat(np.arange(3), int(np.ceil(T / 3)))[:T]
    return Demonstration(pos, labels, **kw)


def test_skeleton_presets():
    assert KINECT_UPPER_10.n_joints == 10 and FULL_BODY_21.n_joints == 21
    assert KINECT_UPPER_10.index("hand_right") == 9
    with pytest.raises(ValueError, match="unknown joint 'tail'"):
        KINECT_UPPER_10.index("tail")
    ja, jb, u, r = KINECT_UPPER_10.sphere_weights()
    assert len(ja) == sum(KINECT_UPPER_10.segment_spheres) and np.all((u >= 0) & (u <= 1))
    with pytest.raises(ValueError, match="segment_spheres 1"):  # (j, j) is one sphere
        human.Skeleton("bad", ("a", "b"), ((0, 0),), (0.1,), (2,), ())


def test_demonstration_validation():
    with pytest.raises(ValueError, match=r"shape \(T, J, 3\)"):
        Demonstration(np.zeros((5, 10)), np.zeros(5, int))
    with pytest.raises(ValueError, match="labels must have shape"):
        Demonstration(np.zeros((5, 10, 3)), np.zeros(4, int))
    pos = np.zeros((5, 10, 3))
    pos[2, 3] = np.nan
    with pytest.raises(ValueError, match="marked valid"):
        Demonstration(pos, np.zeros(5, int), valid=np.ones((5, 10), bool))
    d = Demonstration(pos, np.zeros(5, int))  # NaN -> invalid by default
    assert not d.valid[2, 3] and d.valid.sum() == 49


def test_database_validation_and_split():
    with pytest.raises(ValueError, match="at least one demonstration"):
        MotionDatabase(())
    with pytest.raises(ValueError, match="skeleton FULL_BODY_21 has 21"):
        MotionDatabase((toy_demo(J=10),), FULL_BODY_21)
    db = MotionDatabase((toy_demo(subject="a"), toy_demo(subject="b", seed=1)))
    assert db.action_names == ("action_0", "action_1", "action_2")
    train, test = db.split_by_subject(["b"])
    assert len(train) == 1 and test[0].subject == "b"
    with pytest.raises(ValueError, match="unknown subjects"):
        db.split_by_subject(["z"])


def test_database_save_load_roundtrip_and_corruption(tmp_path):
    db = human.synthetic.table_task(n_subjects=2, demos_per_subject=1, seed=3)
    path = db.save(tmp_path / "db.npz")
    back = MotionDatabase.load(path)
    assert back.action_names == db.action_names and back.skeleton == db.skeleton
    for a, b in zip(db, back):
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.truth, b.truth)
        assert a.subject == b.subject
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="corrupt|not a readable"):
        MotionDatabase.load(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="no such MotionDatabase file"):
        MotionDatabase.load(tmp_path / "missing.npz")


def test_fill_invalid_interpolates_and_holds_ends():
    T = 7
    pos = np.zeros((T, 1, 3))
    pos[:, 0, 0] = np.arange(T, dtype=float)
    valid = np.ones((T, 1), bool)
    valid[[0, 3, 4, 6], 0] = False
    pos[~valid] = np.nan
    out = np.asarray(human.fill_invalid(pos, valid))
    np.testing.assert_allclose(out[:, 0, 0], [1, 1, 2, 3, 4, 5, 5])
    f = jax.jit(human.fill_invalid)
    np.testing.assert_allclose(np.asarray(f(pos, valid)), out)


def test_features_exact_for_constant_acceleration():
    T, fps = 20, 15.0
    t = np.arange(T) / fps
    pos = np.zeros((T, 10, 3))
    pos[:, :, 0] = (0.5 * 2.0 * t**2)[:, None]  # a = 2 m/s^2
    d = Demonstration(pos, np.zeros(T, int), fps=fps, objects=np.array([[1.0, 0, 0]]))
    F = human.features(d, KINECT_UPPER_10)
    assert F.shape == (T, 30 * 3 + 2 * 1 * 3)
    vel = F[:, 30:60].reshape(T, 10, 3)
    acc = F[:, 60:90].reshape(T, 10, 3)
    np.testing.assert_allclose(vel[1:-1, 0, 0], 2.0 * t[1:-1], rtol=1e-4)
    np.testing.assert_allclose(acc[2:-2, 0, 0], 2.0, rtol=1e-3)
    off = F[:, 90:].reshape(T, 2, 1, 3)
    np.testing.assert_allclose(off[:, 1, 0, 0], pos[:, 9, 0] - 1.0, rtol=1e-5, atol=1e-6)


def test_features_reject_never_tracked_joint():
    d = toy_demo(valid=np.tile(np.arange(10) != 4, (30, 1)))
    with pytest.raises(ValueError, match=r"\['elbow_left'\] are never tracked"):
        human.features(d, KINECT_UPPER_10)


def test_windows_alignment():
    d = toy_demo(T=40)
    cfg = human.FeatureConfig(n_p=5, n_f=7)
    W = human.windows(d, KINECT_UPPER_10, cfg)
    assert W.F_prev.shape[:2] == (40 - 5 - 7 + 1, 5)
    assert W.xi_next.shape == (29, 7, 10, 3)
    k = 4
    s = W.frame[k]
    F, _ = human.window_features(d.positions[s - 4 : s + 1], d.valid[s - 4 : s + 1], d.fps,
                                 None, KINECT_UPPER_10.hands, cfg)  # fmt: skip
    np.testing.assert_allclose(W.F_prev[k], F, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(W.xi_next[k], d.positions[s + 1 : s + 8], rtol=1e-6)
    np.testing.assert_allclose(W.xi_now[k], d.positions[s], rtol=1e-6)
    with pytest.raises(ValueError, match="long enough"):
        human.windows(toy_demo(T=6), KINECT_UPPER_10, cfg)


def test_npz_and_csv_roundtrip(tmp_path):
    pos = np.random.default_rng(0).normal(size=(12, 10, 3))
    valid = np.ones((12, 10), bool)
    valid[3, 2] = False
    pos[3, 2] = np.nan
    d = Demonstration(pos, np.arange(12) // 4, fps=30.0, valid=valid, subject="x")
    back = human.load_npz(human.save_npz(d, tmp_path / "d.npz"))
    np.testing.assert_array_equal(back.valid, d.valid)
    assert back.fps == 30.0 and back.subject == "x"
    back = human.load_csv(
        human.save_csv(d, KINECT_UPPER_10, tmp_path / "d.csv"), KINECT_UPPER_10, fps=30.0
    )
    np.testing.assert_array_equal(back.valid, valid)
    np.testing.assert_allclose(back.positions[valid], pos[valid], rtol=1e-5)
    np.testing.assert_array_equal(back.labels, d.labels)
    (tmp_path / "bad.csv").write_text("frame,x\n1,2\n")
    with pytest.raises(ValueError, match="first column must be 'label'"):
        human.load_csv(tmp_path / "bad.csv", KINECT_UPPER_10)


def test_kinect_text_loader(tmp_path):
    T, J = 4, 20
    rng = np.random.default_rng(1)
    xyz = rng.uniform(0.5, 2.0, (T, J, 3))
    conf = np.ones((T, J))
    conf[2, 5] = 0
    lines = np.concatenate([xyz, conf[..., None]], -1).reshape(-1, 4)
    path = tmp_path / "a01_s01_e01_skeleton.txt"
    np.savetxt(path, lines)
    M = np.eye(4)
    M[:3, 3] = [1.0, 0, 0]
    order = [3, 2, 4, 8, 5, 9, 6, 10, 7, 11]
    d = human.load_kinect_text(path, n_joints=J, labels=2, camera_to_world=M, joint_order=order)
    assert d.positions.shape == (T, 10, 3) and np.all(d.labels == 2)
    np.testing.assert_allclose(d.positions[0, 0], xyz[0, 3] + [1, 0, 0])
    assert not d.valid[2, order.index(5)]
    np.savetxt(tmp_path / "short.txt", lines[:-1])
    with pytest.raises(ValueError, match="not a multiple of n_joints=20"):
        human.load_kinect_text(tmp_path / "short.txt", n_joints=J)
