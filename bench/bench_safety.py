"""The price of the stricter guarantee and the gain of the tighter bound, side by side.

Every combination of
- risk: "pair" (the paper's eq. 7, max over pairs) or "body" (union bound over all pairs);
- check: "waypoints" (substeps = 0) or "continuous" (substeps = 4, swept spheres);
- bound: "volume" (eq. 11), "min" (min of eq. 11 and the eigen-aligned box bound) or
  "grid" (min of eq. 11 and the anchored grid bound, the default);
plans the same suite at delta 0.90 / 0.95 / 0.99: random problems for the iiwa14 and the
Fetch arm (``planner.random_problem``, a moving person with full covariances) plus the
crossing problem. Per row: success rate, planning time (p50, compile excluded), median
smoothness (eq. 12) and clearance to the human means, and what Monte Carlo says about the
status-ok plans: the fraction whose sampled whole-body collision probability, on the
continuously executed motion, exceeds 1 - delta (by more than 3 standard errors), and the
largest sampled probability over the limit. Only "body" x "continuous" promises that
fraction is 0.

Then the looseness of the certified whole-body figure, split into its parts, for
"body" x "continuous" with the "min" and "grid" bounds: at every status-ok plan, the
returned max bound over the sampled whole-body probability (at and between the
waypoints, 10^5 samples; the acceptance figure of issue 9/12), and at the check point
where the bound peaks, the ratios
- screen: verify's bound / the exact bound summed over every pair (what the cheap screen
  of the pairs outside the ``verify_pairs`` adds);
- pair: the summed exact bounds / the summed sampled pair probabilities;
- union: the summed pair probabilities / the sampled union (the same grown spheres);
- sweep: the sampled union on the grown spheres / the largest sampled instantaneous
  probability over the sub-interval (swept-sphere growth and sub-interval inflation).
Their product is the peak's bound / truth.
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
    variants = list(itertools.product(("pair", "body"), (0, 4), ("volume", "min", "grid")))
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
    for bound in ("min", "grid"):
        rows += looseness(suite, bound)
    return report("safety", rows, out)


def _peak_split(p, q, cfg, v, rng):
    """The four looseness ratios at the check point where the bound peaks (module doc)."""
    from iamp_jax.kernels import body_collision_bound
    from iamp_jax.planner import check_points
    from iamp_jax.planner._verify import moving_index

    cp = check_points(q, p, cfg)
    k = int(np.argmax(np.asarray(v.bound_checks)))
    S = np.asarray(cp.spheres[k])[moving_index(p.robot)]
    mu, cov = np.asarray(cp.human_means[:, k]), np.asarray(cp.human_covs[:, k])
    hr, w = np.asarray(cp.human_radii[k]), np.asarray(p.human.weights)
    exact = float(body_collision_bound(S, w, mu, cov, hr, method=cfg.bound))
    pair, union = np.zeros((len(S), len(hr))), 0.0
    n = 100_000
    for a in range(len(w)):
        z = rng.standard_normal((n, len(hr), 3))
        x = mu[a][None] + np.einsum("hij,nhj->nhi", np.linalg.cholesky(cov[a]), z)
        hit = (
            np.sum((x[:, None] - S[None, :, None, :3]) ** 2, -1)
            <= (S[None, :, None, 3] + hr[None, None]) ** 2
        )
        pair += w[a] * hit.mean(0)
        union += w[a] * hit.any((1, 2)).mean()
    wt = np.asarray(p.times)
    t = float(cp.times[k])
    i = min(max(int(np.searchsorted(wt, t)) - 1, 0), len(wt) - 2)
    h = (wt[i + 1] - wt[i]) / cfg.substeps
    P, _ = monte_carlo_collision(p, q, np.linspace(t - h / 2, t + h / 2, 9), n_samples=n)
    f = lambda x: max(float(x), 1.0 / n)  # noqa: E731
    b = float(np.asarray(v.bound_checks)[k])
    return dict(
        screen=b / max(exact, 1e-12), pair=exact / f(pair.sum()), union=f(pair.sum()) / f(union),
        sweep=f(union) / f(P.max()),
    )  # fmt: skip


def looseness(suite, bound: str, delta: float = 0.95):
    """Rows of the returned bound / Monte Carlo truth at status-ok plans (module doc)."""
    cfg = PlannerConfig(n_waypoints=T, n_starts=16, n_iters=60, risk="body", bound=bound)
    fn = jax.jit(iamp.planner.plan, static_argnames="config")
    check = jax.jit(iamp.planner.verify, static_argnames="config")
    rng = np.random.default_rng(0)
    ratios, parts, ok, gaps = [], [], [], []
    for _, base in suite:
        p = base.replace(delta=delta)
        res = block(fn(p, config=cfg))
        ok.append(bool(res.ok))
        if not res.ok:
            continue
        q = np.asarray(res.trajectory)
        gaps.append(_human_gap(p, res.trajectory))
        wt = np.asarray(p.times)
        ts = np.unique(np.concatenate([np.linspace(a, b, 6) for a, b in zip(wt, wt[1:])]))
        P, _ = monte_carlo_collision(p, q, ts, n_samples=100_000, seed=len(ratios))
        v = check(res.trajectory, p, config=cfg)
        truth = float(P.max())
        if truth < 1e-4:  # too rare to measure with 10^5 samples
            continue
        ratios.append(float(v.max_bound) / truth)
        parts.append(_peak_split(p, q, cfg, v, rng))
    med = lambda key: float(np.median([x[key] for x in parts])) if parts else float("nan")  # noqa: E731
    row = dict(
        looseness=bound, delta=delta, success=float(np.mean(ok)),
        human_gap_cm=100 * float(np.median(gaps)) if gaps else float("nan"),
        measured=f"{len(ratios)}/{int(np.sum(ok))}",
        bound_over_mc_median=float(np.median(ratios)) if ratios else float("nan"),
        bound_over_mc_max=float(np.max(ratios)) if ratios else float("nan"),
        screen=med("screen"), pair=med("pair"), union=med("union"), sweep=med("sweep"),
    )  # fmt: skip
    print(row, flush=True)
    return [row]


if __name__ == "__main__":
    main(run, "problems", 6, "random problems per arm (plus the crossing problem)")
