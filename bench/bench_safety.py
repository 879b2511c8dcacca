"""The price of the stricter guarantee and the gain of the tighter bound, side by side.

Every combination of
- risk: "pair" (the paper's eq. 7, max over pairs) or "body" (union bound over all pairs);
- check: "waypoints" (substeps = 0) or "continuous" (substeps = 4, swept spheres);
- bound: "volume" (eq. 11) or "min" (min of eq. 11 and the eigen-aligned box bound);
plans the same suite at delta 0.90 / 0.95 / 0.99: random problems for the iiwa14 and the
Fetch arm (``planner.random_problem``, a moving person with full covariances) plus the
crossing problem. Per row: success rate, planning time (p50, compile excluded), median
smoothness (eq. 12) and clearance to the human means, and what Monte Carlo says about the
status-ok plans: the fraction whose sampled whole-body collision probability, on the
continuously executed motion, exceeds 1 - delta (by more than 3 standard errors), and the
largest sampled probability over the limit. Only "body" x "continuous" promises that
fraction is 0.
Run: python bench/bench_safety.py [--problems 6] [--json FILE]
"""

from __future__ import annotations

import itertools
import time

import jax
import numpy as np
from _common import block, main, report

import iamp_jax as iamp
from iamp_jax import metrics
from iamp_jax.planner import (
    PlannerConfig,
    crossing_problem,
    monte_carlo_collision,
    random_problem,
)

T = 16
DELTAS = (0.90, 0.95, 0.99)


def _suite(n: int):
    out = []
    for name in ("iiwa14", "fetch_arm"):
        robot = getattr(iamp.robot, name)()
        out += [(name, random_problem(robot, 100 + s, n_waypoints=T)) for s in range(n)]
    out.append(("iiwa14", crossing_problem(n_waypoints=T, n_actions=2)))
    return out


def _human_gap(problem, traj):
    """Smallest distance between robot and human-mean sphere surfaces over the waypoints, m."""
    from iamp_jax.planner._verify import moving_index

    S = np.asarray(jax.vmap(problem.robot.spheres)(traj))[:, moving_index(problem.robot)]
    mu = np.asarray(problem.human.means)  # (A, T, H, 3)
    d = np.linalg.norm(S[None, :, :, None, :3] - mu[:, :, None], axis=-1)
    return float((d - S[None, :, :, None, 3] - np.asarray(problem.human.radii)).min())


def run(problems: int = 6, out: str | None = None):
    suite = _suite(problems)
    fn = jax.jit(iamp.planner.plan, static_argnames="config")
    rows = []
    variants = list(itertools.product(("pair", "body"), (0, 4), ("volume", "min")))
    for risk, sub, bound in variants:
        cfg = PlannerConfig(
            n_waypoints=T, n_starts=16, n_iters=60, risk=risk, substeps=sub, bound=bound
        )
        compile_s = 0.0
        warm = set()
        for delta in DELTAS:
            ok, times, smooth, gaps, bad, over = [], [], [], [], 0, 0.0
            for robot_name, base in suite:
                p = base.replace(delta=delta)
                if robot_name not in warm:  # compile once per robot structure
                    t0 = time.perf_counter()
                    block(fn(p, config=cfg))
                    compile_s += time.perf_counter() - t0
                    warm.add(robot_name)
                t0 = time.perf_counter()
                res = block(fn(p, config=cfg))
                times.append(time.perf_counter() - t0)
                ok.append(res.ok)
                if not res.ok:
                    continue
                q = np.asarray(res.trajectory)
                smooth.append(float(metrics.smoothness(q, float(p.times[1] - p.times[0]))))
                gaps.append(_human_gap(p, res.trajectory))
                wt = np.asarray(p.times)
                ts = np.unique(np.concatenate([np.linspace(a, b, 6) for a, b in zip(wt, wt[1:])]))
                P, se = monte_carlo_collision(p, q, ts, n_samples=20_000, seed=len(rows))
                limit = 1 - delta
                bad += int(np.any(P > limit + 3 * se))
                over = max(over, float(np.max(P - limit)))
            n_ok = int(np.sum(ok))
            rows.append(
                dict(
                    risk=risk,
                    check="continuous" if sub else "waypoints",
                    bound=bound,
                    delta=delta,
                    success=float(np.mean(ok)),
                    p50_ms=1e3 * float(np.median(times)),
                    smoothness=float(np.median(smooth)) if smooth else float("nan"),
                    human_gap_cm=100 * float(np.median(gaps)) if gaps else float("nan"),
                    mc_violations=f"{bad}/{n_ok}",
                    mc_max_over=over,
                    compile_s=compile_s,
                )
            )
            print(rows[-1], flush=True)
    return report("safety", rows, out)


if __name__ == "__main__":
    main(run, "problems", 6, "random problems per arm (plus the crossing problem)")
