"""One replanning step of the batched multi-start ITOMP on the iiwa14.

Issue 3/5 targets: 32 starts, 24 waypoints, 100 iterations of plain Adam (the quality
reference, ``REFERENCE``), the full cost, 4 action hypotheses and about 20 human spheres:
at most 50 ms on 2 cores (the paper's 0.5 s is its replanning period, not a measured
planning time), at least 8x the throughput of the same code looping over the same starts
in Python, and a compile time of at most 15 s. Beside it, the default configuration
(covariant update, 8 starts, at most 40 iterations, early stopping) on the same problem.
Also: the Theorem 2 success rate against n_starts, plotted to bench/results/theorem2.png.
The Python loop optimises the batched run's own seeds, one start per call (the same
program at n_starts = 1). The sharded row runs the reference step in a subprocess with
the 2 cores exposed as 2 host devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``). Two more rows run the reference
and the default in subprocesses with XLA:CPU's multi-output fusion and loop unrolling off
(``iamp_jax.PLANNING_XLA_FLAGS``, the setting of ``iamp demo`` and ``iamp reproduce``).
Run: python bench/bench_plan.py [--starts 32] [--json FILE]
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np
from _common import PLAIN, RESULTS, block, in_subprocess, main, report, time_jax

import iamp_jax as iamp
from iamp_jax.planner import PlannerConfig, crossing_problem

REFERENCE = PlannerConfig(n_waypoints=24, n_starts=32, n_iters=100, **PLAIN)


def _step(cfg: PlannerConfig, T: int = 24):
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
    # the default optimiser without early stopping: every start runs all iterations
    cfg = PlannerConfig(n_waypoints=16, n_starts=max_starts, n_iters=iters, stop_every=0)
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


_SUBPROCESS = """
import time, jax, numpy as np, iamp_jax as iamp
from iamp_jax.planner import PlannerConfig, crossing_problem
cfg = {config}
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


def _subprocess(impl: str, config: str, xla_flags: str):
    """The crossing step with ``config`` (source text) in a fresh process whose XLA
    reads ``xla_flags``."""
    line, err = in_subprocess(_SUBPROCESS.format(config=config), xla_flags)
    if line is None:
        return dict(impl=impl, error=err[-300:])
    n, c, r, status = line.split()
    return dict(impl=impl.format(n=n), compile_s=float(c), run_ms=float(r) * 1e3, status=status)


def _sharded(starts: int, devices: int):
    """The reference step with the starts sharded over ``devices`` forced host devices."""
    config = f"PlannerConfig(n_waypoints=24, n_starts={starts}, n_iters=100, **{PLAIN!r})"
    flags = f"--xla_force_host_platform_device_count={devices}"
    return _subprocess(f"plan: {starts} starts shard_map over {{n}} host devices", config, flags)


def _loop_same_starts(cfg: PlannerConfig, prob):
    """The batched run's own seeds optimised one per call (the same program at
    n_starts = 1), then the same verification and choice: (run s, status)."""
    from iamp_jax.planner._costs import human_factors
    from iamp_jax.planner._plan import _choose, _sanitise
    from iamp_jax.planner._problem import PlannerTuning
    from iamp_jax.planner._program import _optimise

    one = dataclasses.replace(cfg, n_starts=1)

    @jax.jit
    def single(p, x):  # x (1, T-2, dof): one seed's interior waypoints
        q, _ = _sanitise(p, one)
        return _optimise(q, human_factors(q, one), x, PlannerTuning.create(one), config=one)

    @jax.jit
    def seeds(p):
        q, valid = _sanitise(p, cfg)
        return iamp.planner.initial_trajectories(q, cfg)[:, 1:-1], valid, q

    x0, valid, q = seeds(prob)
    block(single(prob, x0[:1]))
    t0 = time.perf_counter()
    outs = [block(single(prob, x0[s : s + 1])) for s in range(cfg.n_starts)]
    cat = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *[o[:3] for o in outs])
    res = _choose(prob, q, valid, *cat, cfg.n_iters)
    return time.perf_counter() - t0, res.status_name


def run(starts: int = 32, out: str | None = None):
    ref = dataclasses.replace(REFERENCE, n_starts=starts)
    cfg, prob, fn, compile_s, run_s, res = _step(ref)
    rows = [
        dict(
            impl=f"reference: {starts} starts x 100 plain Adam, vmapped",
            compile_s=compile_s,
            run_ms=run_s * 1e3,
            status=res.status_name,
            max_bound=float(res.max_bound),
            n_feasible=int(res.feasible.sum()),
        )
    ]
    loop, status = _loop_same_starts(ref, prob)
    rows.append(
        dict(impl=f"Python loop over the same {starts} starts", run_ms=loop * 1e3, status=status)
    )
    default = PlannerConfig(n_waypoints=24)
    _, _, _, cd, rd, resd = _step(default)
    rows.append(
        dict(
            impl=f"default: covariant {default.n_starts} starts, <= {default.n_iters} "
            f"iterations, early stop every {default.stop_every}",
            compile_s=cd,
            run_ms=rd * 1e3,
            status=resd.status_name,
            iterations=int(resd.iterations),
        )
    )
    rows.append(_sharded(starts, 2))
    # XLA:CPU's multi-output fusion and loop unrolling off (``iamp_jax._xla``, what
    # ``iamp demo`` and ``iamp reproduce`` use): a process-wide setting, so each in its
    # own process
    for impl, config in (
        (f"reference, {starts} starts", f"PlannerConfig(n_waypoints=24, n_starts={starts}, "
         f"n_iters=100, **{PLAIN!r})"),
        ("default", "PlannerConfig(n_waypoints=24)"),
    ):  # fmt: skip
        rows.append(
            _subprocess(f"{impl}, fusion and unrolling off", config, iamp.PLANNING_XLA_FLAGS)
        )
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
