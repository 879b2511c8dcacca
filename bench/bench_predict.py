"""Prediction latency and accuracy of IntentionPredictor on the synthetic table task.

Issue 2/5 targets: predict() p50 <= 1 ms and p99 <= 3 ms on 2 CPU cores (1x4, 4 actions,
M = 100, KINECT_UPPER_10, n_p = 10, n_f = 15); the paper took 20.9-169 ms on an 8-core i7.
Prints a stage breakdown (features, IVM, SPGP, mixture), compile and training times, the
IVM import-set sizes, and a Table I-style table (prediction time, hand MHD at 1 s) for the
1x4, 2x2 and 2x4 arrangements, trained and tested on different subjects, with the
calibration of the predicted mixture: ``cov_q`` is the fraction of true future joint
positions inside the q highest-density region (nominal q), overall, on the hands, and
at 95 % per lead time.

Run: python bench/bench_predict.py [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from _common import report

from iamp_jax.human import fill_invalid, frame_features, synthetic
from iamp_jax.predict import (
    IntentionPredictor,
    PredictorConfig,
    evaluate,
    ivm_predict_proba,
    spgp_predict,
)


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


def run(quick: bool = False, out: str | None = None):
    rows = []
    arrangements = ["1x4"] if quick else ["1x4", "2x2", "2x4"]
    cfg = PredictorConfig(progress=True, max_windows=150 if quick else 300)
    for arr in arrangements:
        db = synthetic.table_task(seed=0, arrangement=arr, n_subjects=6, demos_per_subject=4)
        train, test = db.split_by_subject(["s04", "s05"])
        t0 = time.perf_counter()
        pred = IntentionPredictor().fit(train, cfg)
        train_s = time.perf_counter() - t0
        imports = [int(m.ivm.import_X.shape[0]) for m in pred.models_.values() if m.ivm is not None]
        res = evaluate(pred, test, step=2)
        for name in ("calibration", "calibration_hands"):
            for q, c in res.pop(name).items():
                res[f"{name.replace('calibration', 'cov')}_{round(100 * q)}"] = c
        by_lead = res.pop("calibration_by_lead")
        res["cov_95_by_lead"] = " ".join(f"{c:.2f}" for c in by_lead[0.95])
        rows.append(
            dict(
                arrangement=arr,
                order=db.meta["order"],
                states=len(pred.models_),
                train_s=train_s,
                ivm_imports=str(imports),
                **res,
            )
        )
        if arr == "1x4":
            for name, (first, med) in stage_breakdown(pred, test[0], cfg).items():
                print(f"  stage {name:<32} first call {first:7.3f} s   run {med:7.4f} ms")
    return report("predict", rows, out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args()
    run(a.quick, a.json)
