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
