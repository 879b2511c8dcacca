"""The grids a sweep runs: closed-loop episodes (row x delta x seed x arm) and plans
(problem x delta x config).

Why episode cells are not all independent (``sim._reproduce._run_seeds``): within one row
and delta, seed s's arms run the task policy of a snapshot of the learning Q table taken
before seed s, and only then do the measured delays of seed s's prediction arm update the
table for seed s + 1. So the cells of a (row, delta) chain depend on each other:

- every arm of seed s needs the table after the prediction arms of seeds < s;
- the prediction arm of seed s + 1 therefore waits for the prediction arm of seed s.

The engine keeps that order and nothing more: it hands a cell to a worker with its seed's
snapshot as soon as the previous seed's prediction arm has come back (the other arms of a
seed, and every cell of the other (row, delta) chains, run in parallel). The table updates
themselves are the driver's (cheap numpy), from the fetches each prediction cell returns,
in seed order: the same updates ``reproduce`` makes, so every backend gives the
single-process figures exactly.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

from ..sim import ReproduceConfig, Scenario, scenario
from ..sim._scenarios import SCENARIOS

__all__ = ["EpisodeCell", "EpisodeGrid", "PlanCell", "PlanGrid", "check_deltas"]


def check_deltas(deltas) -> tuple[float, ...]:
    """``deltas`` as floats, each in (0, 1); ValueError otherwise."""
    if isinstance(deltas, (int, float)):
        deltas = (deltas,)
    deltas = tuple(float(d) for d in deltas)
    if not deltas:
        raise ValueError("give at least one confidence level delta, e.g. --delta 0.9 0.95 0.99.")
    bad = [d for d in deltas if not (0.0 < d < 1.0)]
    if bad:
        raise ValueError(
            f"delta is a confidence level in (0, 1) (the bound stays <= 1 - delta); got {bad}."
        )
    if len(set(deltas)) != len(deltas):
        raise ValueError(f"deltas {list(deltas)} repeat a value; give each once.")
    return deltas


@dataclass(frozen=True, order=True)
class EpisodeCell:
    """One closed-loop episode: a row of Table I/II at one delta, one seed and one arm."""

    row: str
    """The scenario name (``sim.SCENARIOS``)."""
    delta: float
    seed: int
    arm: str
    """"pred", "nopred" or "blind" (``sim._reproduce.ARMS``)."""

    @property
    def key(self) -> str:
        """A unique, stable name of the cell (its JSON lines' ``key``)."""
        return f"{self.row}|{self.delta!r}|{self.seed}|{self.arm}"

    @property
    def chain(self) -> tuple[str, float]:
        """The (row, delta) chain the cell belongs to (module docstring)."""
        return (self.row, self.delta)


@dataclass(frozen=True)
class EpisodeGrid:
    """Rows x deltas x seeds x arms of closed-loop episodes.

    Args:
      rows: scenario names (``sim.SCENARIOS``, e.g. "2x2", "1x4").
      deltas: confidence levels, each in (0, 1); None: each row at its own (``iamp
        reproduce``).
      config: sizes (``sim.ReproduceConfig``: ``seeds``, ``first_seed``, the arms, the
        predictor and the loop); its ``loop.delta`` is replaced by each delta.
    """

    rows: tuple[str, ...]
    deltas: tuple[float, ...] | None
    config: ReproduceConfig = dataclasses.field(default_factory=ReproduceConfig.quick)

    def __post_init__(self):
        rows = (self.rows,) if isinstance(self.rows, str) else tuple(self.rows)
        if not rows:
            raise ValueError("give at least one row (a scenario name, e.g. 2x2).")
        unknown = [r for r in rows if r not in SCENARIOS]
        if unknown:
            raise ValueError(f"unknown rows {unknown}; choose from {sorted(SCENARIOS)}.")
        if len(set(rows)) != len(rows):
            raise ValueError(f"rows {list(rows)} repeat a name; give each once.")
        if not isinstance(self.config, ReproduceConfig):
            raise ValueError("config must be a sim.ReproduceConfig.")
        object.__setattr__(self, "rows", rows)
        if self.deltas is not None:
            object.__setattr__(self, "deltas", check_deltas(self.deltas))

    def scenario(self, row: str, delta: float) -> Scenario:
        """The row's scenario at ``delta``."""
        return dataclasses.replace(scenario(row), delta=float(delta))

    @property
    def chains(self) -> tuple[tuple[str, float], ...]:
        """The (row, delta) chains, rows outer."""
        if self.deltas is None:
            return tuple((r, scenario(r).delta) for r in self.rows)
        return tuple((r, d) for r in self.rows for d in self.deltas)

    def cells(self) -> tuple[EpisodeCell, ...]:
        """Every cell, chain by chain, seed by seed, arm by arm."""
        return tuple(
            EpisodeCell(r, d, s, a)
            for r, d in self.chains
            for s in self.config.seed_list
            for a in self.config.arms
        )

    @property
    def fingerprint(self) -> str:
        """A short hash of the config but its number of seeds, so that a rerun with the
        same settings (more seeds included) reuses the cells already done."""
        return hashlib.sha256(repr(_config_key(self.config)).encode()).hexdigest()[:16]


def _config_key(config: ReproduceConfig):
    # the number of seeds decides which cells exist, not what a cell computes (a longer
    # run extends the chains); the first seed starts each chain from the trained table
    return dataclasses.replace(config, seeds=1)


@dataclass(frozen=True, order=True)
class PlanCell:
    """One plan: a named problem at one delta under one planner config (index)."""

    problem: str
    delta: float
    config: int
    """Index into ``PlanGrid.configs``."""

    @property
    def key(self) -> str:
        return f"{self.problem}|{self.delta!r}|{self.config}"


PLAN_PROBLEMS = ("crossing",)
"""The problems a ``PlanGrid`` knows (``planner.crossing_problem``)."""


@dataclass(frozen=True)
class PlanGrid:
    """Problems x deltas x planner configs, each cell one independent plan.

    Args:
      deltas: confidence levels, each in (0, 1).
      configs: ``planner.PlannerConfig`` values (default: one, 16 waypoints).
      problem: the problem's name (``PLAN_PROBLEMS``).
      problem_args: keyword arguments of its factory (e.g. ``sigma=0.12``), besides
        ``delta`` and ``n_waypoints`` (taken from each config).
      mc_samples: Monte Carlo samples per check time for each plan's sampled collision
        probability (0: none).
    """

    deltas: tuple[float, ...]
    configs: tuple = ()
    problem: str = "crossing"
    problem_args: tuple = ()
    mc_samples: int = 0

    def __post_init__(self):
        from ..planner import PlannerConfig

        object.__setattr__(self, "deltas", check_deltas(self.deltas))
        configs = tuple(self.configs) or (PlannerConfig(n_waypoints=16, n_starts=8, n_iters=60),)
        object.__setattr__(self, "configs", configs)
        if self.problem not in PLAN_PROBLEMS:
            raise ValueError(f"unknown problem {self.problem!r}; choose from {PLAN_PROBLEMS}.")
        args = dict(self.problem_args)
        object.__setattr__(self, "problem_args", tuple(sorted(args.items())))
        if int(self.mc_samples) < 0:
            raise ValueError(f"mc_samples must be >= 0, got {self.mc_samples}.")

    def cells(self) -> tuple[PlanCell, ...]:
        return tuple(
            PlanCell(self.problem, d, i) for i in range(len(self.configs)) for d in self.deltas
        )

    @property
    def fingerprint(self) -> str:
        key = (self.problem, self.problem_args, self.configs, int(self.mc_samples))
        return hashlib.sha256(repr(key).encode()).hexdigest()[:16]
