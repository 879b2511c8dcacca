"""Calibrated prediction (docs/design.md §5.15): the predicted Gaussians cover the true future.

A small predictor is trained on a few synthetic subjects (its variance scales are fitted
on one of them, held out inside ``fit``) and scored on other, held-out subjects.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from iamp_jax.human import KINECT_UPPER_10, synthetic
from iamp_jax.planner import human_spheres
from iamp_jax.predict import (
    IntentionPredictor,
    PredictorConfig,
    evaluate,
    format_evaluation,
    spgp_predict,
)
from iamp_jax.predict._calibration import coverage, hdr_level

CFG = PredictorConfig(
    spgp_steps=25, ivm_sigma=5.0, ivm_lam=1e-3, ivm_now_weight=0.0, max_windows=80, progress=False
)


@pytest.fixture(scope="module")
def fitted():
    db = synthetic.table_task(seed=1, order="0->1->2->3", n_subjects=10, demos_per_subject=1)
    train, test = db.split_by_subject([f"s{k:02d}" for k in range(3, 10)])
    return IntentionPredictor().fit(train, CFG), test


def test_held_out_subjects_are_covered(fitted):
    pred, test = fitted
    res = evaluate(pred, test, step=2, n_samples=500)
    cal = res["calibration"]
    print("calibration", cal, "hands", res["calibration_hands"], "scale", pred.calibration_scale_)
    # never narrower than nominal by more than 2 points (the safety side); on this tiny
    # training set (3 subjects x 1 demo) the SPGP latent variance is wide, so it over-
    # covers. On 4 x 2 training demos of the 1x4 task it measured 0.91 / 0.93 / 0.99.
    for q in (0.9, 0.95, 0.99):
        assert cal[q] >= q - 0.02, cal
    assert cal[0.5] < 0.9, cal  # not trivially everything
    assert set(res["calibration_by_lead"]) == {0.5, 0.9, 0.95, 0.99}
    assert len(res["calibration_by_lead"][0.9]) == pred.config_.features.n_f
    # the hands by lead time: the predicted sd beside the RMS error of the mean, both
    # growing from the first lead to the last (the further ahead, the less is known)
    n_f = pred.config_.features.n_f
    sd, err = np.array(res["hand_sd_cm_by_lead"]), np.array(res["hand_rmse_cm_by_lead"])
    assert sd.shape == err.shape == (n_f,) and np.all(sd > 0) and np.all(err > 0)
    assert sd[-1] > sd[0] and err[-1] > 2 * err[0], (sd, err)
    assert len(res["calibration_hands_by_lead"][0.9]) == n_f
    text = format_evaluation(res, n_f=n_f, fps=pred.fps_)
    assert "predicted hand sd / RMS error" in text and "coverage by lead" in text


def test_hand_spread_is_the_mixtures_sd_and_the_means_error():
    """Two equally likely actions whose means sit +-d apart, each with variance v: the
    mixture's variance is v + d^2, and a truth at one mean is d from the mixture mean."""
    from iamp_jax.predict._evaluate import _hand_spread

    N, A, n_f, J = 5, 2, 3, 2
    d, v = 0.04, 0.03**2
    M = np.zeros((N, A, n_f, J, 3))
    M[:, 0], M[:, 1] = d, -d
    V = np.full((N, A, n_f, J, 3), v)
    W = np.full((N, A), 0.5)
    X = np.full((N, n_f, J, 3), d)
    sd, err = _hand_spread(W, M, V, X, [1])
    np.testing.assert_allclose(sd, np.sqrt(v + d**2))
    np.testing.assert_allclose(err, d)


def test_scale_fit_on_a_training_subject(fitted):
    from iamp_jax.predict._uncertainty import _scales_from

    pred, test = fitted
    train = synthetic.table_task(seed=1, order="0->1->2->3", n_subjects=3, demos_per_subject=1)
    hold, _ = train.split_by_subject(["s00", "s01"])  # s02, a subject trained on
    scale, report = _scales_from(pred, hold, dataclasses.replace(CFG, calibration_step=3))
    assert scale.shape == (CFG.features.n_f,) and np.all(scale >= 1.0) and np.all(scale <= 64)
    assert report["holdout_subjects"] == ["s02"]


def test_hdr_level_is_uniform_for_samples_of_the_mixture():
    rng = np.random.default_rng(0)
    N, A = 3000, 3
    w = rng.dirichlet(np.ones(A), N)
    mean = rng.normal(0, 0.1, (N, A, 3))
    var = rng.uniform(1e-4, 4e-3, (N, A, 3))
    c = np.array([rng.choice(A, p=p) for p in w])
    x = mean[np.arange(N), c] + np.sqrt(var[np.arange(N), c]) * rng.normal(size=(N, 3))
    cov = coverage(hdr_level(w, mean, var, x, n_samples=1000))
    for q, got in cov.items():
        assert abs(got - q) < 0.03, cov
    # one Gaussian: the chi-square(3) CDF of the Mahalanobis distance
    from scipy.stats import chi2

    u = hdr_level(np.ones((N, 1)), mean[:, :1], var[:, :1], x, n_samples=4000)
    d2 = np.sum((x - mean[:, 0]) ** 2 / var[:, 0], 1)
    assert np.mean(np.abs(u - chi2.cdf(d2, 3))) < 0.01


def _window(test, s=30):
    d = test[0]
    return d, d.positions[s - 9 : s + 1], d.valid[s - 9 : s + 1]


def test_unseen_action_gets_the_catch_all(fitted):
    pred, test = fitted
    d, pos, valid = _window(test)
    out = pred.predict(pos, [0, 0, 0, 0], valid=valid)  # only take_0 is seen at start
    p = np.asarray(out.action_proba)
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-6)
    model = pred.models_[(0, 0, 0, 0)]
    seen = np.zeros(4, bool)
    seen[np.asarray(model.class_index)] = True
    assert not seen.all()
    np.testing.assert_allclose(p[~seen].sum(), CFG.unseen_weight, rtol=1e-5)
    broad = np.asarray(out.var)[~seen]
    assert np.all(broad > np.asarray(out.var)[seen].max(0)[None] * 0.99)
    from iamp_jax.human import fill_invalid
    from iamp_jax.predict._baselines import damped_velocity

    prior = damped_velocity(fill_invalid(np.nan_to_num(pos), valid), CFG.features.n_f, pred.fps_,
                            pred.calibration_.gain, pred.velocity_frames_)  # fmt: skip
    np.testing.assert_allclose(
        np.asarray(out.mean)[~seen], np.broadcast_to(np.asarray(prior), broad.shape), atol=1e-5
    )  # the catch-all follows the prior; fmt: skip


def test_variance_is_the_spgps_less_the_target_noise_plus_sensing(fitted):
    """var = max(latent + noise - N_k, 0) + sensing (tracked anchor, scales 1): the SPGPs'
    variance of the observed future, less the sensing error's part in it, plus the
    anchor's sensing variance."""
    pred, test = fitted
    d, pos, valid = _window(test)
    key = (0, 0, 0, 0)
    out = pred.predict(pos, list(key), valid=valid)
    assert float(out.anchor_age) == 0.0
    m = pred.models_[key]
    from iamp_jax.human import fill_invalid, frame_features

    F = frame_features(
        fill_invalid(pos, valid), pred.fps_, pred.objects_, pred.skeleton_.hands, CFG.features
    )
    x = F.reshape(1, -1)
    _, lat = jax.vmap(lambda p: spgp_predict(p, x))(m.spgp)
    _, tot = jax.vmap(lambda p: spgp_predict(p, x, noise=True))(m.spgp)
    a = int(np.asarray(m.class_index)[0])
    lat, tot = np.asarray(lat)[a, 0], np.asarray(tot)[a, 0]
    assert np.all(tot > lat)
    var = np.asarray(out.var)[a].reshape(-1)
    sens = np.tile(np.asarray(pred.calibration_.sensing_var).reshape(-1), CFG.features.n_f)
    noise = np.asarray(pred.calibration_.target_noise).reshape(-1)
    assert noise.shape == var.shape and np.all(noise > 0)
    np.testing.assert_allclose(var, np.maximum(tot - noise, 0) + sens, rtol=2e-5, atol=1e-9)
    assert np.all(var >= sens * (1 - 1e-6))


def test_target_noise_is_the_sensing_errors_change_over_the_lead():
    """Oracle: white jitter of sd j on top of a per-subject bias gives N_k = 2 j^2 at every
    lead k (the bias cancels); an error that drifts linearly at rate r adds (r k)^2."""
    from iamp_jax.human import Demonstration, MotionDatabase
    from iamp_jax.predict._uncertainty import _target_noise

    rng = np.random.default_rng(0)
    T, J, j, r = 4000, KINECT_UPPER_10.n_joints, 0.01, 0.002
    truth = np.cumsum(rng.normal(0, 0.01, (T, J, 3)), 0)
    demos = []
    for s, drift in enumerate((0.0, r)):
        bias = rng.normal(0, 0.05, (1, J, 3))
        ramp = drift * np.arange(T)[:, None, None]
        obs = truth + bias + ramp + rng.normal(0, j, (T, J, 3))
        demos.append(Demonstration(obs, np.zeros(T, int), fps=15.0, truth=truth, subject=f"s{s}"))
    n_f = CFG.features.n_f
    for d, extra in zip(demos, (0.0, r)):
        N = _target_noise(MotionDatabase((d,), KINECT_UPPER_10, ("a",)), CFG)
        k = np.arange(1, n_f + 1)[:, None, None]
        expect = 2 * j**2 + (extra * k) ** 2
        assert N.shape == (n_f, J, 3)
        np.testing.assert_allclose(N.mean((1, 2)), expect[:, 0, 0], rtol=0.05)
    # without truth: 2 jitter^2 of the configured body and hand jitter
    plain = MotionDatabase((dataclasses.replace(demos[0], truth=None),), KINECT_UPPER_10, ("a",))
    N = _target_noise(plain, CFG)
    body, hand = CFG.sensing_jitter
    np.testing.assert_allclose(N[:, 0], 2 * body**2)
    np.testing.assert_allclose(N[:, list(KINECT_UPPER_10.hands)], 2 * hand**2)


def test_growth_past_horizon_is_monotone(fitted):
    pred, test = fitted
    d, pos, valid = _window(test)
    out = pred.predict(pos, [0, 0, 0, 0], valid=valid)
    times = np.linspace(0.0, 4.0, 81)
    mean, var = out.at(times, current=out.anchor)
    var = np.asarray(var)
    past = times >= out.horizon
    dv = np.diff(var[:, past], axis=1)
    assert np.all(dv >= 0)  # never shrinks past the horizon (float32 steps may round to 0)
    assert np.all(var[:, -1] > var[:, np.argmax(past)])  # and grows for every channel
    np.testing.assert_allclose(
        np.asarray(mean)[:, past],
        np.broadcast_to(np.asarray(out.mean)[:, -1:], mean[:, past].shape),
    )  # the mean holds the last predicted frame
    h = list(KINECT_UPPER_10.hands)
    assert np.all(var[:, -1, h, 0] > 2 * np.asarray(out.var)[:, -1, h, 0])  # hands: wider
    b = np.asarray(pred.calibration_.growth_power)
    assert np.all((b >= 0.5) & (b <= 2.0))


def test_anchor_age_inflates_the_variance_without_recompiling(fitted):
    pred, test = fitted
    d, pos, valid = _window(test)
    fresh = pred.predict(pos, [0, 0, 0, 0], valid=valid)
    assert float(fresh.anchor_age) == 0.0
    pos2, valid2 = pos.copy(), valid.copy()
    valid2[-6:] = False  # the last 6 frames dropped out
    pos2[-6:] = np.nan
    stale = pred.predict(pos2, [0, 0, 0, 0], valid=valid2)
    assert float(stale.anchor_age) == pytest.approx(6 / 15)
    # the same stale window without the growth model: the age adds D(age) everywhere
    cal = pred.calibration_
    pred.calibration_ = dataclasses.replace(cal, growth_coef=jnp.zeros_like(cal.growth_coef))
    try:
        no_age = pred.predict(pos2, [0, 0, 0, 0], valid=valid2)
    finally:
        pred.calibration_ = cal
    assert np.all(np.asarray(stale.var) > np.asarray(no_age.var))
    # the SPGP sees a different (filled) window, so its own variance may differ a little
    assert np.mean(np.asarray(stale.var) > np.asarray(fresh.var)) > 0.8
    np.testing.assert_allclose(np.asarray(stale.anchor), pos[-7], atol=1e-6)
    # a jitted consumer does not retrace when the age changes (a traced leaf)
    traces = []

    @jax.jit
    def total(p):
        traces.append(1)
        return jnp.sum(p.var) + p.anchor_age

    total(fresh), total(stale)
    assert len(traces) == 1


def test_human_spheres_current_pose_gets_the_sensing_variance(fitted):
    pred, test = fitted
    d, pos, valid = _window(test)
    out = pred.predict(pos, [0, 0, 0, 0], valid=valid)
    hs = human_spheres(out, KINECT_UPPER_10, np.array([0.0, 3.0]), current=out.anchor)
    ja, jb, u, _ = KINECT_UPPER_10.sphere_weights()
    sv = np.asarray(out.current_var())
    ref = ((1 - u) ** 2)[:, None] * sv[ja] + (u**2)[:, None] * sv[jb]
    np.testing.assert_allclose(np.asarray(hs.covs)[:, 0], np.broadcast_to(ref, hs.covs[:, 0].shape),
                               rtol=1e-5)  # fmt: skip
    assert np.all(np.asarray(hs.covs)[:, 0] > 1e-5)  # not the old 1e-8
    # past the horizon the spheres keep growing (not frozen at the last frame)
    last = human_spheres(out, KINECT_UPPER_10, np.array([out.horizon]), current=out.anchor)
    assert np.all(np.asarray(hs.covs)[:, 1] > np.asarray(last.covs)[:, 0])


def test_save_load_keeps_the_calibration_and_refuses_old_files(fitted, tmp_path):
    pred, test = fitted
    path = pred.save(tmp_path / "p.npz")
    back = IntentionPredictor.load(path)
    d, pos, valid = _window(test)
    a = pred.predict(pos, [0, 0, 0, 0], valid=valid)
    b = back.predict(pos, [0, 0, 0, 0], valid=valid)
    np.testing.assert_allclose(np.asarray(a.var), np.asarray(b.var), rtol=1e-6)
    np.testing.assert_allclose(back.calibration_scale_, pred.calibration_scale_)
    from iamp_jax._archive import read_archive, write_archive
    from iamp_jax.predict._predictor import PREDICTOR_FORMAT_VERSION as V

    header, arrays = read_archive(path, "iamp_jax.IntentionPredictor", V)
    write_archive(tmp_path / "old.npz", "iamp_jax.IntentionPredictor", V - 1, header, arrays)
    with pytest.raises(
        ValueError, match=f"format version {V - 1}; this iamp-jax reads version {V}"
    ):
        IntentionPredictor.load(tmp_path / "old.npz")


def test_config_validation():
    with pytest.raises(ValueError, match="unseen_weight"):
        PredictorConfig(unseen_weight=1.5)
    with pytest.raises(ValueError, match="calibration_levels"):
        dataclasses.replace(CFG, calibration_levels=(0.9, 1.0))
    with pytest.raises(ValueError, match="spgp_variance"):
        PredictorConfig(spgp_variance="loo")


def test_spgp_variance_scales_move_the_variance_towards_nominal(fitted):
    """The SPGP channel scales (left-out training subjects) are positive, change only the
    variance, and bring the held-out hands' 90 % coverage closer to nominal than the FITC
    variance does ("none")."""
    pred, test = fitted
    spgp = next(iter(pred.models_.values())).spgp
    assert spgp.var_scale is not None and np.all(np.asarray(spgp.var_scale) > 0)
    db = synthetic.table_task(seed=1, order="0->1->2->3", n_subjects=10, demos_per_subject=1)
    train, _ = db.split_by_subject([f"s{k:02d}" for k in range(3, 10)])  # as in ``fitted``
    plain = IntentionPredictor().fit(train, dataclasses.replace(CFG, spgp_variance="none"))
    assert next(iter(plain.models_.values())).spgp.var_scale is None
    d, pos, valid = _window(test)
    a = pred.predict(pos, [0, 0, 0, 0], valid=valid)
    b = plain.predict(pos, [0, 0, 0, 0], valid=valid)
    np.testing.assert_allclose(np.asarray(a.mean), np.asarray(b.mean), atol=1e-5)
    assert not np.allclose(np.asarray(a.var), np.asarray(b.var))
    off = [abs(evaluate(p, test, step=4, n_samples=300)["calibration_hands"][0.9] - 0.9)
           for p in (pred, plain)]  # fmt: skip
    print("90 % coverage off nominal, group_loo vs none", off)
    assert off[0] < off[1], off
