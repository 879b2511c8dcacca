"""Shared helpers for the benchmarks: timing with compile time split out, JSON output."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def block(x):
    return jax.tree_util.tree_map(
        lambda a: a.block_until_ready() if hasattr(a, "block_until_ready") else a, x
    )


def time_jax(fn, *args, repeats: int = 10):
    """(compile_s, median run_s) of a jitted callable; compile = first call minus a run."""
    t0 = time.perf_counter()
    block(fn(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        block(fn(*args))
        runs.append(time.perf_counter() - t0)
    run = float(np.median(runs))
    return max(first - run, 0.0), run


def time_py(fn, *args, repeats: int = 3):
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        runs.append(time.perf_counter() - t0)
    return float(np.median(runs))


def in_subprocess(code: str, xla_flags: str, timeout: float = 900) -> tuple[str | None, str]:
    """Run Python ``code`` in a fresh process whose XLA reads ``xla_flags`` (XLA takes its
    flags only when its backend starts, so a flag's rows need a process of their own).

    Returns:
      (the text after ``RESULT `` on the line the code printed, or None; the stderr tail).
    """
    import subprocess
    import sys

    env = dict(os.environ, XLA_FLAGS=xla_flags, IAMP_XLA_TUNING="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=timeout)  # fmt: skip
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    return (lines[0][len("RESULT ") :] if lines else None), out.stderr[-500:]


def machine() -> dict:
    return {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "jax": jax.__version__,
        "device": str(jax.devices()[0]),
    }


def report(name: str, rows: list[dict], out: str | None = None) -> dict:
    """Print rows as a table and write ``{"machine", "rows"}`` JSON to bench/results/NAME.json."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    widths = [max(len(k), *(len(_fmt(r.get(k, ""))) for r in rows)) for k in keys]
    print(f"\n== {name} ==")
    print("  ".join(k.ljust(w) for k, w in zip(keys, widths)))
    for r in rows:
        print("  ".join(_fmt(r.get(k, "")).ljust(w) for k, w in zip(keys, widths)))
    doc = {"benchmark": name, "machine": machine(), "rows": rows}
    path = Path(out) if out else RESULTS / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))
    print(f"(written to {path})")
    return doc


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main(run, size_flag: str, default: int, help_text: str):
    """Command-line entry of one benchmark: ``--SIZE N`` and ``--json FILE``."""
    ap = argparse.ArgumentParser()
    ap.add_argument(f"--{size_flag}", type=int, default=default, help=help_text)
    ap.add_argument("--json", help="where to write the JSON (default bench/results/)")
    a = ap.parse_args()
    run(getattr(a, size_flag), out=a.json)


def quick_main(run):
    """Command-line entry of a benchmark with a ``--quick`` size and ``--json FILE``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller sizes")
    ap.add_argument("--json", help="where to write the JSON (default bench/results/)")
    a = ap.parse_args()
    run(a.quick, a.json)


# plain Adam on joint angles, every iteration: the planner's quality reference (issue 7/8)
PLAIN = dict(covariant=False, learning_rate=0.05, lr_decay=1.0, stop_every=0)
