"""Render bench/'s JSON results as a Markdown page of tables.

Every benchmark writes ``{"benchmark", "machine", "rows"}`` JSON (``_common.report``; by
default to bench/results/). This script turns a set of those files into one page, a
section per benchmark with the machine it ran on and its rows as a table:

    python bench/render.py                          # bench/results/*.json -> stdout
    python bench/render.py --out docs/benchmarks-latest.md
    python bench/render.py a.json b.json --title "Sitting of 2026-12-24"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return ""
    return str(v).replace("|", "\\|").replace("\n", " ")


def table(rows: list[dict]) -> str:
    """Rows of one benchmark as a Markdown table (the union of their keys, in order)."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    if not keys:
        return "(no rows)\n"
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(_cell(r.get(k)) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def render(docs: list[dict], title: str = "Benchmark results") -> str:
    """One page: a section per benchmark document, in the order given."""
    out = [f"# {title}\n"]
    for doc in docs:
        m = doc.get("machine", {})
        out.append(f"## {doc.get('benchmark', '(unnamed)')}\n")
        if m:
            out.append(
                f"{m.get('platform', '?')}, {m.get('cpus', '?')} CPUs, jax {m.get('jax', '?')}, "
                f"device {m.get('device', '?')}.\n"
            )
        out.append(table(doc.get("rows", [])))
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="JSON files (default bench/results/*.json)")
    ap.add_argument("--out", help="write the page here (default: stdout)")
    ap.add_argument("--title", default="Benchmark results")
    a = ap.parse_args(argv)
    paths = [Path(f) for f in a.files] or sorted(RESULTS.glob("*.json"))
    if not paths:
        ap.error(f"no JSON files given and none in {RESULTS}: run python bench/run_all.py")
    page = render([json.loads(p.read_text()) for p in paths], a.title)
    if a.out:
        Path(a.out).write_text(page)
    else:
        print(page)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
