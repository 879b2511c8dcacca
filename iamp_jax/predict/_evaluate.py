"""Held-out evaluation of an IntentionPredictor, as in the paper's Table I (VII)."""

from __future__ import annotations

import time
from functools import partial

import jax
import numpy as np
from tqdm.auto import tqdm

from .. import metrics
from ..human import MotionDatabase, feature_groups, fill_demonstration, window_features, windows
from ..task import next_actions, progress_key, progress_states
from ._baselines import constant_velocity, hold_still, one_nn_dtw
from ._calibration import LEVELS, coverage, expected_calibration_error, hdr_level
from ._series import scaling

__all__ = ["evaluate", "format_evaluation"]


@partial(jax.jit, static_argnames=("fps", "hands", "config"))
def _window(positions, valid, objects, *, fps, hands, config):
    return window_features(positions, valid, fps, objects, hands, config)


def _moving_hand(fut, now, hands):
    return max(hands, key=lambda j: np.linalg.norm(fut[-1, j] - now[j]))


def evaluate(
    pred,
    db: MotionDatabase,
    step: int = 2,
    levels=LEVELS,
    n_samples: int = 1000,
    train: MotionDatabase | None = None,
    baseline_windows: int = 3000,
    progress: bool = False,
) -> dict:
    """Replay every window of ``db`` through ``pred.predict`` and score it, beside baselines.

    The MHD follows the paper: over the next 1 s (n_f frames), the moving hand (the hand
    that travels farther in the ground truth) compares the mixture mean
    ``HumanPrediction.mixture_mean()`` with the noise-free truth. The same windows are
    scored for the baselines (``_baselines``): constant velocity (a line through the last 3
    frames) and holding still. With ``train`` (the training database), the action is
    also classified by 1-NN DTW on the same window features, scaled per group of
    channels like the IVM's inputs, among the training windows of the same progress
    state (at most ``baseline_windows`` of them, uniformly). Windows that lie entirely
    inside a tracking dropout are skipped (the predictor refuses them).

    Calibration (docs/design.md §5.15): for every window, joint and lead time, the true
    future position is scored against the predicted eq. 4 mixture of that joint (3-D,
    the per-action diagonal Gaussians weighted by p(c | F, p)). It lies in the mixture's
    q highest-density region iff its HDR level ``u`` (``_calibration.hdr_level``, Monte
    Carlo with ``n_samples`` draws) is at most q; a calibrated predictor covers a
    fraction q.

    Args:
      pred: a fitted IntentionPredictor.
      db: test demonstrations, with ``truth`` (e.g. held-out subjects of the synthetic
        task) or without (real data): then the filled observations are the reference,
        their sensing noise included, and the result says ``reference="observed"``.
      step: evaluate every step-th frame.
      levels: nominal HDR levels q to report.
      n_samples: Monte Carlo draws per HDR level.
      train: optional training database, for the 1-NN DTW baseline.
      baseline_windows: cap on the 1-NN DTW reference windows per progress state.
      progress: show a tqdm progress bar over the test demonstrations.

    Returns:
      dict with ``windows``, ``mhd_cm`` (mean), ``mhd_cm_median``, ``mhd_cv_cm`` and
      ``mhd_hold_cm`` (the baselines on the same windows), ``mhd_vs_cv`` (ratio of the
      means), ``action_acc`` (argmax of p(c | F, p) equals the label), ``action_ece``
      (its expected calibration error, ``_calibration.expected_calibration_error``) and, with
      ``train``, ``action_acc_1nn_dtw``; ``next_true_p`` (mean probability of the true
      next action), ``next_true_p_gt_0.9`` (fraction above 0.9), latency ``p50_ms`` /
      ``p99_ms`` of ``predict`` (the first, compiling call per progress state excluded),
      ``calibration`` ``{q: coverage}`` over all joints and lead times,
      ``calibration_by_lead`` ``{q: [coverage at lead 1 .. n_f frames]}``,
      ``calibration_hands`` ``{q: coverage}`` on the hand joints and
      ``calibration_hands_by_lead`` per lead; ``hand_sd_cm_by_lead`` and
      ``hand_rmse_cm_by_lead`` (n_f lists): the predicted hands' mixture sd and the RMS
      error of the mixture mean, per axis (``_hand_spread``).
    """
    observed = any(d.truth is None for d in db)
    cfg = pred.config_.features
    n_p, n_f, A = cfg.n_p, cfg.n_f, db.n_actions
    hands = db.skeleton.hands
    fps = pred.fps_
    feat = partial(_window, fps=fps, hands=tuple(pred.skeleton_.hands), config=cfg)
    lat, nextp, acc, labels, served, F_test = [], [], [], [], [], []
    mhd = {"model": [], "cv": [], "hold": []}
    cw, cm, cv, cx = [], [], [], []
    for d in tqdm(db, desc="evaluate", unit="demo", disable=not progress, leave=False):
        prog, nx = progress_states(d.labels, A), next_actions(d.labels)
        raw = np.where(d.valid[..., None], d.positions, 0.0).astype(np.float32)
        ref = fill_demonstration(d) if observed else d.truth
        for s in range(n_p - 1, d.n_frames - n_f, step):
            w = slice(s - n_p + 1, s + 1)
            if not d.valid[w].any(0).all():
                continue
            warm = pred._serve(prog[s])[0] in pred._compiled  # first call per state compiles
            t0 = time.perf_counter()
            out = pred.predict(d.positions[w], prog[s], valid=d.valid[w])
            jax.block_until_ready(out.mean)
            if warm:
                lat.append(time.perf_counter() - t0)
            acc.append(int(np.argmax(out.action_proba)) == d.labels[s])
            labels.append(d.labels[s])
            served.append(pred._serve(prog[s])[0])
            if nx[s] >= 0:
                nextp.append(float(out.next_action_proba[nx[s]]))
            fut = ref[s + 1 : s + 1 + n_f]
            h = _moving_hand(fut, ref[s], hands)
            F, pose = feat(raw[w], d.valid[w], pred.objects_)
            if train is not None:
                F_test.append(np.asarray(F))
            guesses = dict(
                model=np.asarray(out.mixture_mean()),
                cv=np.asarray(constant_velocity(pose, n_f, fps)),
                hold=np.asarray(hold_still(pose, n_f)),
            )
            for k, g in guesses.items():
                mhd[k].append(float(metrics.modified_hausdorff(g[:, h], fut[:, h])))
            cw.append(np.asarray(out.action_proba))
            cm.append(np.asarray(out.mean))
            cv.append(np.asarray(out.var))
            cx.append(fut)
    if not mhd["model"]:
        raise ValueError("no window of the test data could be evaluated.")
    lat_ms = np.array(lat or [np.nan]) * 1e3
    W, M, V, X = np.stack(cw), np.stack(cm), np.stack(cv), np.stack(cx)  # (N, A, n_f, J, 3)
    N, A_, _, J, _ = M.shape
    u = hdr_level(
        np.repeat(W, n_f * J, axis=0),
        M.transpose(0, 2, 3, 1, 4).reshape(-1, A_, 3),
        V.transpose(0, 2, 3, 1, 4).reshape(-1, A_, 3),
        X.reshape(-1, 3),
        n_samples=n_samples,
    ).reshape(N, n_f, J)
    by_lead = {float(q): [float(np.mean(u[:, k] <= q)) for k in range(n_f)] for q in levels}
    hj = list(hands)
    hands_by_lead = {
        float(q): [float(np.mean(u[:, k, hj] <= q)) for k in range(n_f)] for q in levels
    }
    sd_lead, err_lead = _hand_spread(W, M, V, X, hj)
    nextp = np.array(nextp)
    out = dict(
        reference="observed" if observed else "truth",
        windows=len(mhd["model"]),
        mhd_cm=100 * float(np.mean(mhd["model"])),
        mhd_cm_median=100 * float(np.median(mhd["model"])),
        mhd_cv_cm=100 * float(np.mean(mhd["cv"])),
        mhd_hold_cm=100 * float(np.mean(mhd["hold"])),
        mhd_vs_cv=float(np.mean(mhd["model"]) / np.mean(mhd["cv"])),
        action_acc=float(np.mean(acc)),
        action_ece=expected_calibration_error(W, np.array(labels)),
    )
    if train is not None:
        out["action_acc_1nn_dtw"] = _one_nn_accuracy(
            pred, train, np.stack(F_test), np.array(labels), served, baseline_windows
        )
    return dict(
        out,
        next_true_p=float(np.mean(nextp)) if len(nextp) else float("nan"),
        **{"next_true_p_gt_0.9": float(np.mean(nextp > 0.9)) if len(nextp) else float("nan")},
        p50_ms=float(np.percentile(lat_ms, 50)),
        p99_ms=float(np.percentile(lat_ms, 99)),
        calibration=coverage(u, levels),
        calibration_by_lead=by_lead,
        calibration_hands=coverage(u[:, :, hj], levels),
        calibration_hands_by_lead=hands_by_lead,
        hand_sd_cm_by_lead=[100 * float(x) for x in sd_lead],
        hand_rmse_cm_by_lead=[100 * float(x) for x in err_lead],
    )


def _hand_spread(W, M, V, X, hands):
    """Per lead time, over the windows, the hand joints and the 3 axes: the RMS of the eq. 4
    mixture's standard deviation (within-action variance plus the spread of the action
    means) and the RMS error of the mixture mean, m: how large the predicted hand is
    beside how far off its mean is.

    W (N, A) weights; M, V (N, A, n_f, J, 3) means and variances; X (N, n_f, J, 3) truth.
    Returns two (n_f,) arrays."""
    M, V, X = M[..., hands, :], V[..., hands, :], X[..., hands, :]
    mean = np.einsum("na,nakjc->nkjc", W, M)
    var = np.einsum("na,nakjc->nkjc", W, V + (M - mean[:, None]) ** 2)
    sd = np.sqrt(np.mean(var, axis=(0, 2, 3)))
    err = np.sqrt(np.mean((mean - X) ** 2, axis=(0, 2, 3)))
    return sd, err


def _one_nn_accuracy(pred, train, F_test, labels, served, cap) -> float:
    """1-NN DTW accuracy of test windows among the training windows of their state."""
    cfg = pred.config_.features
    Wt = windows(train, train.skeleton, cfg)
    A = train.n_actions
    keys = np.array(
        [
            hash(progress_key(progress_states(train[i].labels, A)[s]))
            for i, s in zip(Wt.demo, Wt.frame)
        ]
    )
    cur = np.array([train[i].labels[s] for i, s in zip(Wt.demo, Wt.frame)])
    O = 0 if train[0].objects is None else len(train[0].objects)
    groups, _ = feature_groups(cfg, train.skeleton.n_joints, len(train.skeleton.hands), O)
    mean, scale = scaling(Wt.F_prev, None, groups)
    rng = np.random.default_rng(0)
    hits = np.zeros(len(labels), bool)
    served_h = np.array([hash(k) for k in served])
    for k in np.unique(served_h):
        te = np.flatnonzero(served_h == k)
        tr = np.flatnonzero(keys == k)
        if len(tr) > cap:
            tr = rng.choice(tr, cap, replace=False)
        guess = one_nn_dtw((Wt.F_prev[tr] - mean) / scale, cur[tr], (F_test[te] - mean) / scale)
        hits[te] = guess == labels[te]
    return float(np.mean(hits))


def format_evaluation(res: dict, n_f: int | None = None, fps: float | None = None) -> str:
    """The figures of ``evaluate(...)`` as lines of text, each beside its baseline.

    ``n_f`` and ``fps`` (the predictor's horizon and frame rate) only label the horizon.
    """
    horizon = "the horizon" if n_f is None else f"the next {n_f} frames"
    if n_f is not None and fps is not None:
        horizon += f" ({n_f / fps:.2g} s)"
    ref = "the noise-free truth" if res.get("reference") == "truth" else "the observed track"
    cov = res.get("calibration", {})
    nn = res.get("action_acc_1nn_dtw")
    lines = [
        f"windows scored: {res['windows']} (against {ref})",
        f"moving hand MHD over {horizon}: {res['mhd_cm']:.1f} cm; constant velocity "
        f"{res['mhd_cv_cm']:.1f} cm, hold still {res['mhd_hold_cm']:.1f} cm (ratio to constant "
        f"velocity {res['mhd_vs_cv']:.2f})",
        f"current action accuracy: {res['action_acc']:.3f}"
        + ("" if nn is None else f"; 1-NN DTW {nn:.3f}")
        + ("" if "action_ece" not in res else f" (calibration error {res['action_ece']:.3f})"),
    ]
    if cov:
        qs = sorted(cov)
        lines.append(
            "coverage of the predicted "
            + "/".join(f"{100 * q:g}" for q in qs)
            + " % regions: "
            + " / ".join(f"{cov[q]:.3f}" for q in qs)
        )
    sd, err = res.get("hand_sd_cm_by_lead"), res.get("hand_rmse_cm_by_lead")
    if sd and err:
        n = len(sd)
        at = sorted({max(n // 2 - 1, 0), n - 1})
        when = lambda k: f"lead {k + 1}" + ("" if fps is None else f" ({(k + 1) / fps:.2g} s)")  # noqa: E731
        lines.append(
            "predicted hand sd / RMS error of its mean, per axis: "
            + "; ".join(
                f"{when(k)} {sd[k]:.1f} / {err[k]:.1f} cm ({sd[k] / err[k]:.2f}x)" for k in at
            )
        )
    by_lead = res.get("calibration_hands_by_lead", {})
    if 0.9 in by_lead:
        c = by_lead[0.9]
        lines.append(
            f"hands' 90 % coverage by lead: first {c[0]:.3f}, middle {c[len(c) // 2 - 1]:.3f}, "
            f"last {c[-1]:.3f}"
        )
    lines.append(f"predict() p50 / p99: {res['p50_ms']:.2f} / {res['p99_ms']:.2f} ms")
    return "\n".join(lines)
