"""What a sweep returns: every cell's line, and the tables made of them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SweepResult", "TIMING_FIELDS", "SUMMARY_FIGURES", "figures"]

TIMING_FIELDS = frozenset(
    {"predict_ms_p50", "predict_ms_p99", "plan_ms_p50", "plan_ms_p99", "realtime_factor"}
)
"""The ``EpisodeMetrics`` fields that measure the machine, not the episode: they differ
from run to run, so ``figures`` leaves them out (every other field is the same whichever
backend ran the cell)."""

SUMMARY_FIGURES = {
    "contact_rate": "episodes with a contact (MuJoCo ground truth), share",
    "min_distance_m": "closest approach of robot and person, m (mean)",
    "smoothness": "eq. 12, the robot's acceleration integral over time (mean)",
    "completion_s": "task completion time, s (mean)",
}
"""The figures ``SweepResult.summary`` gives per row, delta and arm."""


def figures(rec: dict) -> dict:
    """A cell line's figures without ``TIMING_FIELDS`` (episodes) or the timing keys."""
    if "metrics" in rec:
        return {k: v for k, v in rec["metrics"].items() if k not in TIMING_FIELDS}
    skip = {"host", "pid", "wall_s", "worker_cells", "worker_clears", "backend", "workers"}
    return {k: v for k, v in rec.items() if k not in skip}


def _mean(vals) -> float:
    vals = np.asarray([float(v) for v in vals], np.float64)
    vals = vals[np.isfinite(vals)]
    return float(vals.mean()) if vals.size else math.nan


@dataclass(frozen=True)
class SweepResult:
    """Every cell of a grid (``records``: the JSON lines, in the grid's order)."""

    grid: object
    """The ``EpisodeGrid`` or ``PlanGrid`` that ran."""
    records: tuple
    """One dict per cell (``_engine``'s docstring lists the keys)."""
    timings: dict
    """Driver timings, s: ``train_predictor_s``, ``train_policy_s`` (episodes),
    ``backend_start_s`` and ``run_s`` (everything)."""

    @property
    def hosts(self) -> dict:
        """``{host: cells run there}``."""
        out: dict = {}
        for r in self.records:
            out[r["host"]] = out.get(r["host"], 0) + 1
        return out

    def episodes(self, row: str, delta: float, arm: str) -> list:
        """The ``EpisodeMetrics`` of one row, delta and arm, in seed order."""
        from ..sim import EpisodeMetrics

        recs = [r for r in self.records
                if r["row"] == row and r["delta"] == delta and r["arm"] == arm]  # fmt: skip
        return [
            EpisodeMetrics.from_json(r["metrics"]) for r in sorted(recs, key=lambda r: r["seed"])
        ]

    def table_rows(self) -> list:
        """One ``sim.table_row`` per (row, delta): what ``sim.reproduce`` returns for the
        same rows, so ``sim.format_table`` prints it."""
        from ..sim import table_row

        g = self.grid
        rows = []
        for row, delta in g.chains:
            arms = {arm: self.episodes(row, delta, arm) for arm in g.config.arms}
            rows.append(table_row(g.scenario(row, delta), arms, seeds=g.config.seed_list))
        return rows

    def summary(self) -> list:
        """Per row, delta and arm: ``SUMMARY_FIGURES`` over the seeds, and the cells'
        backend, workers and hosts."""
        g = self.grid
        out = []
        for row, delta in g.chains:
            for arm in g.config.arms:
                eps = self.episodes(row, delta, arm)
                recs = [r for r in self.records
                        if r["row"] == row and r["delta"] == delta and r["arm"] == arm]  # fmt: skip
                out.append(dict(
                    row=row, delta=delta, arm=arm, seeds=len(eps),
                    contact_rate=_mean([m.contacts > 0 for m in eps]),
                    min_distance_m=_mean([m.min_distance_m for m in eps]),
                    smoothness=_mean([m.smoothness for m in eps]),
                    completion_s=_mean([m.completion_s for m in eps]),
                    backends=sorted({r["backend"] for r in recs}),
                    hosts=sorted({r["host"] for r in recs}),
                ))  # fmt: skip
        return out

    def to_json(self) -> dict:
        """The records, the timings and (for episodes) the summary."""
        d = dict(records=list(self.records), timings=dict(self.timings))
        if hasattr(self.grid, "chains"):
            d["summary"] = self.summary()
        return d
