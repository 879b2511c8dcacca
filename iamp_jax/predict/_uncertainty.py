"""Fitting the predictive-variance model on training data (docs/design.md §5.15).

The ``_predictor`` module docstring states the model; this module estimates its parts from
training demonstrations with truth: the sensing variance of a tracked pose, the growth
model D(t) = a t^b, the sensing error's part in the SPGPs' targets, and the optional
per-lead-time scales from held-out training subjects.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..human import MotionDatabase, fill_demonstration
from ._calibration import hdr_level

if TYPE_CHECKING:
    from ._predictor import PredictorConfig

__all__ = []


def _sensing_var(db: MotionDatabase, cfg: PredictorConfig) -> np.ndarray:
    """(J, 3) variance of a tracked pose about the truth, m^2 (see the module docstring).

    With truth, ``observed - truth`` splits per (subject, joint, axis) into its mean (the
    subject's bias) and the spread about it (jitter, depth noise, inferred joints). The
    spread is kept per joint and axis (it is well estimated from many frames); the bias
    variance is pooled over subjects, joints and axes, since a few subjects give only a
    few bias draws per joint, and the Kinect bias has one scale for the whole skeleton.
    """
    J = db.skeleton.n_joints
    if all(d.truth is not None for d in db):
        spread, n_spread, bias = np.zeros((J, 3)), np.zeros((J, 1)), []
        for subj in db.subjects:
            ds = [d for d in db if d.subject == subj]
            e = np.concatenate([np.asarray(d.positions) - d.truth for d in ds])
            v = np.concatenate([d.valid for d in ds])
            n = v.sum(0)[:, None]
            if not np.all(n > 1):
                continue
            e = np.where(v[..., None], e, 0.0)
            mu = e.sum(0) / n
            spread += np.sum(np.where(v[..., None], (e - mu) ** 2, 0.0), 0)
            n_spread += n - 1
            bias.append(mu)
        if bias:
            return spread / n_spread + np.mean(np.square(bias))
    jit_body, jit_hand = cfg.sensing_jitter
    jitter = np.full(J, jit_body)
    jitter[list(db.skeleton.hands)] = jit_hand
    return np.repeat((cfg.sensing_bias**2 + jitter**2)[:, None], 3, axis=1)


def _target_noise(db: MotionDatabase, cfg: PredictorConfig) -> np.ndarray:
    """(n_f, J, 3) ``N_k = E[(e_{t+k} - e_t)^2]``, the mean-square change of the sensing
    error ``e = observed - truth`` over k frames, m^2: what the SPGPs' targets hold that the
    truth's future does not.

    The SPGPs learn the residual of the *observed* future over the prior of the observed
    window, so their variance is that of ``xi_obs_{t+k} - xi_pred``. The prediction is
    scored against the truth: ``xi_true_{t+k} = xi_obs_{t+k} - e_{t+k}``. Write the anchor's
    error ``e_t``; its part in the prediction error is the same under both targets except
    through ``e_{t+k}``, so (the velocity term's cross terms aside)

        E[(xi_true - pred)^2] = E[(xi_obs - pred)^2] - E[(e_{t+k} - e_t)^2] + E[e_t^2],

    the SPGP variance less ``N_k`` plus the sensing variance. Adding the sensing variance
    alone, as the model did before, counted the white part of the sensor's error 3 times
    instead of once (2 jitter^2 too many: on the synthetic hands, 2.4 cm^2 at the first
    lead time, where the whole error is 1.8 cm^2). A per-subject bias cancels in N_k, as
    it does in the targets.

    With truth, N_k is measured over every pair of tracked frames k apart, per joint and
    axis. Without truth, the jitter of docs/design.md §6 is taken as white: N_k = 2
    jitter^2 at every k.
    """
    n_f = cfg.features.n_f
    J = db.skeleton.n_joints
    if all(d.truth is not None for d in db):
        total, count = np.zeros((n_f, J, 3)), np.zeros((n_f, J, 1))
        for d in db:
            e = np.asarray(d.positions, np.float64) - d.truth
            v = np.asarray(d.valid, bool)
            for k in range(1, n_f + 1):
                if len(e) <= k:
                    break
                both = (v[k:] & v[:-k])[..., None]
                total[k - 1] += np.sum(np.where(both, (e[k:] - e[:-k]) ** 2, 0.0), 0)
                count[k - 1] += both.sum(0)
        if np.all(count > 0):
            return total / count
    jit_body, jit_hand = cfg.sensing_jitter
    jitter = np.full(J, jit_body)
    jitter[list(db.skeleton.hands)] = jit_hand
    return np.broadcast_to(2 * jitter[None, :, None] ** 2, (n_f, J, 3)).copy()


def _fit_growth(db: MotionDatabase, cfg: PredictorConfig, sensing) -> tuple[np.ndarray, ...]:
    """Power law D(t) = a t^b (J, 3) fitted to the mean-square displacement over t.

    Uses the truth when every demonstration has it; otherwise the filled observations,
    less twice the jitter part of the sensing variance.
    """
    n_f, fps = cfg.features.n_f, float(db[0].fps)
    have_truth = all(d.truth is not None for d in db)
    J = db.skeleton.n_joints
    msd = np.zeros((n_f, J, 3))
    count = np.zeros(n_f)
    for d in db:
        x = d.truth if have_truth else fill_demonstration(d)
        for k in range(1, n_f + 1):
            if len(x) > k:
                msd[k - 1] += np.sum((x[k:] - x[:-k]) ** 2, 0)
                count[k - 1] += len(x) - k
    msd /= np.maximum(count, 1)[:, None, None]
    if not have_truth:
        jitter = np.asarray(sensing) - cfg.sensing_bias**2
        msd = msd - 2 * np.maximum(jitter, 0.0)[None]
    msd = np.maximum(msd, 1e-10)
    lt = np.log(np.arange(1, n_f + 1) / fps)
    ly = np.log(msd)
    if n_f > 1:
        ltc = lt - lt.mean()
        b = np.einsum("k,kjd->jd", ltc, ly - ly.mean(0)) / np.sum(ltc**2)
        b = np.clip(b, 0.5, 2.0)
    else:
        b = np.ones((J, 3))
    a = np.exp(np.mean(ly - b[None] * lt[:, None, None], axis=0))
    return a, b


def _replay(pred, db: MotionDatabase, step: int):
    """Yield ``(s, demo, prediction, truth (n_f, J, 3), anchor_error (J, 3))`` per window.

    The truth is the noise-free future when the data has it, else the filled observation.
    ``anchor_error`` is the anchor pose minus the truth at the anchor's (last tracked)
    frame: the sensing error of the pose the prediction starts from.
    """
    from ..task import progress_states

    cfg = pred.config_.features
    n_p, n_f, A = cfg.n_p, cfg.n_f, db.n_actions
    J = db.skeleton.n_joints
    for d in db:
        prog = progress_states(d.labels, A)
        ref = d.truth if d.truth is not None else fill_demonstration(d)
        for s in range(n_p - 1, d.n_frames - n_f, step):
            w = slice(s - n_p + 1, s + 1)
            if not d.valid[w].any(0).all():
                continue
            out = pred.predict(d.positions[w], prog[s], valid=d.valid[w])
            last = s - n_p + 1 + np.max(np.where(d.valid[w], np.arange(n_p)[:, None], -1), 0)
            err = np.asarray(out.anchor) - ref[last, np.arange(J)]
            yield s, d, out, ref[s + 1 : s + 1 + n_f], err


def _collect(pred, db: MotionDatabase, step: int, shift: bool = False):
    """Stacked mixture cases of a replay: weights (N, A), mean/var (N, A, n_f, J, 3), truth.

    With ``shift`` the truth is moved by the anchor's sensing error (the errors of the
    motion alone; for diagnostics).
    """
    w, m, v, x = [], [], [], []
    for _, _, out, fut, err in _replay(pred, db, step):
        w.append(np.asarray(out.action_proba))
        m.append(np.asarray(out.mean))
        v.append(np.asarray(out.var))
        x.append(fut + err[None] if shift else fut)
    if not w:
        return None
    return np.stack(w), np.stack(m), np.stack(v), np.stack(x)


def _cases(w, m, v, x, k):
    """Flatten lead time k to HDR cases: (N J, A), (N J, A, 3), (N J, A, 3), (N J, 3)."""
    N, A, _, J, _ = m.shape
    ww = np.repeat(w, J, axis=0)
    mm = m[:, :, k].transpose(0, 2, 1, 3).reshape(N * J, A, 3)
    vv = v[:, :, k].transpose(0, 2, 1, 3).reshape(N * J, A, 3)
    return ww, mm, vv, x[:, k].reshape(N * J, 3)


def _fit_scales(db: MotionDatabase, cfg: PredictorConfig):
    """Per-lead-time scales s_k of the motion variance from held-out TRAINING subjects.

    fit is rerun (uncalibrated) without the last ``calibration_holdout`` of the training
    subjects, and their windows are replayed against the truth. The scale multiplies the
    motion part of the variance (SPGP latent + noise + D(anchor age)); the sensing part
    stays as estimated (pooled over all training subjects). s_k is the smallest scale in
    [1, 64] (bisection on log s, up to 1500 joint cases per lead time, 256 Monte Carlo
    draws) at which the HDR coverage at lead time k reaches every level of
    ``calibration_levels``. The floor of 1 keeps the variance at or above the model's own:
    the scales only widen a prediction that the held-out subjects show to be too narrow
    (one held-out subject gives few per-subject bias draws, too few to narrow it safely).
    """
    import warnings

    n_f = cfg.features.n_f
    subjects = db.subjects
    if len(subjects) >= 2:
        k = min(len(subjects) - 1, max(1, int(round(cfg.calibration_holdout * len(subjects)))))
        train, hold = db.split_by_subject(subjects[-k:])
    elif len(db) >= 2:
        warnings.warn(
            "only one training subject: the variance scales are fitted on one of its "
            "demonstrations, which underestimates the error on new subjects; train on "
            "two or more subjects.",
            stacklevel=3,
        )
        train = dataclasses.replace(db, demonstrations=tuple(db.demonstrations[:-1]))
        hold = dataclasses.replace(db, demonstrations=tuple(db.demonstrations[-1:]))
    else:
        warnings.warn("one demonstration: no variance calibration (scales 1).", stacklevel=3)
        return np.ones(n_f), None
    from ._predictor import IntentionPredictor  # the scales refit a predictor

    sub = IntentionPredictor().fit(train, dataclasses.replace(cfg, calibrate=False, progress=False))
    return _scales_from(sub, hold, cfg)


def _scales_from(sub, hold, cfg: PredictorConfig, n_samples: int = 256, max_cases: int = 1500):
    """The bisection of ``_fit_scales`` for a fitted sub-predictor and held-out data."""
    import time
    import warnings

    n_f = cfg.features.n_f
    t0 = time.perf_counter()
    got = _collect(sub, hold, cfg.calibration_step)
    t_replay = time.perf_counter() - t0
    if got is None:
        warnings.warn("no held-out window to calibrate on: scales 1.", stacklevel=3)
        return np.ones(n_f), None
    w, m, v, x = got
    # the scale multiplies the motion part only: var = s (var - sensing) + sensing
    sens = np.asarray(sub.calibration_.sensing_var)
    v_motion = np.maximum(v - sens, 0.0)
    rng = np.random.default_rng(cfg.seed)
    keep = np.sort(rng.permutation(len(w) * sens.shape[0])[:max_cases])  # cases per lead
    sens_case = np.tile(sens, (len(w), 1))[keep]  # (N J, 3), the order of _cases
    cases = [tuple(a[keep] for a in _cases(w, m, v_motion, x, k)) for k in range(n_f)]
    ww, mm, vv, xx = (np.concatenate([c[i] for c in cases]) for i in range(4))
    lead = np.concatenate([np.full(len(c[3]), k) for k, c in enumerate(cases)])
    per_lead = np.bincount(lead, minlength=n_f)
    levels = np.asarray(cfg.calibration_levels)
    sens_case = np.concatenate([sens_case] * n_f)[:, None]
    lo, hi = np.zeros(n_f), np.full(n_f, np.log(64.0))
    t0 = time.perf_counter()
    for _ in range(9):
        mid = 0.5 * (lo + hi)
        s_case = np.exp(mid)[lead][:, None, None]
        u = hdr_level(ww, mm, vv * s_case + sens_case, xx, n_samples=n_samples, seed=cfg.seed)
        cov = np.stack([np.bincount(lead, u <= q, minlength=n_f) for q in levels], 1)
        good = np.all(cov / per_lead[:, None] >= levels[None], axis=1)
        hi = np.where(good, mid, hi)
        lo = np.where(good, lo, mid)
    scale = np.where(hi >= np.log(64.0) - 1e-9, 64.0, np.exp(hi))
    report = dict(
        replay_s=t_replay,
        bisection_s=time.perf_counter() - t0,
        holdout_subjects=list(hold.subjects),
        windows=int(len(w)),
        scale=[float(a) for a in scale],
    )
    return scale, report
