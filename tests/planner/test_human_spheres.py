"""Human sphere Gaussians from a HumanPrediction (eqs. 8-9), resampled to waypoint times."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax.human import KINECT_UPPER_10
from iamp_jax.planner import human_spheres
from iamp_jax.predict import HumanPrediction


def _prediction(A=2, n_f=15, seed=0):
    rng = np.random.default_rng(seed)
    J = KINECT_UPPER_10.n_joints
    mean = rng.normal(0, 0.3, (A, n_f, J, 3)).astype(np.float32)
    var = rng.uniform(1e-4, 4e-3, (A, n_f, J, 3)).astype(np.float32)
    w = np.array([0.7, 0.3][:A], np.float32)
    return HumanPrediction(w, w, mean, var, dt=1 / 15)


def test_spheres_interpolate_segments_eqs_8_9():
    pred = _prediction()
    dt = pred.dt
    times = (np.arange(15) + 1) * dt  # exactly the predicted frames
    hs = human_spheres(pred, KINECT_UPPER_10, times)
    ja, jb, u, radius = KINECT_UPPER_10.sphere_weights()
    H = len(u)
    assert hs.means.shape == (2, 15, H, 3) and hs.covs.shape == (2, 15, H, 3)
    m, v = pred.mean, pred.var
    ref_c = (1 - u)[:, None] * m[:, :, ja] + u[:, None] * m[:, :, jb]
    ref_v = ((1 - u) ** 2)[:, None] * v[:, :, ja] + (u**2)[:, None] * v[:, :, jb]
    np.testing.assert_allclose(np.asarray(hs.means), ref_c, atol=1e-5)
    np.testing.assert_allclose(np.asarray(hs.covs), ref_v, atol=1e-7)
    np.testing.assert_allclose(np.asarray(hs.radii), radius)
    np.testing.assert_allclose(np.asarray(hs.weights), pred.action_proba)
    assert hs.full_covs().shape == (2, 15, H, 3, 3)


def test_resampling_between_frames_and_past_horizon():
    pred = _prediction(A=1)
    times = np.array([1.5 / 15, 40 / 15])  # between frames 0 and 1; past the horizon
    hs = human_spheres(pred, KINECT_UPPER_10, times)
    ja, jb, u, _ = KINECT_UPPER_10.sphere_weights()
    c = (1 - u)[:, None] * pred.mean[:, :, ja] + u[:, None] * pred.mean[:, :, jb]
    np.testing.assert_allclose(np.asarray(hs.means[:, 0]), 0.5 * (c[:, 0] + c[:, 1]), atol=1e-5)
    np.testing.assert_allclose(np.asarray(hs.means[:, 1]), c[:, -1], atol=1e-5)
    cur = np.zeros((KINECT_UPPER_10.n_joints, 3), np.float32)
    hs0 = human_spheres(pred, KINECT_UPPER_10, np.array([0.0]), current=cur)
    np.testing.assert_allclose(np.asarray(hs0.means[:, 0]), 0.0, atol=1e-6)


def test_wrong_skeleton_is_refused():
    from iamp_jax.human import FULL_BODY_21

    with pytest.raises(ValueError, match="skeleton"):
        human_spheres(_prediction(), FULL_BODY_21, np.array([0.1]))


def test_bad_times_are_refused():
    with pytest.raises(ValueError, match="times must be a finite"):
        human_spheres(_prediction(), KINECT_UPPER_10, np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match="times must be a finite"):
        human_spheres(_prediction(), KINECT_UPPER_10, np.zeros((2, 2)))


# ---- the sphere set covers every body capsule (docs/design.md §5.5, chain rule) -------------


def _capsule_points(za, zb, r, n, rng):
    """(n, 3) points uniform inside the capsule of radius r around segment za-zb."""
    lo, hi = np.minimum(za, zb) - r, np.maximum(za, zb) + r
    out = []
    while sum(len(o) for o in out) < n:
        p = rng.uniform(lo, hi, (4 * n, 3))
        d = zb - za
        t = np.clip((p - za) @ d / max(d @ d, 1e-12), 0, 1)
        out.append(p[np.linalg.norm(p - (za + t[:, None] * d), axis=1) <= r])
    return np.concatenate(out)[:n]


def _uncovered(skeleton, pose, rng, n=400):
    """Worst gap (m) between capsule points and the sphere set at one pose (<= 0: covered)."""
    ja, jb, u, rad = skeleton.sphere_weights()
    centres = (1 - u)[:, None] * pose[ja] + u[:, None] * pose[jb]
    worst = -np.inf
    for (a, b), r in zip(skeleton.segments, skeleton.segment_radii):
        p = _capsule_points(pose[a], pose[b], r, n, rng)
        # the segment's own end caps and the points on the surface are the hard cases
        gap = np.min(np.linalg.norm(p[:, None] - centres[None], axis=-1) - rad[None], axis=1)
        worst = max(worst, float(gap.max()))
    return worst


def _random_pose(skeleton, rng, scale):
    """A random pose: each segment in a random direction, length scale * L_max."""
    pos = np.zeros((skeleton.n_joints, 3))
    placed = {skeleton.segments[0][0]}
    for (a, b), L in zip(skeleton.segments, skeleton.segment_max_lengths):
        assert a in placed  # segments are listed parent first
        d = rng.normal(size=3)
        pos[b] = pos[a] + d / np.linalg.norm(d) * L * scale
        placed.add(b)
    return pos


@pytest.mark.parametrize("height", [1.5, 1.75, 2.0])
def test_spheres_cover_synthetic_bodies(height):
    from iamp_jax.human import synthetic

    db = synthetic.table_task(
        n_subjects=1, demos_per_subject=1, height_range=(height, height), seed=3
    )
    d, rng = db[0], np.random.default_rng(0)
    for t in np.linspace(0, d.n_frames - 1, 12).astype(int):
        assert _uncovered(KINECT_UPPER_10, d.truth[t], rng) <= 1e-9


@pytest.mark.parametrize("name", ["KINECT_UPPER_10", "FULL_BODY_21"])
def test_spheres_cover_random_poses_up_to_max_length(name):
    from iamp_jax import human

    sk = getattr(human, name)
    rng = np.random.default_rng(1)
    for scale in (1.0, 0.999, 0.8, 0.5, 0.2, 1e-3):
        for _ in range(3):
            assert _uncovered(sk, _random_pose(sk, rng, scale), rng) <= 1e-9, scale
    # the chain rule: spacing at most the capsule radius, both end joints carry a sphere
    ja, jb, u, rad = sk.sphere_weights()
    start = 0
    for r, k, L in zip(sk.segment_radii, sk.segment_spheres, sk.segment_max_lengths):
        uu = u[start : start + k]
        assert uu[0] == 0 and uu[-1] == 1 and L / (k - 1) <= r + 1e-12
        np.testing.assert_allclose(rad[start : start + k], np.sqrt(r**2 + (L / (k - 1) / 2) ** 2))
        start += k


def test_presets_cover_the_tallest_subject():
    from iamp_jax.human._skeleton import MAX_SUBJECT_HEIGHT, TRACKING_MARGIN

    sk = KINECT_UPPER_10
    H = MAX_SUBJECT_HEIGHT
    forearm = sk.segments.index((4, 6))
    upper = sk.segments.index((2, 4))
    assert sk.segment_max_lengths[forearm] >= 0.146 * H + TRACKING_MARGIN - 1e-9
    assert sk.segment_max_lengths[upper] >= 0.186 * H + TRACKING_MARGIN - 1e-9
    assert H >= 2.0


def test_old_sparse_spheres_leave_gaps_and_are_refused():
    from iamp_jax.human import Skeleton

    sk = KINECT_UPPER_10
    old = Skeleton(
        "old", sk.joints, sk.segments, sk.segment_radii, (2, 2, 2, 3, 3, 3, 3, 2, 2), sk.hands
    )
    rng = np.random.default_rng(2)
    pose = _random_pose(sk, rng, 0.9)
    assert _uncovered(old, pose, rng) > 0.01  # the test detects gaps of centimetres
    with pytest.raises(ValueError, match=r"segment 0 \(0, 1\) needs at least 5 spheres"):
        Skeleton(
            "bad", sk.joints, sk.segments, sk.segment_radii, old.segment_spheres, sk.hands,
            sk.segment_max_lengths,
        )  # fmt: skip


def test_human_spheres_shape_follows_the_cover():
    hs = human_spheres(_prediction(), KINECT_UPPER_10, np.array([0.1, 0.2]))
    assert hs.means.shape[2] == sum(KINECT_UPPER_10.segment_spheres) == 61
