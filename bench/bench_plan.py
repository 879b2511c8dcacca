"""One replanning step of the batched multi-start ITOMP on the iiwa14.

Issue 3/5 targets: 32 starts, 24 waypoints, 100 iterations, the full cost, 4 action
hypotheses and about 20 human spheres: at most 50 ms on 2 cores (the paper's step is
500 ms), at least 8x the throughput of the same code looping over starts in Python, and a
compile time of at most 15 s. Also: the Theorem 2 success rate against n_starts, plotted to
bench/results/theorem2.png.
The sharded row runs the same step in a subprocess with the 2 cores exposed as 2 host
devices (``XLA_FLAGS=--xla_force_host_platform_device_count=2``).
Run: python bench/bench_plan.py [--starts 32] [--json FILE]
"""

from __future__ import annotations

import time

import jax
import numpy as np
from _common import RESULTS, block, main, report, time_jax

import iamp_jax as iamp
from iamp_jax.planner import PlannerConfig, crossing_problem


def _step(starts: int, iters: int = 100, T: int = 24):
    cfg = PlannerConfig(n_waypoints=T, n_starts=starts, n_iters=iters)
    prob = crossing_problem(n_waypoints=T, n_actions=4, n_spheres=22)
    fn = jax.jit(iamp.planner.plan, static_argnames="config")
    t0 = time.perf_counter()
    fn.lower(prob, config=cfg).compile()
    compile_s = time.perf_counter() - t0
    _, run = time_jax(lambda p: fn(p, config=cfg), prob, repeats=5)
    res = fn(prob, config=cfg)
    return cfg, prob, fn, compile_s, run, res


def theorem2(n_seeds: int = 20, max_starts: int = 16, iters: int = 30):
    """Success rate of the first n random starts over seeds, and 1 - (1 - p)^n."""
    cfg = PlannerConfig(n_waypoints=16, n_starts=max_starts, n_iters=iters)
    F = np.array(
        [
            np.asarray(iamp.plan(crossing_problem(n_waypoints=16, seed=s), config=cfg).feasible)
            for s in range(n_seeds)
        ]
    )
    F = F[:, 1:]  # the random-milestone starts (start 0, the straight line, is deterministic)
    ns = np.arange(1, max_starts)
    rate = np.array([F[:, :n].any(1).mean() for n in ns])
    p = float(F.mean())
    pred = 1 - (1 - p) ** ns
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.2))
        ax.plot(ns, rate, "o-", label=f"measured ({n_seeds} seeds)")
        ax.plot(ns, pred, "--", label=f"1 - (1 - p)^n, p = {p:.2f}")
        ax.set_xlabel("random starts n")
        ax.set_ylabel("P(feasible plan)")
        ax.set_title("Theorem 2 on the crossing problem")
        ax.legend()
        fig.tight_layout()
        RESULTS.mkdir(exist_ok=True)
        fig.savefig(RESULTS / "theorem2.png", dpi=120)
    except ImportError:
        pass
    return p, rate, pred


_SHARDED = """
import time, jax, numpy as np, iamp_jax as iamp
from iamp_jax.planner import PlannerConfig, crossing_problem
cfg = PlannerConfig(n_waypoints=24, n_starts={starts}, n_iters=100)
p = crossing_problem(n_waypoints=24, n_actions=4, n_spheres=22)
t = time.perf_counter(); jax.block_until_ready(iamp.plan(p, config=cfg))
first = time.perf_counter() - t
ts = []
for _ in range(5):
    t = time.perf_counter(); r = jax.block_until_ready(iamp.plan(p, config=cfg))
    ts.append(time.perf_counter() - t)
run = float(np.median(ts))
print("RESULT", len(jax.devices()), first - run, run, r.status_name)
"""


def _sharded(starts: int, devices: int):
    """The same step with the starts sharded over ``devices`` forced host devices."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    out = subprocess.run(
        [sys.executable, "-c", _SHARDED.format(starts=starts)],
        env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT")]
    if not line:
        return dict(impl=f"plan sharded over {devices} devices", error=out.stderr[-300:])
    _, n, c, r, status = line[0].split()
    return dict(
        impl=f"plan: {starts} starts shard_map over {n} host devices",
        compile_s=float(c),
        run_ms=float(r) * 1e3,
        status=status,
    )


def run(starts: int = 32, out: str | None = None):
    cfg, prob, fn, compile_s, run_s, res = _step(starts)
    rows = [
        dict(
            impl=f"plan: {starts} starts vmapped, lax.scan x100",
            compile_s=compile_s,
            run_ms=run_s * 1e3,
            status=res.status_name,
            max_bound=float(res.max_bound),
            n_feasible=int(res.feasible.sum()),
        )
    ]
    # the same program, one start at a time, looped in Python
    cfg1 = PlannerConfig(n_waypoints=24, n_starts=1, n_iters=100)
    block(fn(prob, config=cfg1))
    keys = [jax.random.PRNGKey(s) for s in range(starts)]
    t0 = time.perf_counter()
    for k in keys:
        block(fn(prob.replace(key=k), config=cfg1))
    loop = time.perf_counter() - t0
    rows.append(dict(impl=f"Python loop over {starts} single-start plans", run_ms=loop * 1e3))
    # the authors' released setting: 8 parallel trajectories
    _, _, _, c8, r8, res8 = _step(8, iters=50)
    rows.append(
        dict(
            impl="plan: 8 starts, 50 iterations",
            compile_s=c8,
            run_ms=r8 * 1e3,
            status=res8.status_name,
        )
    )
    rows.append(_sharded(starts, 2))
    for row in rows:
        if "run_ms" in row:
            row["vs_batched"] = row["run_ms"] / rows[0]["run_ms"]
    p, rate, pred = theorem2()
    rows.append(
        dict(
            impl="Theorem 2 (16 starts, 20 seeds)",
            p_single=p,
            rate_n1=float(rate[0]),
            rate_n2=float(rate[1]),
            rate_n4=float(rate[3]),
            rate_n16=float(rate[-1]),
        )
    )
    return report("plan", rows, out)


if __name__ == "__main__":
    main(run, "starts", 32, "number of starts")
