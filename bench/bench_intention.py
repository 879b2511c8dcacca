"""The predicted person on people no choice looked at (issue 8/12): intention and regions.

For each synthetic arrangement (1x4, 2x2, 2x4) the predictor trains on 5 subjects and is
scored on 4 new ones (a seed block of its own), once per eq. 3 classifier
(``PredictorConfig.intention``: "ivm", "knn", "auto"), with every other setting at its
default except ``max_windows``. Per row:

- the current action on every second window, beside 1-NN DTW over every training window
  of the same progress state (``acc``, ``acc_1nn``), and the expected calibration error
  of the probabilities (``ece``);
- the hands' 90 / 95 / 99 % region coverage at every lead time: the worst deviation from
  nominal over the lead times (``worst_dev_*``, the acceptance band is 3 points) and the
  coverage at the first and last lead;
- the predicted hand sd beside the RMS error of the mixture mean at 0.5 s and 1.0 s
  (``sd_err_*``, target <= 1.5 at 1.0 s);
- the 1 s hand MHD beside constant velocity, the fit time and the ``predict`` p50.

GunPoint (sktime: one actor's hand, 2 actors in both splits) adds the classifiers alone
on the first third of each series, beside 1-NN DTW.

Run: python bench/bench_intention.py [--quick] [--json FILE]
"""

from __future__ import annotations

import time

import numpy as np
from _common import quick_main, report

from iamp_jax.human import synthetic
from iamp_jax.predict import DTWKNN, IVM, IntentionPredictor, PredictorConfig, evaluate
from iamp_jax.predict._baselines import one_nn_dtw
from iamp_jax.predict._calibration import expected_calibration_error

ORDERS = {"1x4": "(0,1)->(2,3)", "2x2": "(1,5)->(2,6)", "2x4": "(0,4)->(1,5)->(2,6)->(3,7)"}
"""The Table I orders of each arrangement (so that some progress states hold two actions)."""


def _lead_row(res, q):
    c = np.asarray(res["calibration_hands_by_lead"][q])
    return float(np.max(np.abs(c - q))), float(c[0]), float(c[-1])


def arrangement_row(arr, intention, seed, n_train=5, n_test=4, max_windows=200):
    db = synthetic.table_task(seed=seed, arrangement=arr, order=ORDERS[arr],
                              n_subjects=n_train + n_test, demos_per_subject=3)  # fmt: skip
    train, test = db.split_by_subject(list(db.subjects[n_train:]))
    cfg = PredictorConfig(progress=False, max_windows=max_windows, intention=intention)
    t0 = time.perf_counter()
    pred = IntentionPredictor().fit(train, cfg)
    fit_s = time.perf_counter() - t0
    res = evaluate(pred, test, step=2, train=train, n_samples=400)
    n_f = pred.config_.features.n_f
    sd, err = np.array(res["hand_sd_cm_by_lead"]), np.array(res["hand_rmse_cm_by_lead"])
    half = n_f // 2 - 1
    row = dict(data=f"synthetic {arr} {ORDERS[arr]}", intention=intention, seed=seed,
               windows=res["windows"], acc=res["action_acc"], acc_1nn=res["action_acc_1nn_dtw"],
               acc_minus_1nn=res["action_acc"] - res["action_acc_1nn_dtw"],
               ece=res["action_ece"])  # fmt: skip
    for q in (0.9, 0.95, 0.99):
        dev, first, last = _lead_row(res, q)
        row[f"worst_dev_{round(100 * q)}"] = dev
        row[f"cov_{round(100 * q)}_first_last"] = f"{first:.3f} / {last:.3f}"
    row.update(
        sd_err_05s=f"{sd[half]:.1f} / {err[half]:.1f} cm ({sd[half] / err[half]:.2f}x)",
        sd_err_10s=f"{sd[-1]:.1f} / {err[-1]:.1f} cm ({sd[-1] / err[-1]:.2f}x)",
        mhd_vs_cv=res["mhd_vs_cv"],
        knn_states=sum(v["served"] == "knn" for v in pred.intention_report_.values()),
        states=len(pred.intention_report_),
        fit_s=fit_s,
        p50_ms=res["p50_ms"],
    )
    return row


def gunpoint_first_third():
    """IVM, DTWKNN and 1-NN DTW on the first third of GunPoint's series."""
    from bench_predict import _sktime_set

    (Xtr, ytr), (Xte, yte) = _sktime_set("GunPoint")
    n = Xtr.shape[1] // 3
    Xtr, Xte = Xtr[:, :n], Xte[:, :n]
    rows, nll = [], {}
    nn = float(np.mean(one_nn_dtw(Xtr, ytr, Xte) == yte))
    for name, clf in (("ivm", IVM()), ("knn", DTWKNN())):
        t0 = time.perf_counter()
        clf.fit(Xtr, ytr)
        fit_s = time.perf_counter() - t0
        P = clf.predict_proba(Xte)
        yi = np.searchsorted(clf.classes_, yte)
        nll[name] = clf.cv_nll_
        rows.append(dict(data=f"GunPoint first {n} frames", intention=name,
                         acc=float(np.mean(np.argmax(P, 1) == yi)), acc_1nn=nn,
                         ece=expected_calibration_error(P, yi), cv_nll=clf.cv_nll_,
                         fit_s=fit_s))  # fmt: skip
    # "auto": the lower held-out NLL on the training series, as the predictor chooses
    pick = min(nll, key=lambda k: np.inf if nll[k] is None else nll[k])
    rows.append(dict(rows[["ivm", "knn"].index(pick)], intention=f"auto ({pick})"))
    return rows


def run(quick: bool = False, out: str | None = None):
    rows = []
    arrangements = ["2x2"] if quick else ["1x4", "2x2", "2x4"]
    modes = ("ivm", "knn") if quick else ("ivm", "knn", "auto")
    for arr in arrangements:
        for mode in modes:
            rows.append(arrangement_row(arr, mode, seed=11, max_windows=80 if quick else 200))
            print(rows[-1], flush=True)
    rows += gunpoint_first_third()
    return report("intention", rows, out)


if __name__ == "__main__":
    quick_main(run)
