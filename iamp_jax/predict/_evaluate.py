"""Held-out evaluation of an IntentionPredictor, as in the paper's Table I (VII)."""

from __future__ import annotations

import time

import jax
import numpy as np

from .. import metrics
from ..human import MotionDatabase
from ..task import next_actions, progress_states
from ._calibration import LEVELS, coverage, hdr_level

__all__ = ["evaluate"]


def evaluate(pred, db: MotionDatabase, step: int = 2, levels=LEVELS, n_samples: int = 1000) -> dict:
    """Replay every window of ``db`` through ``pred.predict`` and score it.

    The MHD follows the paper: over the next 1 s (n_f frames), the moving hand (the hand
    that travels farther in the ground truth) compares the mixture mean
    ``sum_c p(c) mean_c`` with the noise-free truth. Windows that lie entirely inside a
    tracking dropout are skipped (the predictor refuses them).

    Calibration (DESIGN.md 5.15): for every window, joint and lead time, the true
    future position is scored against the predicted eq. 4 mixture of that joint (3-D,
    the per-action diagonal Gaussians weighted by p(c | F, p)). It lies in the mixture's
    q highest-density region iff its HDR level ``u`` (``_calibration.hdr_level``, Monte
    Carlo with ``n_samples`` draws) is at most q; a calibrated predictor covers a
    fraction q.

    Args:
      pred: a fitted IntentionPredictor.
      db: test demonstrations with ``truth`` (e.g. held-out subjects of the synthetic task).
      step: evaluate every step-th frame.
      levels: nominal HDR levels q to report.
      n_samples: Monte Carlo draws per HDR level.

    Returns:
      dict with ``windows``, ``mhd_cm`` (mean), ``mhd_cm_median``, ``action_acc`` (argmax of
      p(c | F, p) equals the label), ``next_true_p`` (mean probability of the true next
      action), ``next_true_p_gt_0.9`` (fraction above 0.9), latency ``p50_ms`` /
      ``p99_ms`` of ``predict`` (the first, compiling call per progress state excluded),
      ``calibration`` ``{q: coverage}`` over all joints and lead times,
      ``calibration_by_lead`` ``{q: [coverage at lead 1 .. n_f frames]}`` and
      ``calibration_hands`` ``{q: coverage}`` on the hand joints.
    """
    if any(d.truth is None for d in db):
        raise ValueError("evaluate needs demonstrations with noise-free truth (synthetic data).")
    cfg = pred.config_.features
    n_p, n_f, A = cfg.n_p, cfg.n_f, db.n_actions
    hands = db.skeleton.hands
    lat, mhd, nextp, acc = [], [], [], []
    cw, cm, cv, cx = [], [], [], []
    for d in db:
        prog, nx = progress_states(d.labels, A), next_actions(d.labels)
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
            if nx[s] >= 0:
                nextp.append(float(out.next_action_proba[nx[s]]))
            fut = d.truth[s + 1 : s + 1 + n_f]
            h = max(hands, key=lambda j: np.linalg.norm(fut[-1, j] - d.truth[s, j]))
            mean = np.einsum(
                "a,atk->tk", np.asarray(out.action_proba), np.asarray(out.mean[:, :, h])
            )
            mhd.append(float(metrics.modified_hausdorff(mean, fut[:, h])))
            cw.append(np.asarray(out.action_proba))
            cm.append(np.asarray(out.mean))
            cv.append(np.asarray(out.var))
            cx.append(fut)
    if not mhd:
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
    nextp = np.array(nextp)
    return dict(
        windows=len(mhd),
        mhd_cm=100 * float(np.mean(mhd)),
        mhd_cm_median=100 * float(np.median(mhd)),
        action_acc=float(np.mean(acc)),
        next_true_p=float(np.mean(nextp)) if len(nextp) else float("nan"),
        **{"next_true_p_gt_0.9": float(np.mean(nextp > 0.9)) if len(nextp) else float("nan")},
        p50_ms=float(np.percentile(lat_ms, 50)),
        p99_ms=float(np.percentile(lat_ms, 99)),
        calibration=coverage(u, levels),
        calibration_by_lead=by_lead,
        calibration_hands=coverage(u[:, :, list(hands)], levels),
    )
