"""Command-line interface: ``iamp demo``, ``iamp bench``, ``iamp --version``.

The simulator, predictor and planner commands (``reproduce``, ``train``, ``sweep``) arrive
with their issues; until then ``iamp demo`` tours the numerical kernels on realistic sizes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ._version import __version__


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="iamp",
        description="Intention-aware motion planning in JAX (iamp-jax).",
    )
    p.add_argument("--version", action="version", version=f"iamp-jax {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    d = sub.add_parser("demo", help="run the main job on the embedded default data")
    d.add_argument("--quick", action="store_true", help="smaller problem sizes")
    d.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    d.add_argument("--seed", type=int, default=0)
    b = sub.add_parser("bench", help="run the benchmarks in bench/ against their peers")
    b.add_argument(
        "names", nargs="*", default=["dtw", "gak", "collision"], help="subset of: dtw gak collision"
    )
    return p


def _bench(names: list[str]) -> int:
    bench_dir = Path(__file__).resolve().parents[1] / "bench"
    if not (bench_dir / "_common.py").exists():
        print("iamp bench needs a source checkout (the bench/ folder).", file=sys.stderr)
        return 2
    sys.path.insert(0, str(bench_dir))
    import importlib

    for name in names:
        if name not in ("dtw", "gak", "collision"):
            print(f"unknown benchmark {name!r}; choose from dtw gak collision", file=sys.stderr)
            return 2
        importlib.import_module(f"bench_{name}").run()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "demo":
        from ._demo import run_demo

        results = run_demo(quick=args.quick, seed=args.seed)
        if args.json:
            Path(args.json).write_text(json.dumps(results, indent=2))
            print(f"results written to {args.json}")
        return 0
    if args.command == "bench":
        return _bench(args.names)
    _parser().print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
