"""``iamp demo``: the main job on the embedded default data, with what exists so far.

Five stages, each reporting its compile and run time separately:
1. DTW on skeleton-like windows (10 joints x 3 = 30 dims, 15 frames = 1 s at 15 Hz).
2. GAK on the same windows.
3. A FITC sparse GP fitted on a 1-D function.
4. The collision bound on a batch of robot-sphere / human-sphere pairs, checked against
   Monte Carlo.
5. The intention predictor, trained on the synthetic 1x4 table task and evaluated on a
   held-out subject (hand MHD at 1 s, next-action probability, latency).
6. The planner: at several moments of a held-out demonstration, the prediction becomes
   human sphere Gaussians (eqs. 8-9) and the iiwa14 plans a sweep across its side of the
   table (start and goal by IK) with delta = 0.95 on the whole-body, continuous-time bound;
   when no start is feasible it brakes, and the braking is checked too; so is the
   straight line.
The MDP task planner and the simulator join the demo with their issues.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from . import kernels
from .human import synthetic
from .predict import IntentionPredictor, PredictorConfig, evaluate


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    run = time.perf_counter() - t0
    return out, max(first - run, 0.0), run


def _windows(rng, n, T=15, J=10):
    """Smooth random reaching-like joint trajectories, (n, T, 3J) metres."""
    t = np.linspace(0, 1, T)[None, :, None]
    start = rng.normal(0, 0.2, (n, 1, 3 * J))
    goal = start + rng.normal(0, 0.25, (n, 1, 3 * J))
    s = 10 * t**3 - 15 * t**4 + 6 * t**5  # minimum jerk
    return (start + (goal - start) * s + rng.normal(0, 0.005, (n, T, 3 * J))).astype(np.float32)


def _plan_stage(pred, test, quick: bool) -> dict:
    """Plan around predicted human motion at several moments of a held-out demo."""
    from . import planner, robot
    from .task import progress_states

    arm = robot.iiwa14()
    ends = robot.ik(
        arm, np.array([[0.1, 0.55, 0.3], [0.1, -0.55, 0.3]]), q_init=[0, 0.9, 0, -1.4, 0, 0.8, 0]
    )
    if not bool(np.all(ends.success)):
        raise RuntimeError("IK failed for the demo's start and goal.")
    T, delta = 16, 0.95
    times = np.linspace(0.0, 2.0, T)
    if quick:
        cfg = planner.PlannerConfig(n_waypoints=T, n_starts=4, n_iters=30)
    else:
        cfg = planner.PlannerConfig(n_waypoints=T, n_starts=8, n_iters=60)
    table = np.eye(4)
    table[:3, 3] = [0.45, 0.0, -0.01]
    fn = jax.jit(planner.plan, static_argnames="config")
    # the straight-line check: one compiled program, not op by op
    initial = jax.jit(planner.initial_trajectories, static_argnames="config")
    check = jax.jit(planner.verify, static_argnames="config")
    d = test[0]
    n_p, n_f = pred.config_.features.n_p, pred.config_.features.n_f
    prog = progress_states(d.labels, test.n_actions)
    # moments whose window has every joint tracked at least once (a dropout that covers
    # the whole window is refused by the predictor: a control loop would hold instead)
    moments = [
        s for s in range(2 * n_p, d.n_frames - n_f, 25) if d.valid[s - n_p + 1 : s + 1].any(0).all()
    ][: 2 if quick else 8]
    runs, ok, worst, line_worst, compile_s, brake_safe = [], 0, 0.0, 0.0, 0.0, 0
    for k, s in enumerate(moments):
        w = slice(s - n_p + 1, s + 1)
        hp = pred.predict(d.positions[w], prog[s], valid=d.valid[w])
        hs = planner.human_spheres(hp, test.skeleton, times)
        prob = planner.PlanningProblem.create(
            arm, ends.q[0], ends.q[1], times=times, human=hs, delta=delta,
            boxes=[(table, [0.9, 0.9, 0.01])], seed=k,
        )  # fmt: skip
        t0 = time.perf_counter()
        res = jax.block_until_ready(fn(prob, config=cfg))
        dt = time.perf_counter() - t0
        if k == 0:
            t1 = time.perf_counter()
            res = jax.block_until_ready(fn(prob, config=cfg))
            compile_s = dt - (time.perf_counter() - t1)
        else:
            runs.append(dt)
        ok += res.ok
        if res.ok:
            worst = max(worst, float(res.max_bound))
        else:  # no start is feasible: brake to rest, itself checked
            brake_safe += bool(planner.hold_if_infeasible(res, prob, 0.5, cfg).safe)
        line = initial(prob, cfg)[0]
        line_worst = max(line_worst, float(check(line, prob, cfg).max_bound))
    return dict(
        steps=len(moments),
        ok=int(ok),
        braking_safe=int(brake_safe),
        delta=delta,
        max_bound=worst,
        line_bound=line_worst,
        compile_s=max(compile_s, 0.0),
        run_ms=1e3 * float(np.median(runs)) if runs else float("nan"),
    )


def run_demo(quick: bool = False, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    n = 50 if quick else 200
    pairs = 2**12 if quick else 2**18
    results: dict = {}
    stages = tqdm(total=6, desc="iamp demo", unit="stage")

    X = _windows(rng, n)
    D, c, r = _timed(jax.jit(kernels.dtw_matrix), X, X)
    results["dtw_matrix"] = dict(
        shape=list(D.shape), compile_s=c, run_ms=r * 1e3, us_per_pair=r / n**2 * 1e6
    )
    stages.update()

    sigma = kernels.gak_sigma(X, seed=seed)
    G, c, r = _timed(jax.jit(kernels.gak_matrix), X, X, sigma)
    eig_min = float(np.linalg.eigvalsh(np.asarray(G, np.float64)).min())
    results["gak_matrix"] = dict(
        shape=list(G.shape), sigma=sigma, compile_s=c, run_ms=r * 1e3, min_eigenvalue=eig_min
    )
    stages.update()

    x = np.sort(rng.uniform(-3, 3, 500))
    y = np.sin(2 * x) + 0.1 * rng.normal(size=500)
    z = np.linspace(-3, 3, 30)
    xs = np.linspace(-3.5, 3.5, 200)

    def se(a, b):
        return jnp.exp(-0.5 * (a[:, None] - b[None, :]) ** 2 / 0.5**2)

    def fit(xx, yy):
        return kernels.fitc_predict(
            se(z, z), se(z, xx), jnp.ones(len(xx)), yy, 0.01, se(z, xs), jnp.ones(len(xs))
        )

    (mean, var), c, r = _timed(jax.jit(fit), x, y)
    rmse = float(np.sqrt(np.mean((np.asarray(mean) - np.sin(2 * xs)) ** 2)))
    results["fitc"] = dict(N=500, M=30, compile_s=c, run_ms=r * 1e3, rmse_vs_truth=rmse)
    stages.update()

    Q, _ = np.linalg.qr(rng.normal(size=(pairs, 3, 3)))
    sig = rng.uniform(0.02, 0.15, (pairs, 3))
    S = ((Q * sig[:, None, :] ** 2) @ np.transpose(Q, (0, 2, 1))).astype(np.float32)
    mu = (rng.normal(size=(pairs, 3)) * 0.3).astype(np.float32)
    o = np.zeros((pairs, 3), np.float32)
    rad = rng.uniform(0.08, 0.2, pairs).astype(np.float32)
    B, c, r = _timed(jax.jit(jax.vmap(kernels.sphere_collision_bound)), mu, S, o, rad)
    B = np.asarray(B)
    # Monte Carlo check on a few pairs
    idx = rng.choice(pairs, 64, replace=False)
    ok = 0
    for i in idx:
        smp = rng.multivariate_normal(mu[i], S[i], size=4000)
        p = np.mean(np.linalg.norm(smp - o[i], axis=1) <= rad[i])
        ok += B[i] >= p - 4 * np.sqrt(max(p * (1 - p), 1 / 4000) / 4000)
    results["collision_bound"] = dict(
        pairs=pairs,
        compile_s=c,
        run_ms=r * 1e3,
        Mbounds_per_s=pairs / r / 1e6,
        mc_checked=len(idx),
        mc_bound_held=int(ok),
    )
    stages.update()

    db = synthetic.table_task(
        seed=seed, n_subjects=3 if quick else 6, demos_per_subject=1 if quick else 4
    )
    test_subject = db.subjects[-1]
    train, test = db.split_by_subject([test_subject])
    cfg = PredictorConfig(
        spgp_steps=20 if quick else 100,
        max_windows=80 if quick else 300,
        ivm_sigma=5.0 if quick else None,
        ivm_lam=1e-3 if quick else None,
        progress=False,
    )
    t0 = time.perf_counter()
    pred = IntentionPredictor().fit(train, cfg)
    train_s = time.perf_counter() - t0
    ev = evaluate(pred, test, step=3)
    results["predictor"] = dict(train_s=train_s, order=db.meta["order"], **ev)
    stages.update()
    results["planner"] = _plan_stage(pred, test, quick)
    stages.update()
    stages.close()

    print(f"\niamp-jax kernel tour ({jax.devices()[0].platform}, float32)")
    print(f"{'stage':<18}{'compile s':>10}{'run ms':>10}  result")
    rows = [
        (
            "dtw_matrix",
            results["dtw_matrix"],
            f"{n}x{n} windows, {results['dtw_matrix']['us_per_pair']:.2f} us/pair",
        ),
        ("gak_matrix", results["gak_matrix"], f"PSD: min eigenvalue {eig_min:.2e}"),
        ("fitc_predict", results["fitc"], f"N=500, M=30, RMSE vs truth {rmse:.3f}"),
        (
            "collision_bound",
            results["collision_bound"],
            f"{results['collision_bound']['Mbounds_per_s']:.1f} M bounds/s; bound >= MC in "
            f"{ok}/{len(idx)}",
        ),
    ]
    for name, rres, text in rows:
        print(f"{name:<18}{rres['compile_s']:>10.2f}{rres['run_ms']:>10.2f}  {text}")
    p = results["predictor"]
    print(
        f"{'predictor':<18}{p['train_s']:>10.1f}{p['p50_ms']:>10.2f}  1x4 {p['order']}, held-out "
        f"subject: hand MHD {p['mhd_cm']:.1f} cm (paper 6.7), true next action p = "
        f"{p['next_true_p']:.2f}, p99 {p['p99_ms']:.2f} ms (train s / p50 ms)"
    )
    pl = results["planner"]
    print(
        f"{'plan':<18}{pl['compile_s']:>10.2f}{pl['run_ms']:>10.2f}  iiwa14 around the predicted "
        f"person: {pl['ok']}/{pl['steps']} steps ok (else brake: "
        f"{pl['braking_safe']}/{pl['steps'] - pl['ok']} safe), body bound "
        f"{pl['max_bound']:.3g} <= {1 - pl['delta']:.2f}; straight line {pl['line_bound']:.3g}"
    )
    return results
