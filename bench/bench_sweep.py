"""Sweep throughput: cells per second on one process, the local pool and Ray.

The same small confidence sweep (Table I row 2x2, quick sizes, 8 s episodes, deltas 0.9
and 0.99, 4 seeds, the prediction and current-pose arms: 16 cells) runs on each backend,
each in a fresh process so that no run inherits another's compiled programs:

- ``inprocess``: one process, cell after cell (the single-process reference);
- ``local``: the spawn process pool, 2 workers;
- ``ray``: a local Ray instance of 2 CPUs.

Per backend: the driver's training (predictor and policies, the same on every backend),
the backend's start (pool or Ray up), the compile overhead (``compile_s``, summed over
the workers: per worker and arm, its first cell's wall time minus the median of its later
cells of that arm, since each arm compiles programs of its own), and the cells per
second (``cells_per_s``: all cells over the run after training and start;
``steady_cells_per_s``: cells over their summed time less the compile overhead, divided by
the workers). Ratios are against ``inprocess``. Run: python bench/bench_sweep.py [--json FILE]
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys

from _common import report

_CODE = """
import json, time
from iamp_jax import tune_xla_for_planning
tune_xla_for_planning()
from iamp_jax import sim, sweep
cfg = sim.ReproduceConfig.quick(seeds=4, blind=False, loop=sim.LoopConfig(max_time_s=8.0))
grid = sweep.EpisodeGrid(("2x2",), (0.9, 0.99), cfg)
t0 = time.perf_counter()
res = sweep.run_sweep(grid, backend={backend!r}, workers=2, progress=False, log=None)
wall = time.perf_counter() - t0
cells = [dict(pid=r["pid"], arm=r["arm"], wall_s=r["wall_s"], n=r["worker_cells"])
         for r in res.records]
print("RESULT " + json.dumps(dict(timings=res.timings, wall_s=wall, cells=cells,
                                  workers=res.records[0]["workers"])))
"""


def _one(backend: str) -> dict:
    out = subprocess.run([sys.executable, "-c", _CODE.format(backend=backend)],
                         capture_output=True, text=True, timeout=3600)  # fmt: skip
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if not lines:
        raise RuntimeError(f"{backend} failed: {out.stderr[-800:]}")
    d = json.loads(lines[0][len("RESULT ") :])
    t = d["timings"]
    by_worker_arm: dict = {}
    for c in d["cells"]:
        by_worker_arm.setdefault((c["pid"], c["arm"]), []).append(c)
    compile_s, total = 0.0, sum(c["wall_s"] for c in d["cells"])
    for cells in by_worker_arm.values():
        cells = sorted(cells, key=lambda c: c["n"])
        rest = [c["wall_s"] for c in cells[1:]]
        if rest:
            compile_s += max(cells[0]["wall_s"] - statistics.median(rest), 0.0)
    pids = {c["pid"] for c in d["cells"]}
    train = t.get("train_predictor_s", 0.0) + t.get("train_policy_s", 0.0)
    run = t["run_s"] - train - t["backend_start_s"]
    n = len(d["cells"])
    workers = min(d["workers"], len(pids)) or 1
    return dict(
        backend=backend, workers=d["workers"], processes=len(pids), cells=n,
        train_s=train, start_s=t["backend_start_s"], compile_s=compile_s,
        run_s=run, cells_per_s=n / run, cell_s=(total - compile_s) / n,
        steady_cells_per_s=n / ((total - compile_s) / workers),
    )  # fmt: skip


def run(out: str | None = None):
    rows = [_one(b) for b in ("inprocess", "local", "ray")]
    base = rows[0]
    for r in rows:
        r["x_cells_per_s"] = r["cells_per_s"] / base["cells_per_s"]
        r["x_steady"] = r["steady_cells_per_s"] / base["steady_cells_per_s"]
    return report("sweep", rows, out)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--json", help="where to write the JSON (default bench/results/)")
    run(ap.parse_args().json)
