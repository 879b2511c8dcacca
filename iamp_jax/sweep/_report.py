"""The confidence sweep's outputs: a summary table and figures against delta."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._result import SUMMARY_FIGURES, SweepResult

__all__ = ["summary_table", "plot_sweep"]

_PANELS = (
    ("contact_rate", "episodes with a contact"),
    ("min_distance_m", "closest approach, m"),
    ("smoothness", "eq. 12 (acceleration integral)"),
    ("completion_s", "completion time, s"),
)


def _fmt(x, spec):
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def summary_table(result: SweepResult) -> str:
    """One line per row, delta and arm: ``SUMMARY_FIGURES`` (means over the seeds), the
    seeds, and where the cells ran."""
    head = (
        f"{'row':<14}{'delta':>7}{'arm':>8}{'seeds':>6} | {'contacts':>8}{'1-delta':>8} | "
        f"{'closest m':>9}{'eq.12':>8}{'done s':>8} | hosts"
    )
    lines = [head, "-" * len(head)]
    for s in result.summary():
        lines.append(
            f"{s['row']:<14}{s['delta']:>7.3f}{s['arm']:>8}{s['seeds']:>6} | "
            f"{_fmt(s['contact_rate'], '.2f'):>8}{1 - s['delta']:>8.3f} | "
            f"{_fmt(s['min_distance_m'], '.3f'):>9}{_fmt(s['smoothness'], '.2f'):>8}"
            f"{_fmt(s['completion_s'], '.1f'):>8} | {','.join(s['hosts'])}"
        )
    lines.append("")
    lines += [f"{k}: {v}" for k, v in SUMMARY_FIGURES.items()]
    return "\n".join(lines)


def plot_sweep(result: SweepResult, path=None):
    """Four panels against delta, one line per row and arm: the contact rate (with the
    1 - delta line, the per-instant bound the planner keeps), the closest approach, eq.
    12 and the completion time. Saves a PNG at ``path`` if given; returns the figure."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    summary = result.summary()
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.0))
    series: dict = {}
    for s in summary:
        series.setdefault((s["row"], s["arm"]), []).append(s)
    deltas = np.array(sorted({s["delta"] for s in summary}))
    for ax, (key, label) in zip(axes, _PANELS):
        for (row, arm), pts in series.items():
            pts = sorted(pts, key=lambda s: s["delta"])
            ax.plot([p["delta"] for p in pts], [p[key] for p in pts], "o-", label=f"{row} {arm}")
        if key == "contact_rate":
            ax.plot(deltas, 1 - deltas, "k:", label="1 - delta")
        ax.set_xlabel("delta")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        fig.savefig(Path(path), dpi=80)
    return fig
