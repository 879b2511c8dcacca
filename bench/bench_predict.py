"""Prediction latency and accuracy of IntentionPredictor on the synthetic table task.

Issue 2/5 targets: predict() p50 <= 1 ms and p99 <= 3 ms on 2 CPU cores (1x4, 4 actions,
M = 100, KINECT_UPPER_10, n_p = 10, n_f = 15); the paper took 20.9-169 ms on an 8-core i7.
Prints a stage breakdown (features, IVM, SPGP, mixture), compile and training times, the
IVM import-set sizes, and a Table I-style table (prediction time, hand MHD at 1 s) for the
1x4, 2x2 and 2x4 arrangements, trained and tested on different subjects, with the
calibration of the predicted mixture: ``cov_q`` is the fraction of true future joint
positions inside the q highest-density region (nominal q), overall, on the hands, and
at 95 % per lead time.

Issue 5/8 adds, beside every figure, the simple baselines on the same windows and a split
by subject: constant velocity and holding still for the 1 s hand MHD (``mhd_vs_cv`` is
the ratio to constant velocity; target <= 0.75), 1-NN DTW for the action
(``action_acc_1nn_dtw``; target: accuracy >= max(0.70, 1-NN DTW + 0.10)). A second
table fits 544 one-point reach demonstrations (the shape of real Kinect reaching data)
and times the fit (target < 60 s). A calibration table evaluates the predicted regions
on 8 held-out subjects, one by one. A fourth classifies real series from the sktime wheel
(GunPoint, BasicMotions) from their first third, IVM beside 1-NN DTW. A fifth predicts
real hand motion (sktime's GunPoint, ``gunpoint_motion``) beside constant velocity and
holding still.

Run: python bench/bench_predict.py [--quick] [--json FILE]
"""

from __future__ import annotations

import time

import jax
import numpy as np
from _common import quick_main, report

from iamp_jax.human import (
    Demonstration,
    FeatureConfig,
    MotionDatabase,
    fill_demonstration,
    fill_invalid,
    frame_features,
    load_ts,
    points_database,
    synthetic,
    to_points,
)
from iamp_jax.predict import (
    IVM,
    IntentionPredictor,
    PredictorConfig,
    evaluate,
    ivm_predict_proba,
    spgp_predict,
)
from iamp_jax.predict._baselines import one_nn_dtw
from iamp_jax.predict._series import as_padded


def stage_breakdown(pred, d, cfg):
    """Jitted stages on one window of the first progress state, median of 200 calls."""
    key = next(iter(pred.models_))
    m = pred.models_[key]
    pos = np.nan_to_num(d.positions[20:30]).astype(np.float32)
    valid = d.valid[20:30]
    f_feat = jax.jit(
        lambda p, v: frame_features(
            fill_invalid(p, v), pred.fps_, pred.objects_, pred.skeleton_.hands, cfg.features
        )
    )
    F = f_feat(pos, valid)
    stages = {"features": (f_feat, (pos, valid))}
    if m.ivm is not None:
        stages["ivm"] = (jax.jit(ivm_predict_proba), (m.ivm, F[None]))
    x = F.reshape(1, -1) if m.spgp.kernel == "se" else F[None]
    stages["spgp (A stacked)"] = (jax.jit(jax.vmap(spgp_predict, in_axes=(0, None))), (m.spgp, x))
    rows = {}
    for name, (fn, args) in stages.items():
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        first = time.perf_counter() - t0
        ts = []
        for _ in range(200):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            ts.append(time.perf_counter() - t0)
        rows[name] = (first, 1e3 * float(np.median(ts)))
    pred._compiled.clear()  # measure the whole online path's compile time afresh
    t0 = time.perf_counter()
    jax.block_until_ready(pred.predict(d.positions[20:30], list(key), valid=valid).mean)
    first = time.perf_counter() - t0
    ts = []
    for _ in range(200):
        t0 = time.perf_counter()
        jax.block_until_ready(pred.predict(d.positions[20:30], list(key), valid=valid).mean)
        ts.append(time.perf_counter() - t0)
    rows["predict() (whole online path)"] = (first, 1e3 * float(np.median(ts)))
    return rows


def _reach_segments(db):
    """Split demonstrations at label changes: one reach-and-return per demonstration."""
    segs = []
    for d in db:
        cut = np.flatnonzero(np.diff(d.labels)) + 1
        for a, b in zip(np.r_[0, cut], np.r_[cut, d.n_frames]):
            segs.append(
                Demonstration(
                    d.positions[a:b], d.labels[a:b], fps=d.fps, valid=d.valid[a:b],
                    objects=d.objects, truth=d.truth[a:b], subject=d.subject,
                )
            )  # fmt: skip
    return MotionDatabase(tuple(segs), db.skeleton, db.action_names)


def _row(name, train, test, cfg, **extra):
    t0 = time.perf_counter()
    pred = IntentionPredictor().fit(train, cfg)
    train_s = time.perf_counter() - t0
    imports = [int(m.ivm.import_X.shape[0]) for m in pred.models_.values() if m.ivm is not None]
    res = evaluate(pred, test, step=2, train=train)
    for key in ("calibration", "calibration_hands"):
        for q, c in res.pop(key).items():
            res[f"{key.replace('calibration', 'cov')}_{round(100 * q)}"] = c
    by_lead = res.pop("calibration_by_lead")
    res["cov_95_by_lead"] = " ".join(f"{c:.2f}" for c in by_lead[0.95])
    rep = pred.fit_report_
    row = dict(data=name, demos=len(train), states=len(pred.models_), train_s=train_s,
               ivm_s=rep["ivm_s"], ivm_select_s=rep["ivm_selection_s"], spgp_s=rep["spgp_s"],
               ivm_imports=str(imports), **extra, **res)  # fmt: skip
    return pred, row


def _sktime_set(name: str):
    """((X, y) train, (X, y) test) of a UCR/UEA set bundled in the sktime wheel."""
    import importlib.util
    from pathlib import Path

    root = Path(importlib.util.find_spec("sktime").submodule_search_locations[0])
    root = root / "datasets" / "data" / name
    return load_ts(root / f"{name}_TRAIN.ts"), load_ts(root / f"{name}_TEST.ts")


def gunpoint_motion(n_f: int = 15, fps: float = 30.0, calibrate: bool = False):
    """Real hand motion: the predictor on sktime's GunPoint, beside the baselines.

    GunPoint is the x coordinate of an actor's right hand (2 actors, 50 training and 150
    test series of 150 frames, each series z-normalised: the units are series standard
    deviations, not metres, so the "cm" columns are 100x those units, and only the ratios
    carry over). The split is the archive's (both actors in both parts; it has no subject
    labels). The predictor trains on the training series as one-point demonstrations
    (``points_database``, the point's y and z held at 0), with its default settings and
    ``n_f`` future frames, and every window of the test series is scored against the
    observed series: the 1-D MHD of the mixture mean over the next ``n_f`` frames beside
    constant velocity and holding still, the action beside 1-NN DTW, and the coverage of
    the predicted regions. The archive gives no frame rate; ``fps`` only sets the
    velocity features' scale, and the horizon is counted in frames. With ``calibrate``
    the per-lead-time variance scales are fitted on held-out training series
    (``PredictorConfig(calibrate=True)``); as the archive labels no subjects, the training
    series are dealt round-robin into 5 groups that stand in for them.
    """
    (Xtr, ytr), (Xte, yte) = _sktime_set("GunPoint")
    groups = [f"g{i % 5}" for i in range(len(Xtr))] if calibrate else None
    train = points_database(Xtr, ytr, fps=fps, subjects=groups)
    test = points_database(Xte, yte, fps=fps)
    cfg = PredictorConfig(progress=False, features=FeatureConfig(n_f=n_f), calibrate=calibrate)
    name = f"GunPoint hand x, next {n_f} frames{', calibrated' if calibrate else ''} (sktime)"
    return _row(name, train, test, cfg)[1]


def first_third(name: str, sigma_grid=(0.5, 1.0, 2.0)):
    """Action from the first third of each series: IVM (GAK) beside 1-NN DTW (sktime)."""
    (Xtr, ytr), (Xte, yte) = _sktime_set(name)
    n = Xtr.shape[1] // 3
    Xtr, Xte = Xtr[:, :n], Xte[:, :n]
    t0 = time.perf_counter()
    clf = IVM(sigma_grid=sigma_grid).fit(Xtr, ytr)
    fit_s = time.perf_counter() - t0
    ivm = float(np.mean(clf.predict(Xte) == yte))
    nn = float(np.mean(one_nn_dtw(Xtr, ytr, Xte) == yte))
    return dict(data=f"{name} (first {n} frames)", train=len(Xtr), test=len(Xte),
                ivm_acc=ivm, one_nn_dtw_acc=nn, ivm_minus_1nn=ivm - nn, ivm_fit_s=fit_s,
                ivm_imports=len(clf.import_indices_))  # fmt: skip


FRESH_SEEDS = (4, 5, 6, 7, 8)
"""Seeds of ``synthetic_first_third`` that no design choice looked at before their figures
were taken (4 and 5 on 2026-12-21, 6-8 on 2026-12-24); the design used seeds 1-3."""


def _mean_row(rows, name):
    keys = ("ivm_acc", "one_nn_dtw_acc", "ivm_minus_1nn")
    return dict(data=name, folds=sum(r["folds"] for r in rows),
                **{k: float(np.mean([r[k] for r in rows])) for k in keys})  # fmt: skip


def synthetic_first_third(n_subjects: int = 20, n_folds: int = 5, seed: int = 1, series=True):
    """Action from the first third of a reach from its onset, one point, split by subject.

    The shape of real Kinect reaching data: one hand point per frame, one reach per
    series, ragged lengths; 8 targets of the 2x4 arrangement. Accuracy is the mean over
    ``n_folds`` folds that each hold out a fifth of the subjects (the IVM chooses its
    hyperparameters by cross-validation across the training subjects only). The onset is
    the first frame whose true speed exceeds 5 cm/s. Beside the default IVM: the IVM
    with the series kernel alone (``now_grid=(0,)``, the kernel before 0.6; when
    ``series``) and 1-NN DTW. The current-pose term was designed on seeds 1-3; the
    ``FRESH_SEEDS`` were not looked at before their figures were taken.
    """
    db = to_points(synthetic.table_task(seed=seed, arrangement="2x4", n_subjects=n_subjects,
                                        demos_per_subject=2))  # fmt: skip
    X, y, subj = [], [], []
    for d in _reach_segments(db):
        speed = np.linalg.norm(np.diff(d.truth[:, 0], axis=0), axis=1) * d.fps
        moving = np.flatnonzero(speed > 0.05)
        if len(moving) < 6:
            continue
        a, b = moving[0], moving[-1]
        X.append(fill_demonstration(d)[a : a + max(3, (b - a) // 3), 0])
        y.append(d.labels[0])
        subj.append(d.subject)
    y, subj = np.array(y), np.array(subj)
    subjects = np.unique(subj)
    acc = {"ivm": [], "ivm_series_only": [], "1nn": []}
    fit_s, weights = [], []
    for k in range(n_folds):
        held = subjects[k::5]
        tr, te = np.flatnonzero(~np.isin(subj, held)), np.flatnonzero(np.isin(subj, held))
        Xtr, Xte = [X[i] for i in tr], [X[i] for i in te]
        t0 = time.perf_counter()
        clf = IVM().fit(Xtr, y[tr], groups=subj[tr])
        fit_s.append(time.perf_counter() - t0)
        weights.append(clf.now_weight_)
        acc["ivm"].append(np.mean(clf.predict(Xte) == y[te]))
        if series:
            old = IVM(now_grid=(0.0,)).fit(Xtr, y[tr], groups=subj[tr])
            acc["ivm_series_only"].append(np.mean(old.predict(Xte) == y[te]))
        P, L = as_padded(Xtr)
        Q, M = as_padded(Xte)
        acc["1nn"].append(np.mean(one_nn_dtw(P, y[tr], Q, L, M) == y[te]))
    m = {k: float(np.mean(v)) if v else float("nan") for k, v in acc.items()}
    return dict(data=f"synthetic 2x4 reaches, one point, first third from onset (seed {seed})",
                train=len(X) - len(X) // 5, test=len(X) // 5, folds=n_folds, ivm_acc=m["ivm"],
                ivm_series_only_acc=m["ivm_series_only"], one_nn_dtw_acc=m["1nn"],
                ivm_minus_1nn=m["ivm"] - m["1nn"], ivm_fit_s=float(np.median(fit_s)),
                now_weights=" ".join(f"{w:g}" for w in weights))  # fmt: skip


def calibration_across_subjects(arr: str, n_train: int = 4, n_test: int = 8):
    """HDR coverage of the predicted mixture on many held-out subjects, one by one.

    The main table tests on two subjects, too few to judge a 99 % region: its coverage
    moves by several points from one subject to the next. Here the model trains on the
    first ``n_train`` subjects (the main table's training subjects) and is evaluated on
    ``n_test`` new ones (the first two are the main table's test subjects); the row gives
    the coverage over all their windows and the range over the subjects at 99 %.
    """
    db = synthetic.table_task(seed=0, arrangement=arr, n_subjects=n_train + n_test,
                              demos_per_subject=4)  # fmt: skip
    held = list(db.subjects[n_train:])
    train, _ = db.split_by_subject(held)
    pred = IntentionPredictor().fit(train, PredictorConfig(progress=False, max_windows=300))
    levels = (0.5, 0.9, 0.95, 0.99)
    per = {}
    for s in held:
        _, test = db.split_by_subject([s])
        res = evaluate(pred, test, step=2, levels=levels)
        per[s] = (res["windows"], res["calibration"])
    n = sum(w for w, _ in per.values())
    row = dict(data=f"synthetic {arr}", train_subjects=n_train, test_subjects=n_test, windows=n)
    for q in levels:
        row[f"cov_{round(100 * q)}"] = sum(w * c[q] for w, c in per.values()) / n
    at99 = {s: c[0.99] for s, (_, c) in per.items()}
    row["cov_99_min"], row["cov_99_max"] = min(at99.values()), max(at99.values())
    row["cov_99_first_two"] = sum(per[s][0] * per[s][1][0.99] for s in held[:2]) / sum(
        per[s][0] for s in held[:2]
    )
    row["cov_99_by_subject"] = " ".join(f"{at99[s]:.3f}" for s in held)
    return row


def run(quick: bool = False, out: str | None = None):
    rows = []
    arrangements = ["1x4"] if quick else ["1x4", "2x2", "2x4"]
    cfg = PredictorConfig(progress=False, max_windows=150 if quick else 300)
    test_subjects = ["s04", "s05"]
    for arr in arrangements:
        db = synthetic.table_task(seed=0, arrangement=arr, n_subjects=6, demos_per_subject=4)
        train, test = db.split_by_subject(test_subjects)
        pred, row = _row(f"synthetic {arr} {db.meta['order']}", train, test, cfg)
        rows.append(row)
        if arr == "1x4":
            for name, (first, med) in stage_breakdown(pred, test[0], cfg).items():
                print(f"  stage {name:<32} first call {first:7.3f} s   run {med:7.4f} ms")
    # one point per frame, one reach per demonstration (the shape of real reaching data)
    n_subj = 6 if quick else 20
    db = to_points(synthetic.table_task(seed=1, arrangement="2x4", n_subjects=n_subj,
                                        demos_per_subject=4))  # fmt: skip
    reaches = _reach_segments(db)
    held = list(db.subjects[-(n_subj // 5) :])
    train, test = reaches.split_by_subject(held)
    if not quick:
        train = MotionDatabase(train.demonstrations[:544], train.skeleton, train.action_names)
    rows.append(
        _row("synthetic 2x4 reaches, one point", train, test, PredictorConfig(progress=False))[1]
    )
    report("predict", rows, out)
    calib = [calibration_across_subjects("1x4", n_test=3 if quick else 8)]
    calib += [] if quick else [calibration_across_subjects("2x4")]
    report("predict_calibration", calib,
           None if out is None else out.replace(".json", "_calibration.json"))  # fmt: skip
    motion = [gunpoint_motion(15)]
    if not quick:
        motion += [gunpoint_motion(30), gunpoint_motion(15, calibrate=True)]
        motion += [gunpoint_motion(30, calibrate=True)]
    report("predict_real_motion", motion,
           None if out is None else out.replace(".json", "_motion.json"))  # fmt: skip
    jax.clear_caches()  # drop the programs of the tables above (each holds memory mappings)
    real = [first_third("GunPoint")] + ([] if quick else [first_third("BasicMotions")])
    if quick:
        real.append(synthetic_first_third(10, n_folds=1))
    else:
        real += [synthetic_first_third(20, seed=1)]
        fresh = [synthetic_first_third(20, seed=s, series=False) for s in FRESH_SEEDS]
        real += fresh + [_mean_row(fresh, f"the same, mean over seeds {FRESH_SEEDS}")]
    return report(
        "predict_first_third", real, None if out is None else out.replace(".json", "_real.json")
    )


if __name__ == "__main__":
    quick_main(run)
