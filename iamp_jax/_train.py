"""``iamp train`` and ``iamp evaluate``: a predictor from demonstration files, and its
scores on held-out files beside the simple baselines.

Both read files with ``human.load_database`` (npz, csv, Kinect text, UCR/UEA ``.ts``) and
score with ``predict.evaluate``: the moving hand's MHD beside constant velocity and
holding still, the action beside 1-NN DTW (when training files are at hand), the
coverage of the predicted regions and the latency, printed by
``predict.format_evaluation``. Bad files, or test files that do not match the model,
end with a one-line message and exit status 2.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

__all__ = ["train_command", "evaluate_command"]


def _fail(e: Exception) -> int:
    print(str(e), file=sys.stderr)
    return 2


def _describe(db) -> str:
    n = len(db.subjects)
    return (
        f"{len(db)} demonstrations on {db.skeleton.name}, {n} subject{'s' if n != 1 else ''}, "
        f"{db.n_actions} actions {list(db.action_names)}"
    )


def _bag_options(args) -> dict:
    """``load_database``'s rosbag2 options from ``--topic`` and ``--joint-order``."""
    order = getattr(args, "joint_order", None)
    return dict(
        topic=getattr(args, "topic", "/skeleton"),
        joint_order=None if not order else [j for j in ",".join(order).split(",") if j],
    )


def _load_like(paths, pred, fps, subjects, bag=None):
    """Test files read the way ``pred`` was trained: its skeleton and action names."""
    from . import human

    return human.load_database(
        paths, pred.skeleton_, fps=fps, subjects=subjects, action_names=pred.action_names_,
        **(bag or {}),
    )  # fmt: skip


def _score(pred, test, train, report: dict) -> None:
    from .predict import evaluate, format_evaluation

    print(f"scoring on {len(test)} held-out demonstrations ...")
    res = evaluate(pred, test, step=2, train=train, progress=True)
    print(format_evaluation(res, pred.config_.features.n_f, pred.fps_))
    if train is None:
        print("(1-NN DTW needs the training files: pass them with --train)")
    report["test"] = res


def _write(report: dict, path) -> None:
    if path:
        from ._demo import _jsonable

        Path(path).write_text(json.dumps(_jsonable(report), indent=2))
        print(f"report written to {path}")


def train_command(args) -> int:
    """``iamp train DATA... --out MODEL [--skeleton S] [--subjects R] [--test DATA...]``."""
    from . import human
    from .predict import IntentionPredictor, PredictorConfig

    try:
        skeleton = None if args.skeleton is None else human.skeleton_named(args.skeleton)
        db = human.load_database(
            args.data, skeleton, fps=args.fps, subjects=args.subjects, **_bag_options(args)
        )
    except ValueError as e:
        return _fail(e)
    print(_describe(db))
    cfg = PredictorConfig(progress=True)
    if args.quick:
        cfg = PredictorConfig(spgp_steps=20, max_windows=80, intention="knn")
    t0 = time.perf_counter()
    try:
        pred = IntentionPredictor().fit(db, cfg)
    except ValueError as e:
        return _fail(e)
    fit_s = time.perf_counter() - t0
    path = pred.save(args.out)
    n = len(pred.action_names_)
    print(f"predictor of {n} actions trained in {fit_s:.1f} s, saved to {path}")
    report = dict(demonstrations=len(db), subjects=list(db.subjects), fit_s=fit_s, model=str(path))
    if args.test:
        try:
            test = _load_like(args.test, pred, args.fps, args.subjects, _bag_options(args))
            _score(pred, test, db, report)
        except ValueError as e:
            return _fail(e)
    _write(report, args.json)
    return 0


def evaluate_command(args) -> int:
    """``iamp evaluate MODEL DATA... [--train DATA...] [--fps F] [--subjects R]``."""
    from .predict import IntentionPredictor

    try:
        pred = IntentionPredictor.load(args.model)
        fps = pred.fps_ if args.fps is None else args.fps
        bag = _bag_options(args)
        test = _load_like(args.data, pred, fps, args.subjects, bag)
        train = None if not args.train else _load_like(args.train, pred, fps, args.subjects, bag)
        report = dict(model=str(args.model), demonstrations=len(test))
        print(_describe(test))
        _score(pred, test, train, report)
    except ValueError as e:
        return _fail(e)
    _write(report, args.json)
    return 0
