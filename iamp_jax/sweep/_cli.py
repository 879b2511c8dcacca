"""``iamp sweep`` and ``iamp reproduce --backend``: the command lines of the engine."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

__all__ = ["add_backend_arguments", "sweep_command", "reproduce_on_engine"]


def add_backend_arguments(p, default=None) -> None:
    """``--backend``, ``--workers`` and ``--address`` on the parser ``p``."""
    from ._backends import BACKENDS

    p.add_argument(
        "--backend", choices=BACKENDS, default=default,
        help="where the episodes run: a local process pool (one worker per core), Ray, or "
        "this process" + ("" if default else " (default: this process, without the engine)"),
    )  # fmt: skip
    p.add_argument("--workers", type=int, help="pool processes or local Ray CPUs (default: cores)")
    p.add_argument(
        "--address", metavar="HOST:PORT",
        help="a Ray cluster's head (default: $RAY_ADDRESS, else a local Ray instance)",
    )  # fmt: skip


def _config(args):
    from .. import sim

    cfg = sim.ReproduceConfig.quick() if args.quick else sim.ReproduceConfig()
    if args.position:
        cfg = dataclasses.replace(cfg, execution="position")
    if args.no_blind:
        cfg = dataclasses.replace(cfg, blind=False)
    if getattr(args, "max_time", None) is not None:
        if not args.max_time > 0:
            raise ValueError(f"--max-time must be > 0 s, got {args.max_time}.")
        cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, max_time_s=args.max_time))
    for field in ("seeds", "first_seed"):
        value = getattr(args, field)
        if value is not None:
            cfg = dataclasses.replace(cfg, **{field: value})
    return cfg


def _fail(e) -> int:
    print(str(e), file=sys.stderr)
    return 2


def sweep_command(args) -> int:
    """``iamp sweep --delta D... --rows R... --seeds N --out DIR [--backend ...]``."""
    from .._demo import _jsonable
    from . import EpisodeGrid, plot_sweep, run_sweep, summary_table

    try:
        grid = EpisodeGrid(tuple(args.rows), tuple(args.delta), _config(args))
        res = run_sweep(
            grid, backend=args.backend, workers=args.workers, address=args.address, out=args.out
        )
    except ValueError as e:
        return _fail(e)
    from ..sim import format_table

    out = Path(args.out)
    text = summary_table(res) + "\n\n" + format_table(res.table_rows())
    (out / "summary.txt").write_text(text + "\n")
    summary = dict(summary=res.summary(), timings=res.timings, rows=res.table_rows())
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2))
    print(text)
    files = ["results.jsonl", "summary.txt", "summary.json"]
    if not args.no_plots:
        plot_sweep(res, out / "sweep.png")
        files.append("sweep.png")
    t = res.timings
    print(
        f"\n{len(res.records)} cells ({res.hosts}); driver training "
        f"{t.get('train_predictor_s', 0) + t.get('train_policy_s', 0):.0f} s, "
        f"backend start {t.get('backend_start_s', 0):.0f} s, all {t.get('run_s', 0):.0f} s"
    )
    print(f"written to {out}/: {', '.join(files)}")
    return 0


def reproduce_on_engine(rows, cfg, args):
    """``sim.reproduce``'s rows, each row at its own delta, run by ``run_sweep``."""
    from . import EpisodeGrid, run_sweep

    grid = EpisodeGrid(tuple(r.name for r in rows), None, cfg)
    res = run_sweep(
        grid, backend=args.backend, workers=args.workers, address=args.address,
        out=getattr(args, "out", None),
    )  # fmt: skip
    return res.table_rows()
