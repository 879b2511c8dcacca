"""Planning time to a good plan on a fixed suite of problems (issue 7/8, item 1).

The suite: ``planner.random_problem`` on the iiwa14 and on the Fetch arm, ``--problems``
seeds each (a moving, uncertain person of 4 action hypotheses x 20 spheres near the
straight line, delta 0.95, 24 waypoints over 3 s), plus the crossing problem (iiwa14,
4 hypotheses x 22 spheres). Nothing in it is tuned to a planner configuration: the
problems are drawn with fixed seeds by the same generator the safety tests use.

The baseline row is the straight line (start 0 of every configuration, a minimum-jerk
path from start to goal) verified as it is: how often it is already feasible, and how
smooth (its time includes the compile of each problem, so only its other columns count).

Per configuration: compile time (one program per robot and problem shape), time to
result p50 and p99 over the problems (each the median of 3 runs; with 21 problems p99
is the slowest), success rate (status ok), smoothness (eq. 12 on the returned
trajectory, median over the problems that every configuration solves, and its ratio to
the reference), the median over the ok plans of the closest approach to the predicted
human means (surface gap), and the iterations run.
The reference is the quality reference of issue 7/8: 32 starts, 100 plain Adam
iterations. Targets on 2 cores: success within 2 points and smoothness within 5 % of
the reference, at p50 <= 50 ms and p99 <= 100 ms, compile <= 10 s. One more row runs the
default in a subprocess with XLA:CPU's multi-output fusion and loop unrolling off
(``iamp_jax._xla``, the setting of ``iamp demo`` and ``iamp reproduce``).

Run: python bench/bench_plan_suite.py [--problems 10] [--json FILE]
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np
from _common import PLAIN, block, in_subprocess, main, report

import iamp_jax as iamp
from iamp_jax.metrics import smoothness
from iamp_jax.planner import PlannerConfig, crossing_problem, random_problem
from iamp_jax.robot import fetch_arm, iiwa14

T = 24
# the quality reference of issue 7/8: 32 starts x 100 iterations of plain Adam
REFERENCE = PlannerConfig(n_waypoints=T, n_starts=32, n_iters=100, **PLAIN)
DEFAULT = PlannerConfig(n_waypoints=T)  # covariant, 6 starts, <= 40 iterations, stop every 5
CONFIGS = {
    "reference: 32 starts x 100 plain Adam": REFERENCE,
    "covariant 32 x 100, no early stop": dataclasses.replace(
        DEFAULT, n_starts=32, n_iters=100, stop_every=0
    ),
    "default: covariant 6 x 40 (lr 0.05), early stop every 5": DEFAULT,
    "default, no early stop": dataclasses.replace(DEFAULT, stop_every=0),
    "default with lr 0.2": dataclasses.replace(DEFAULT, learning_rate=0.2),
    "previous default: 8 starts, early stop every 10": dataclasses.replace(
        DEFAULT, n_starts=8, stop_every=10
    ),
    "default with 4 starts": dataclasses.replace(DEFAULT, n_starts=4),
}


def problems(n: int):
    """[(name, problem)]: n random problems per arm and the crossing problem."""
    out = []
    for robot, name in ((iiwa14(), "iiwa14"), (fetch_arm(), "fetch")):
        for s in range(n):
            p = random_problem(robot, s, n_waypoints=T, duration=3.0, n_actions=4,
                               n_spheres=20, delta=0.95)  # fmt: skip
            out.append((f"{name} seed {s}", p))
    out.append(("crossing", crossing_problem(n_waypoints=T, n_actions=4, n_spheres=22)))
    return out


def _shape(p):
    return tuple(np.shape(x) for x in jax.tree_util.tree_leaves(p))


def human_clearance(p, traj):
    """() min over waypoints, robot spheres and human mean spheres of the surface gap, m."""
    moving = np.flatnonzero(p.robot.sphere_moving)
    S = np.asarray(jax.vmap(p.robot.spheres)(traj))[:, moving]
    M = np.asarray(p.human.means)  # (A, T, H, 3)
    d = np.linalg.norm(M[:, :, :, None] - S[None, :, None, :, :3], axis=-1)
    gap = d - np.asarray(p.human.radii)[None, None, :, None] - S[None, :, None, :, 3]
    return float(gap.min())


def solve(config: PlannerConfig, suite):
    """Per-problem rows and the compile time summed over the distinct problem shapes."""
    fn = jax.jit(iamp.planner.plan, static_argnames="config")
    compiled, compile_s, rows = set(), 0.0, []
    for name, p in suite:
        key = (name.split()[0], _shape(p))
        if key not in compiled:
            t0 = time.perf_counter()
            block(fn(p, config=config))
            compile_s += time.perf_counter() - t0
            compiled.add(key)
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            r = block(fn(p, config=config))
            ts.append(time.perf_counter() - t0)
        dt = float(p.times[1] - p.times[0])
        rows.append(dict(problem=name, ms=1e3 * float(np.median(ts)), ok=bool(r.ok),
                         smooth=float(smoothness(r.trajectory, dt)),
                         clearance=human_clearance(p, r.trajectory),
                         iterations=int(r.iterations)))  # fmt: skip
    return compile_s, rows


def solve_with_flags(name: str, n: int, xla_flags: str):
    """``solve(CONFIGS[name], problems(n))`` in a fresh process whose XLA reads
    ``xla_flags``."""
    import json
    from pathlib import Path

    here = str(Path(__file__).resolve().parent)
    code = (
        f"import sys, json; sys.path.insert(0, {here!r}); import bench_plan_suite as b; "
        f"print('RESULT', json.dumps(b.solve(b.CONFIGS[{name!r}], b.problems({n}))))"
    )
    line, err = in_subprocess(code, xla_flags, timeout=3600)
    if line is None:
        raise RuntimeError(f"the subprocess failed: {err}")
    compile_s, rows = json.loads(line)
    return compile_s, rows


def straight_line(suite):
    """The baseline: start 0 (the minimum-jerk straight line), verified, not optimised."""
    line = jax.jit(lambda p: iamp.planner.initial_trajectories(p, DEFAULT)[0])
    check = jax.jit(lambda q, p: iamp.planner.verify(q, p, DEFAULT).feasible)
    compile_s, rows = 0.0, []
    for name, p in suite:
        t0 = time.perf_counter()
        q = block(line(p))
        ok = bool(block(check(q, p)))
        dt = float(p.times[1] - p.times[0])
        rows.append(dict(problem=name, ms=1e3 * (time.perf_counter() - t0), ok=ok,
                         smooth=float(smoothness(q, dt)), clearance=human_clearance(p, q),
                         iterations=0))  # fmt: skip
    return compile_s, rows


def run(n: int = 10, out: str | None = None):
    suite = problems(n)
    results = {name: solve(cfg, suite) for name, cfg in CONFIGS.items()}
    # XLA:CPU's multi-output fusion and loop unrolling off, as ``iamp demo`` and
    # ``iamp reproduce`` run (``iamp_jax._xla``): a process-wide setting, so in a process
    # of its own
    default = next(k for k in CONFIGS if k.startswith("default:"))
    results["default, XLA:CPU fusion and unrolling off"] = solve_with_flags(
        default, n, iamp.PLANNING_XLA_FLAGS
    )
    results["baseline: the straight line, verified (no optimisation)"] = straight_line(suite)
    planners = [rows for name, (_, rows) in results.items() if not name.startswith("baseline")]
    solved_by_all = np.all([[r["ok"] for r in rows] for rows in planners], axis=0)
    ref_rows = next(iter(results.values()))[1]
    ref_smooth = np.median([r["smooth"] for r, s in zip(ref_rows, solved_by_all) if s])
    table = []
    for name, (compile_s, rows) in results.items():
        ms = np.array([r["ms"] for r in rows])
        ok = np.array([r["ok"] for r in rows])
        sm = np.median([r["smooth"] for r, s in zip(rows, solved_by_all) if s] or [np.nan])
        table.append(dict(
            config=name, problems=len(rows), compile_s=compile_s,
            p50_ms=float(np.percentile(ms, 50)), p99_ms=float(np.percentile(ms, 99)),
            success=float(ok.mean()), smoothness=float(sm), smooth_vs_ref=float(sm / ref_smooth),
            clearance_m=float(np.median([r["clearance"] for r in rows if r["ok"]] or [np.nan])),
            iterations=float(np.median([r["iterations"] for r in rows])),
            solved_by_all=int(solved_by_all.sum()),
        ))  # fmt: skip
    return report("plan_suite", table, out)


if __name__ == "__main__":
    main(run, "problems", 10, "random problems per arm")
