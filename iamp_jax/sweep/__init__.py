"""Sweeps: a grid of independent cells run on a process pool, on Ray, or here.

- ``EpisodeGrid(rows, deltas, config)``: closed-loop episodes, row x delta x seed x arm
  (the seeds of a (row, delta) chain share a learning task policy: ``_grid``);
- ``PlanGrid(deltas, configs)``: plans, problem x delta x planner config;
- ``run_sweep(grid, backend="local" | "ray" | "inprocess", workers=, address=, out=)``:
  every cell, results appended to ``out/results.jsonl`` as they come (a rerun skips the
  cells done), a dead worker's cell retried; a ``SweepResult``;
- ``summary_table``, ``plot_sweep``: the confidence sweep's table and figures.
"""

from ._backends import BACKENDS as BACKENDS
from ._engine import RESULTS_FILE as RESULTS_FILE
from ._engine import run_sweep as run_sweep
from ._grid import EpisodeCell as EpisodeCell
from ._grid import EpisodeGrid as EpisodeGrid
from ._grid import PlanCell as PlanCell
from ._grid import PlanGrid as PlanGrid
from ._report import plot_sweep as plot_sweep
from ._report import summary_table as summary_table
from ._result import SUMMARY_FIGURES as SUMMARY_FIGURES
from ._result import TIMING_FIELDS as TIMING_FIELDS
from ._result import SweepResult as SweepResult
from ._result import figures as figures

__all__ = [
    "EpisodeGrid",
    "EpisodeCell",
    "PlanGrid",
    "PlanCell",
    "run_sweep",
    "SweepResult",
    "figures",
    "summary_table",
    "plot_sweep",
    "BACKENDS",
    "RESULTS_FILE",
    "SUMMARY_FIGURES",
    "TIMING_FIELDS",
]
