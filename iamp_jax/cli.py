"""Command-line interface.

- ``iamp demo [--quick] [--out DIR] [--model MODEL]``: the main job (``_demo``).
- ``iamp reproduce table1|table2 [--quick] [--seeds N] [--first-seed K] [--position]
  [--no-blind] [--json FILE]``: the paper's tables, ours beside theirs, on seeds K, K + 1,
  ... (default 0: new people and sensor noise on another block).
- ``iamp sweep --delta D... [--rows R...] [--seeds N] --out DIR [--backend local|ray]
  [--workers N] [--address HOST:PORT]``: the confidence sweep on the engine of
  ``iamp_jax.sweep`` (``reproduce`` takes the same ``--backend``, ``--workers``).
- ``iamp train DATA... --out MODEL [--skeleton POINT_1] [--subjects folder] [--test DATA...]``:
  train a predictor from demonstration files (``human.load_database``) and score it on
  held-out ones beside the baselines (``_train``).
- ``iamp evaluate MODEL DATA... [--train DATA...]``: score a saved predictor on held-out
  files beside the baselines.
- ``iamp bench [NAMES]``: the benchmarks in ``bench/`` (a source checkout).

``demo``, ``reproduce``, ``train`` and ``evaluate`` take ``--cache DIR`` (default:
``IAMP_CACHE_DIR`` when set, else none): compiled programs are kept there and loaded by
the next run (``_cache.enable_compilation_cache``; opt-in, see there why).

``demo`` and ``reproduce`` turn XLA:CPU's multi-output fusion and LLVM loop unrolling off
for their process (``_xla.tune_xla_for_planning``; ``IAMP_XLA_TUNING=0`` keeps XLA's
defaults).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from ._version import __version__

_BENCHES = (
    "dtw", "gak", "collision", "bound", "fk", "plan", "plan_suite", "predict", "intention",
    "safety", "sweep",
)  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    from .human._files import SKELETON_NAMES, SUBJECT_RULES

    p = argparse.ArgumentParser(
        prog="iamp",
        description="Intention-aware motion planning in JAX (iamp-jax).",
    )
    p.add_argument("--version", action="version", version=f"iamp-jax {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    d = sub.add_parser("demo", help="run the main job on the embedded default data")
    d.add_argument("--quick", action="store_true", help="smaller sizes (about a minute)")
    d.add_argument("--out", default="iamp-demo", metavar="DIR", help="output folder")
    d.add_argument("--json", metavar="FILE", help="also write the results JSON here")
    d.add_argument("--model", metavar="MODEL", help="a predictor saved by `iamp train`")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument(
        "--delta", type=float, default=None,
        help="confidence level in (0, 1): the plans' collision bound stays <= 1 - delta "
        "(default 0.95, the 1x4 row's)",
    )  # fmt: skip
    r = sub.add_parser("reproduce", help="reproduce the paper's Table I or II")
    r.add_argument("table", choices=["table1", "table2"])
    r.add_argument("--quick", action="store_true", help="one seed, small sizes")
    r.add_argument("--seeds", type=int, help="episodes per row and arm")
    r.add_argument(
        "--first-seed", type=int, default=None, metavar="K",
        help="run seeds K, K+1, ... (each a new person, sensor noise and loop seed; default 0)",
    )  # fmt: skip
    r.add_argument("--rows", nargs="*", help="only these rows (scenario names)")
    r.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    r.add_argument(
        "--no-blind",
        action="store_true",
        help="skip the straight-line baseline (a robot that ignores the person) beside each row",
    )
    r.add_argument(
        "--position", action="store_true",
        help="execute with MuJoCo position actuators instead of kinematic playback",
    )  # fmt: skip
    from .sweep._cli import add_backend_arguments

    add_backend_arguments(r)
    r.add_argument(
        "--out", metavar="DIR",
        help="with --backend: append each episode to DIR/results.jsonl (a rerun skips those done)",
    )  # fmt: skip
    w = sub.add_parser(
        "sweep", help="the confidence sweep: rows x deltas x seeds on a process pool or Ray",
        description="Run rows of Table I/II at several confidence levels over seeds (every "
        "arm), on a local process pool or a Ray cluster; writes DIR/results.jsonl (a rerun "
        "skips the cells done), summary.txt, summary.json and sweep.png.",
    )  # fmt: skip
    w.add_argument("--delta", nargs="+", type=float, required=True, help="confidence levels")
    w.add_argument("--rows", nargs="+", default=["1x4"], help="scenario names (default 1x4)")
    w.add_argument("--seeds", type=int, default=None, help="seeds per row, delta and arm")
    w.add_argument("--first-seed", type=int, default=None, metavar="K")
    w.add_argument("--quick", action="store_true", help="small predictor, short episodes")
    w.add_argument("--out", required=True, metavar="DIR", help="output folder")
    w.add_argument("--no-blind", action="store_true", help="skip the straight-line baseline")
    w.add_argument("--position", action="store_true", help="MuJoCo position actuators")
    w.add_argument("--no-plots", action="store_true", help="skip sweep.png")
    w.add_argument(
        "--max-time", type=float, metavar="S", help="episode length, simulated s (default: "
        "the config's, 45 with --quick)",
    )  # fmt: skip
    add_backend_arguments(w, default="local")
    t = sub.add_parser(
        "train", help="train a predictor from demonstration files",
        description="Train an intention predictor on demonstration files and save it; with "
        "--test, score it on held-out files beside constant velocity, holding still and "
        "1-NN DTW.",
    )  # fmt: skip
    t.add_argument(
        "data", nargs="+",
        help=".npz, .csv (the skeleton's joint columns), Kinect .txt, UCR/UEA .ts series, or "
        "a rosbag2 folder (--topic); a folder stands for the files under it",
    )  # fmt: skip
    t.add_argument("--out", required=True, metavar="MODEL", help="where to save (.npz)")
    t.add_argument(
        "--fps", type=float, default=15.0, help="frame rate of .csv, .txt and .ts files, Hz"
    )
    t.add_argument(
        "--skeleton", default=None, choices=SKELETON_NAMES,
        help="the joints the files hold (default KINECT_UPPER_10; POINT_1 for one point "
        "per frame; .ts files are always POINT_1)",
    )  # fmt: skip
    t.add_argument(
        "--test", nargs="+", metavar="DATA",
        help="held-out files to score the predictor on, beside the baselines",
    )  # fmt: skip
    t.add_argument("--json", metavar="FILE", help="write the fit report and scores as JSON")
    t.add_argument("--quick", action="store_true", help="a small, fast predictor")
    e = sub.add_parser(
        "evaluate", help="score a saved predictor on held-out demonstration files",
        description="Score a predictor saved by `iamp train` on held-out files, beside "
        "constant velocity, holding still and (with --train) 1-NN DTW.",
    )  # fmt: skip
    e.add_argument("model", metavar="MODEL", help="a predictor saved by `iamp train`")
    e.add_argument("data", nargs="+", help="held-out files or folders, in `iamp train`'s formats")
    e.add_argument(
        "--train", nargs="+", metavar="DATA", help="the training files, for the 1-NN DTW baseline"
    )
    e.add_argument(
        "--fps", type=float, default=None, help="frame rate of the files (default: the model's)"
    )
    e.add_argument("--json", metavar="FILE", help="write the scores as JSON")
    b = sub.add_parser("bench", help="run the benchmarks in bench/ against their peers")
    b.add_argument("names", nargs="*", default=list(_BENCHES), help=f"subset of {_BENCHES}")
    for cmd in (t, e):
        cmd.add_argument(
            "--topic", default="/skeleton",
            help="a rosbag2 folder's skeleton topic (geometry_msgs/msg/PoseArray, one pose "
            "per joint; labels on TOPIC/action)",
        )  # fmt: skip
        cmd.add_argument(
            "--joint-order", nargs="+", metavar="JOINT",
            help="a rosbag2's joint names, pose by pose (space or comma separated; default: "
            "the skeleton's order)",
        )  # fmt: skip
        cmd.add_argument(
            "--subjects", default="file", choices=SUBJECT_RULES,
            help="name each demonstration's subject after its file (default) or its folder "
            "(one folder per person); the predictor validates across subjects",
        )  # fmt: skip
    for cmd in (d, r, w, t, e):
        cmd.add_argument(
            "--cache", metavar="DIR", default=os.environ.get("IAMP_CACHE_DIR") or None,
            help="keep compiled programs in DIR and reuse them in later runs "
            "(default: $IAMP_CACHE_DIR, else no cache)",
        )  # fmt: skip
    return p


def _bench(names: list[str], bench_dir: Path | None = None, known=_BENCHES) -> int:
    """Run each benchmark in a process of its own, one after the other.

    A process per benchmark keeps one benchmark's heap, threads and compiled programs out
    of the next one's timings, and keeps the count of memory mappings down: every compiled
    XLA:CPU program holds some, and all of bench/ in one process ran into the kernel's
    limit (``vm.max_map_count``, 65530) and crashed in LLVM. Exit status: 0, or the
    first failing benchmark's.
    """
    import subprocess

    bench_dir = bench_dir or Path(__file__).resolve().parents[1] / "bench"
    if not (bench_dir / "_common.py").exists():
        print("iamp bench needs a source checkout (the bench/ folder).", file=sys.stderr)
        return 2
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown benchmark {unknown[0]!r}; choose from {' '.join(known)}", file=sys.stderr)
        return 2
    rc = 0
    for name in names:
        code = f"import sys; sys.path.insert(0, {str(bench_dir)!r}); import bench_{name}"
        code += f"; bench_{name}.run()"
        out = subprocess.run([sys.executable, "-c", code], cwd=bench_dir)
        if out.returncode:
            print(f"benchmark {name} failed (exit {out.returncode})", file=sys.stderr)
            rc = rc or (out.returncode if out.returncode > 0 else 1)
    return rc


def _reproduce(args) -> int:
    from . import sim

    rows = sim.TABLE1 if args.table == "table1" else sim.TABLE2
    if args.rows:
        unknown = [n for n in args.rows if n not in {r.name for r in rows}]
        if unknown:
            print(f"unknown rows {unknown}; choose from {[r.name for r in rows]}", file=sys.stderr)
            return 2
        rows = [r for r in rows if r.name in args.rows]
    cfg = sim.ReproduceConfig.quick() if args.quick else sim.ReproduceConfig()
    if args.position:
        cfg = dataclasses.replace(cfg, execution="position")
    if args.no_blind:
        cfg = dataclasses.replace(cfg, blind=False)
    # the validated overrides: ReproduceConfig's message, named by the flag
    for flag, field, value in (("--seeds", "seeds", args.seeds),
                               ("--first-seed", "first_seed", args.first_seed)):  # fmt: skip
        if value is None:
            continue
        try:
            cfg = dataclasses.replace(cfg, **{field: value})
        except ValueError as e:
            print(f"{flag}: {e}", file=sys.stderr)
            return 2
    if args.backend is None:
        for flag in ("workers", "address", "out"):
            if getattr(args, flag) is not None:
                print(f"--{flag} needs --backend (local, ray or inprocess)", file=sys.stderr)
                return 2
        out = sim.reproduce(rows, cfg)
    else:
        from .sweep._cli import reproduce_on_engine

        try:
            out = reproduce_on_engine(rows, cfg, args)
        except ValueError as e:
            print(str(e), file=sys.stderr)
            return 2
    print(sim.format_table(out))
    if args.json:
        from ._demo import _jsonable

        Path(args.json).write_text(json.dumps(_jsonable(out), indent=2))
        print(f"rows written to {args.json}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command in ("demo", "reproduce", "sweep"):
        # the closed loop is planning-bound: XLA:CPU's multi-output fusion off makes the
        # planner about 1.3x faster to compile and to run, and LLVM loop unrolling off
        # compiles it 10-20 % faster again (``_xla``; IAMP_XLA_TUNING=0 keeps XLA's
        # defaults)
        from ._xla import tune_xla_for_planning

        tune_xla_for_planning(warn=False)
    if getattr(args, "cache", None):
        from ._cache import enable_compilation_cache

        try:
            print(f"compilation cache: {enable_compilation_cache(args.cache)}")
        except ValueError as e:
            print(str(e), file=sys.stderr)
            return 2
    if args.command == "demo":
        from ._demo import _jsonable, run_demo

        try:
            results = run_demo(
                quick=args.quick, seed=args.seed, out=args.out, model=args.model, delta=args.delta
            )
        except ValueError as e:
            print(str(e), file=sys.stderr)
            return 2
        if args.json:
            Path(args.json).write_text(json.dumps(_jsonable(results), indent=2))
            print(f"results written to {args.json}")
        return 0
    if args.command == "reproduce":
        return _reproduce(args)
    if args.command == "sweep":
        from .sweep._cli import sweep_command

        return sweep_command(args)
    if args.command == "train":
        from ._train import train_command

        return train_command(args)
    if args.command == "evaluate":
        from ._train import evaluate_command

        return evaluate_command(args)
    if args.command == "bench":
        return _bench(args.names)
    _parser().print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
