"""Batched multi-start ITOMP: feasibility, Monte Carlo safety, Theorem 2, bad input."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import iamp_jax as iamp
from iamp_jax.planner import (
    INFEASIBLE,
    INVALID_INPUT,
    OK,
    CostWeights,
    PlannerConfig,
    PlannerTuning,
    PlanningProblem,
    crossing_problem,
    derivatives,
    hold_if_infeasible,
    static_human,
)
from iamp_jax.planner import initial_trajectories as _initial_trajectories
from iamp_jax.planner import verify as _verify

# Jitted once per config and problem shape (the eager versions compile op by op). Every
# test below that can uses CFG on the crossing problem's shapes (one box, one hypothesis
# of five spheres, no obstacle spheres): one compiled plan, shared with the README example
# and the confidence-sweep notebook through the session's compilation cache (conftest).
verify = jax.jit(_verify, static_argnames="config")
initial_trajectories = jax.jit(_initial_trajectories, static_argnames="config")

T = 16
# plain Adam, every iteration: the reference most tests below were written on (the
# default is the covariant update with early stopping, tested on its own)
PLAIN = dict(covariant=False, learning_rate=0.05, lr_decay=1.0, stop_every=0)
CFG = PlannerConfig(n_waypoints=T, n_starts=8, n_iters=60, **PLAIN)


@pytest.fixture(scope="module")
def problem():
    return crossing_problem(n_waypoints=T, delta=0.95)


@pytest.fixture(scope="module")
def result(problem):
    return iamp.plan(problem, config=CFG)


def _moving_spheres(robot, traj):
    S = np.asarray(jax.vmap(robot.spheres)(jnp.asarray(traj)))
    return S[:, np.asarray(robot.sphere_moving)]


def test_straight_line_infeasible_plan_feasible(problem, result):
    line = initial_trajectories(problem, CFG)[0]
    check = verify(line, problem, CFG)
    assert not bool(check.feasible) and float(check.max_bound) > 0.05
    assert result.status_name == "ok" and int(result.status) == OK
    assert float(result.max_bound) <= 1 - 0.95
    assert float(result.clearance) >= 0 and float(result.self_clearance) >= 0
    assert bool(result.feasible[result.best])
    assert np.all(np.isfinite(np.asarray(result.trajectory)))


def test_start_goal_exact_and_limits(problem, result):
    q = np.asarray(result.trajectory)
    np.testing.assert_array_equal(q[0], np.asarray(problem.q_start))
    np.testing.assert_array_equal(q[-1], np.asarray(problem.q_goal))
    r = problem.robot
    assert np.all(q >= np.asarray(r.q_limits[:, 0])) and np.all(q <= np.asarray(r.q_limits[:, 1]))
    v, a = derivatives(jnp.asarray(q), problem.times, problem.qd_start)
    assert np.all(np.abs(np.asarray(v)) <= np.asarray(r.v_limits) * (1 + 1e-3))
    assert np.all(np.abs(np.asarray(a)) <= np.asarray(r.a_limits) * (1 + 1e-3))


def test_monte_carlo_collision_probability(problem, result):
    """Sampled human centres against the robot spheres, per waypoint and per pair (eq. 7)."""
    rng = np.random.default_rng(0)
    h = problem.human
    S = _moving_spheres(problem.robot, result.trajectory)  # (T, R, 4)
    w = np.asarray(h.weights)
    n = 20000
    a = rng.choice(len(w), n, p=w / w.sum())
    worst_pair, worst_union = 0.0, 0.0
    for t in range(T):
        mu = np.asarray(h.means[:, t])[a]  # (n, H, 3)
        sd = np.sqrt(np.asarray(h.covs[:, t]))[a]
        c = mu + sd * rng.normal(size=mu.shape)
        d = np.linalg.norm(c[:, None] - S[t, None, :, None, :3], axis=-1)  # (n, R, H)
        hit = d <= S[t, None, :, None, 3] + np.asarray(h.radii)[None, None]
        p_pair = hit.mean(0).max()
        p_union = hit.any(axis=(1, 2)).mean()
        assert p_pair <= float(result.bound[t]) + 3 * np.sqrt(max(p_pair, 1e-4) / n)
        worst_pair, worst_union = max(worst_pair, p_pair), max(worst_union, p_union)
    assert worst_pair <= 1 - 0.95
    assert worst_union <= 1 - 0.95  # the whole body too, on this problem


def test_clearance_grows_with_delta():
    """Stricter confidence keeps the arm farther from the predicted forearm (no recompile)."""
    gaps, sizes = [], []
    for delta in (0.90, 0.95, 0.99):
        p = crossing_problem(n_waypoints=T, delta=delta, sigma=0.05)
        res = iamp.plan(p, config=CFG)
        sizes.append(iamp.plan._cache_size())  # other tests may have compiled other configs
        assert res.status_name == "ok", delta
        S = _moving_spheres(p.robot, res.trajectory)
        mu = np.asarray(p.human.means[0])  # (T, H, 3)
        d = np.linalg.norm(S[:, :, None, :3] - mu[:, None], axis=-1)
        gaps.append(float((d - S[:, :, None, 3] - np.asarray(p.human.radii)).min()))
    assert gaps[0] <= gaps[1] + 1e-3 and gaps[1] <= gaps[2] + 1e-3, gaps
    assert gaps[2] > gaps[0]
    assert sizes[-1] == sizes[0]  # a new delta does not recompile


@pytest.mark.slow
def test_theorem2_success_grows_with_starts():
    """P(some of n random starts succeeds) = 1 - (1 - p)^n (Theorem 2): the random-milestone
    starts are optimised independently (vmap), so starts 1..n of CFG's 8 are an n-start run
    (7 random starts x 20 seeds, on the program the other tests compiled)."""
    seeds = 20
    F = np.array(
        [
            np.asarray(iamp.plan(crossing_problem(n_waypoints=T, seed=s), config=CFG).feasible)
            for s in range(seeds)
        ]
    )[:, 1:]
    p = F.mean()
    assert 0.1 < p < 0.95
    ns = (1, 2, 4, 7)
    rates = [F[:, :n].any(1).mean() for n in ns]
    assert rates[-1] >= 0.9
    for n, rate in zip(ns, rates):
        pred = 1 - (1 - p) ** n
        assert abs(rate - pred) <= 3 * np.sqrt(pred * (1 - pred) / seeds) + 0.15, (n, rate, pred)


def test_no_recompile_across_data(problem):
    iamp.plan(problem, config=CFG)
    size = iamp.plan._cache_size()
    rng = np.random.default_rng(1)
    for i in range(6):  # every traced field changes on every call
        p = problem.replace(
            q_start=problem.q_start + rng.uniform(-0.1, 0.1, 7),
            q_goal=problem.q_goal + rng.uniform(-0.1, 0.1, 7),
            delta=rng.uniform(0.9, 0.99),
            box_half=problem.box_half * rng.uniform(0.9, 1.1),
            weights=CostWeights(human=float(rng.uniform(5, 20))),
            human=dataclasses.replace(
                problem.human, means=problem.human.means + rng.normal(0, 0.02, (1, 1, 1, 3))
            ),
            key=jax.random.PRNGKey(i),
        )
        res = iamp.plan(p, config=CFG)
        assert np.all(np.isfinite(np.asarray(res.trajectory)))
    assert iamp.plan._cache_size() == size


def test_a_plan_traces_the_check_once(problem, monkeypatch):
    """``plan`` traces ``verify`` once per pass of its final check (inside the loop's check
    branch): the loop's placeholder outputs come from the shapes, not from another trace
    of the check. Two passes with ``refine_starts`` (the one-column and the full bound),
    one without."""
    from iamp_jax.planner import _verify as verify_module

    calls = []

    def counted(*a, **k):
        calls.append(1)
        return _verify(*a, **k)

    monkeypatch.setattr(verify_module, "verify", counted)
    for refine, passes in ((0, 1), (2, 2)):
        calls.clear()
        cfg = dataclasses.replace(CFG, n_iters=5, refine_starts=refine)
        jax.jit(iamp.planner.plan, static_argnames="config").trace(problem, config=cfg)
        assert len(calls) == passes


def test_bad_input_errors(problem):
    r = problem.robot
    q = np.zeros(7)
    with pytest.raises(ValueError, match="NaN"):
        PlanningProblem.create(r, [np.nan] + [0.0] * 6, q)
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        PlanningProblem.create(r, np.zeros(6), q)
    with pytest.raises(ValueError, match="delta"):
        PlanningProblem.create(r, q, q, delta=1.2)
    with pytest.raises(ValueError, match="outside its limits"):
        PlanningProblem.create(r, q, [4.0] + [0.0] * 6)
    bad = static_human(np.zeros((2, 3)) + 0.5, 0.03, 0.05, 24)
    bad = dataclasses.replace(bad, covs=bad.covs.at[0, 3, 1, 2].set(-1e-3))
    with pytest.raises(ValueError, match="positive definite"):
        PlanningProblem.create(r, q, q, human=bad)
    with pytest.raises(ValueError, match="n_waypoints"):
        iamp.plan(PlanningProblem.create(r, q, q, n_waypoints=10), config=CFG)
    with pytest.raises(ValueError, match="window"):
        PlannerConfig(n_waypoints=10, window=(4, 12))


@pytest.mark.parametrize(
    "change",
    [
        dict(q_start=np.full(7, np.nan)),
        dict(delta=1.5),
        dict(q_goal=np.full(7, 3.1)),
        dict(covs=-1.0),
        dict(weights=3.0),
        dict(radii=np.nan),
        dict(box_half=-1.0),
        dict(cost=np.nan),
    ],
    ids=[
        "nan-start",
        "delta",
        "goal-outside-limits",
        "non-spd",
        "weights",
        "nan-radii",
        "negative-box",
        "nan-cost-weight",
    ],  # fmt: skip
)
def test_bad_traced_input_gives_status_not_nans(problem, change):
    """(A negative obstacle sphere radius is checked in the obstacle test below, whose
    problem has an obstacle sphere.)"""
    if "covs" in change:
        h = dataclasses.replace(problem.human, covs=problem.human.covs * change["covs"])
        p = problem.replace(human=h)
    elif "weights" in change:
        h = dataclasses.replace(problem.human, weights=problem.human.weights * change["weights"])
        p = problem.replace(human=h)
    elif "radii" in change:
        p = problem.replace(
            human=dataclasses.replace(problem.human, radii=problem.human.radii * np.nan)
        )
    elif "box_half" in change:
        p = problem.replace(box_half=problem.box_half * change["box_half"])
    elif "cost" in change:
        p = problem.replace(weights=dataclasses.replace(problem.weights, static=np.nan))
    else:
        p = problem.replace(**change)
    _assert_invalid_without_nans(iamp.plan(p, config=CFG))


def _assert_invalid_without_nans(res):
    assert int(res.status) == INVALID_INPUT and res.status_name == "invalid input"
    for leaf in jax.tree_util.tree_leaves(res):
        assert not np.any(np.isnan(np.asarray(leaf)))


def test_infeasible_is_reported_and_brakes(problem):
    # the forearm sits on the goal: no trajectory can end there safely (five spheres, as
    # in the crossing problem, so that the compiled plan is reused)
    goal_spheres = _moving_spheres(problem.robot, problem.q_goal[None])[0]
    h = static_human(goal_spheres[-5:, :3], 0.02, 0.06, T)
    p = problem.replace(human=h)
    res = iamp.plan(p, config=CFG)
    assert int(res.status) == INFEASIBLE and float(res.max_bound) > 0.05
    fb = hold_if_infeasible(res, p, 0.5, CFG)
    # at rest, braking is holding the start pose, and the start is far from the person
    np.testing.assert_allclose(np.asarray(fb.trajectory), np.broadcast_to(p.q_start, (T, 7)))
    assert float(fb.delay) == 0.5 and bool(fb.braking) and bool(fb.safe)
    ok = iamp.plan(problem, config=CFG)
    fb = hold_if_infeasible(ok, problem, 0.5, CFG)
    assert float(fb.delay) == 0.0 and not bool(fb.braking) and bool(fb.safe)
    assert np.allclose(np.asarray(fb.trajectory), np.asarray(ok.trajectory))


@pytest.mark.slow
def test_starts_shard_over_devices():
    """docs/design.md §5.11 on CPU: 4 forced host devices, the starts sharded with shard_map."""
    import os
    import subprocess
    import sys

    code = (
        "import jax, numpy as np, iamp_jax as iamp\n"
        "from iamp_jax.planner import PlannerConfig, crossing_problem\n"
        "assert len(jax.devices()) == 4\n"
        "cfg = PlannerConfig(n_waypoints=16, n_starts=8, n_iters=60)\n"
        "p = crossing_problem(n_waypoints=16)\n"
        "hlo = iamp.plan.lower(p, config=cfg).as_text()\n"
        "assert 'shard_map' in hlo or 'sharding' in hlo\n"
        "r = iamp.plan(p, config=cfg)\n"
        "assert r.status_name == 'ok' and float(r.max_bound) <= 0.05\n"
        "assert int(r.feasible.sum()) >= 2\n"
        "print('sharded ok', int(r.feasible.sum()))\n"
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "sharded ok" in out.stdout


@pytest.mark.slow
def test_window_sphere_obstacles_and_warm_start(problem):
    """The dynamic cost covers only config.window; static spheres are avoided; warm starts
    seed start 1; a negative sphere radius is invalid input. Both problems have one
    obstacle sphere, so one program is compiled."""
    r = problem.robot
    cfg = PlannerConfig(n_waypoints=T, n_starts=4, n_iters=60, window=(0, 4))
    # a zero-radius sphere far away: no constraint, only the shape of the second problem
    far = jnp.asarray([[10.0, 10.0, 10.0, 0.0]], jnp.float32)
    base = dataclasses.replace(problem, obstacle_spheres=far)
    # the forearm blocks the middle of the line, outside the window [0, 4): no constraint
    res = iamp.plan(base, config=cfg)
    assert res.status_name == "ok"
    # window (0, 4) covers the intervals that start at waypoints 0-3; waypoint 4 ends one
    assert np.all(np.asarray(res.bound)[5:] == 0.0)
    assert np.all(np.asarray(res.bound_checks)[4 * cfg.substeps :] == 0.0)
    # a static sphere on the line, outside the window, must be avoided over the whole
    # trajectory (the forearm stays where it was: outside the window it constrains nothing)
    line = initial_trajectories(base, cfg)[0]
    mid = _moving_spheres(r, line[T // 2][None])[0, -3]
    p = base.replace(obstacle_spheres=[[*mid[:3], 0.08]], warm=res.trajectory, use_warm=True)
    check = verify(line, p, cfg)
    assert float(check.clearance) < 0
    out = iamp.plan(p, config=cfg)
    assert out.status_name == "ok" and float(out.clearance) >= 0
    np.testing.assert_allclose(
        np.asarray(initial_trajectories(p, cfg)[1]), np.asarray(res.trajectory), atol=1e-6
    )
    # a negative sphere radius: invalid input, never NaNs
    bad = p.replace(obstacle_spheres=p.obstacle_spheres.at[0, 3].set(-0.1))
    _assert_invalid_without_nans(iamp.plan(bad, config=cfg))


def _numpy_basis(times):
    """The oracle of ``smoothing_basis``: the acceleration operator written out."""
    t = np.asarray(times, np.float64)
    T = len(t)
    dt = np.diff(t)
    dtb = np.concatenate([[0.0], dt, [0.0]])  # the ends: the parabola's 2 dv / h
    V = np.zeros((T + 1, T))  # velocities with a zero start velocity and a stop at the goal
    for i in range(T - 1):
        V[i + 1, i + 1], V[i + 1, i] = 1 / dt[i], -1 / dt[i]
    D = (V[1:] - V[:-1]) / (0.5 * (dtb[1:] + dtb[:-1]))[:, None]
    D = D[:, 1:-1]  # start and goal fixed
    B = np.linalg.inv(D.T @ D)
    return B / np.abs(B).sum(1).max()


def test_smoothing_basis_against_numpy():
    times = np.concatenate([np.linspace(0, 0.75, 9), np.linspace(0.75, 2.0, 8)[1:]])
    B = np.asarray(iamp.planner.smoothing_basis(jnp.asarray(times, jnp.float32)))
    ref = _numpy_basis(times)
    np.testing.assert_allclose(B, ref, atol=2e-3 * np.abs(ref).max())
    # one unit step in every coordinate moves no waypoint by more than one unit
    assert np.abs(B).sum(1).max() == pytest.approx(1.0, rel=1e-5)
    with pytest.raises(ValueError, match=r"times must have shape \(T,\) with T >= 3"):
        iamp.planner.smoothing_basis(jnp.zeros((2,)))


@pytest.mark.slow
def test_default_config_plans_smoother_in_fewer_iterations(problem, result):
    """The default (covariant update, 8 starts, at most 40 iterations, early stopping)
    gives a verified plan, smoother (eq. 12 on the waypoints) than plain Adam's 60."""
    res = iamp.plan(problem, config=PlannerConfig(n_waypoints=T))
    assert res.status_name == "ok" and float(res.max_bound) <= 1 - 0.95
    assert float(res.clearance) >= 0 and int(res.iterations) <= 40
    acc = {}
    for name, r in (("default", res), ("plain", result)):
        _, a = derivatives(r.trajectory, problem.times, problem.qd_start)
        acc[name] = float(jnp.mean(jnp.sum(a**2, -1)))
    assert acc["default"] < 0.8 * acc["plain"], acc


@pytest.mark.slow
def test_covariant_update_is_smoother(problem):
    """Adam in the smoothness metric's coordinates gives a feasible plan with lower mean
    squared acceleration (eq. 12 on the waypoints) than plain Adam on the same problem."""
    cov = dataclasses.replace(CFG, covariant=True)
    with pytest.raises(ValueError, match="covariant"):
        PlannerConfig(covariant=1)
    out = {}
    for name, cfg in (("plain", CFG), ("covariant", cov)):
        res = iamp.plan(problem, config=cfg)
        assert res.status_name == "ok" and float(res.max_bound) <= 0.05
        _, a = derivatives(res.trajectory, problem.times, problem.qd_start)
        out[name] = float(jnp.mean(jnp.sum(a**2, -1)))
    assert out["covariant"] < 0.8 * out["plain"], out


def test_seeds_leave_with_the_start_velocity(problem):
    """Every seed but the warm start leaves q_start with velocity qd_start (a replan in
    motion does not begin with a jump) and stops at the goal."""
    qd = jnp.linspace(-0.5, 0.5, problem.q_start.shape[0])
    p = problem.replace(qd_start=qd)
    seeds = np.asarray(initial_trajectories(p, CFG), np.float64)
    t = np.asarray(p.times, np.float64)
    v0 = (seeds[:, 1] - seeds[:, 0]) / (t[1] - t[0])
    vT = (seeds[:, -1] - seeds[:, -2]) / (t[-1] - t[-2])
    scale = np.abs(np.asarray(p.q_goal) - np.asarray(p.q_start)).max() / (t[-1] - t[0])
    assert np.max(np.abs(v0 - np.asarray(qd))) < 0.15 * np.abs(qd).max() + 0.3 * scale
    assert np.max(np.abs(vT)) < 0.3 * scale


def test_tuning_rejects_bad_values():
    with pytest.raises(ValueError, match="unknown tuning fields"):
        PlannerTuning.create(CFG, n_iters=3)
    with pytest.raises(ValueError, match="must be finite"):
        PlannerTuning.create(CFG, learning_rate=float("nan"))
    with pytest.raises(ValueError, match="stop_tol must be >= 0"):
        PlannerTuning.create(CFG, stop_tol=-0.1)
    for bad in (2.5, -1, True):
        with pytest.raises(ValueError, match="tuning stop_every must be 0 .off. or a positive"):
            PlannerTuning.create(CFG, stop_every=bad)
    with pytest.raises(ValueError, match="tuning check_first_block must be True or False"):
        PlannerTuning.create(CFG, check_first_block=1)
    t = PlannerTuning.create(CFG, stop_every=np.int64(7), check_first_block=np.bool_(False))
    assert t.stop_every.dtype == jnp.int32 and int(t.stop_every) == 7
    assert t.check_first_block.dtype == jnp.bool_ and not bool(t.check_first_block)


@pytest.mark.slow
def test_tuning_sweeps_without_recompiling(problem):
    """The float hyperparameters are traced (PlannerTuning): a sweep over the learning rate
    and the margins runs on one compiled program, the default tuning equals the config's
    values, and a different tuning changes the result."""
    fn = jax.jit(iamp.planner.plan, static_argnames="config")
    same = iamp.plan(problem, config=CFG)  # before counting: another jit of plan
    base = fn(problem, config=CFG, tuning=PlannerTuning.create(CFG))
    n = fn._cache_size()
    np.testing.assert_allclose(np.asarray(base.trajectory), np.asarray(same.trajectory), atol=1e-5)
    outs = []
    for lr, margin in ((0.02, 0.5), (0.1, 1.0)):
        t = PlannerTuning.create(CFG, learning_rate=lr, human_log_margin=margin, static_margin=0.03)
        outs.append(fn(problem, config=CFG, tuning=t))
    assert fn._cache_size() == n  # no recompilation
    assert not np.allclose(np.asarray(outs[0].trajectory), np.asarray(outs[1].trajectory))


@pytest.mark.slow
def test_interleaving_api_equals_plan_and_resumes(problem):
    """init / step / result (PlannerState) give plan's result, and the optimisation can be
    split into pieces (a control loop spends the time it has, then resumes). One step
    program (10 iterations a call) serves every split, and one plan program (early
    stopping is traced) serves both plans, so the test compiles 4 programs."""
    from iamp_jax import planner

    cfg = dataclasses.replace(CFG, shard_starts=False, covariant=True, learning_rate=0.2)
    init = jax.jit(planner.init, static_argnames="config")
    step = jax.jit(planner.step, static_argnames=("config", "n_iters"))
    result = jax.jit(planner.result, static_argnames="config")

    whole = iamp.plan(problem, config=cfg, tuning=PlannerTuning.create(cfg))
    state = init(problem, config=cfg)
    assert isinstance(state, planner.PlannerState) and int(state.iteration) == 0

    def stepped(n):  # n iterations from ``state``, in calls of 10
        s = state
        for _ in range(n // 10):
            s = step(s, problem, config=cfg, n_iters=10)
        return s

    part = stepped(20)
    assert int(part.iteration) == 20
    resumed = result(stepped(cfg.n_iters), problem, config=cfg)
    assert resumed.status_name == whole.status_name == "ok"
    with pytest.raises(ValueError, match="n_iters must be a non-negative int"):
        planner.step(state, problem, config=cfg, n_iters=-1)
    with pytest.raises(ValueError, match="make the state with init"):
        planner.step(state, problem, config=dataclasses.replace(cfg, n_starts=4), n_iters=1)
    np.testing.assert_allclose(
        np.asarray(resumed.trajectory), np.asarray(whole.trajectory), atol=1e-5
    )
    np.testing.assert_allclose(np.asarray(resumed.costs), np.asarray(whole.costs), rtol=1e-4)
    # with early stopping, the value of the iteration that ends the loop is the result's
    # cost: the same trajectories and costs as stepping that many iterations by hand (n
    # is a multiple of reselect_every here, so both re-select the pairs at the end; step
    # and result do not read stop_every, so cfg's programs serve)
    early = iamp.plan(
        problem, config=cfg, tuning=PlannerTuning.create(cfg, stop_every=10, stop_tol=0.05)
    )
    n = int(early.iterations)
    assert 0 < n < cfg.n_iters and n % 10 == 0
    by_hand = result(stepped(n), problem, config=cfg)
    np.testing.assert_allclose(
        np.asarray(by_hand.trajectory), np.asarray(early.trajectory), atol=1e-5
    )
    np.testing.assert_allclose(np.asarray(by_hand.costs), np.asarray(early.costs), rtol=1e-4)


@pytest.mark.slow
def test_early_stopping_returns_a_verified_plan_in_fewer_iterations(problem, result):
    """Early stopping's settings are traced (PlannerTuning): every variant below runs on
    one compiled program."""
    assert int(result.iterations) == CFG.n_iters  # off by default: every iteration runs
    cfg = dataclasses.replace(CFG, stop_every=10, stop_tol=0.05, check_first_block=False)

    def run(**overrides):
        return iamp.plan(problem, config=cfg, tuning=PlannerTuning.create(cfg, **overrides))

    early = run()
    n_programs = iamp.plan._cache_size()
    assert early.status_name == "ok"
    assert 20 <= int(early.iterations) < CFG.n_iters  # at least two blocks, then converged
    # checked after the first block too: it stops there when a start is already feasible
    first = run(check_first_block=True)
    assert first.status_name == "ok" and float(first.max_bound) <= 1 - 0.95
    assert int(first.iterations) == 10  # one block (the crossing problem's is feasible)
    assert float(early.max_bound) <= 1 - 0.95 and float(early.clearance) >= 0
    # stop_tol 0 never counts as converged unless the cost stopped moving at all
    never = run(stop_tol=0.0)
    assert int(never.iterations) >= int(early.iterations)
    # blocks that do not divide n_iters: the last one is partial, never past n_iters
    odd = run(stop_every=7, stop_tol=0.0)
    assert odd.status_name == "ok"
    assert int(odd.iterations) == CFG.n_iters or int(odd.iterations) % 7 == 0
    # stop_every 0 is off: the same iterations and plan as the static CFG (stop_every=0)
    off = run(stop_every=0, stop_tol=CFG.stop_tol)
    assert int(off.iterations) == CFG.n_iters
    np.testing.assert_allclose(np.asarray(off.trajectory), np.asarray(result.trajectory), atol=1e-5)
    assert iamp.plan._cache_size() == n_programs  # no recompilation
    with pytest.raises(ValueError, match="stop_every"):
        PlannerConfig(n_iters=60, stop_every=-1)
    with pytest.raises(ValueError, match="stop_tol"):
        PlannerConfig(stop_tol=-1.0)
    with pytest.raises(ValueError, match="check_first_block"):
        PlannerConfig(check_first_block=1)


# ---- verify as executed (a polynomial per interval) -------------------------------------


def _linear_pieces(q, times):
    """(T - 1, 2, dof) the linear interpolation of q as an ``ExecutedMotion``'s pieces."""
    q, times = np.asarray(q, np.float64), np.asarray(times, np.float64)
    c = np.stack([q[:-1], np.diff(q, axis=0) / np.diff(times)[:, None]], 1)
    return iamp.planner.ExecutedMotion(jnp.asarray(c, jnp.float32))


def test_bernstein_ranges_bound_dense_sampling_tightly():
    from iamp_jax.planner._verify import _poly_ranges

    rng = np.random.default_rng(3)
    times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.05, 0.4, 7)]))
    c = rng.normal(0, 1, (7, 6, 3)) / (np.arange(6) + 1.0)[None, :, None] ** 2
    n = 4
    for order in range(3):
        lo, hi, start, end = (
            np.asarray(x)
            for x in _poly_ranges(jnp.asarray(c, jnp.float32), jnp.asarray(times), n, order)
        )
        for i in range(7):
            h = times[i + 1] - times[i]
            for k in range(n):
                s = np.linspace(k * h / n, (k + 1) * h / n, 101)
                d = np.polynomial.polynomial.polyder(c[i], order) if order else c[i]
                vals = np.polynomial.polynomial.polyval(s, d)  # (3, 101)
                assert np.all(lo[i, k] <= vals.min(1) + 1e-5)
                assert np.all(hi[i, k] >= vals.max(1) - 1e-5)
                # the hull is tight on a short sub-interval
                assert np.all(hi[i, k] - vals.max(1) <= 0.05 * (np.ptp(vals, 1) + 1e-3) + 1e-4)
            np.testing.assert_allclose(start[i], d[0] if order else c[i, 0], atol=1e-5)
            full = np.polynomial.polynomial.polyval(h, d)
            np.testing.assert_allclose(end[i], full, rtol=1e-4, atol=1e-5)


def test_executed_linear_pieces_check_the_same_spheres_as_verify(problem, result):
    """The executed check is the waypoint check's machinery: linear pieces give the same
    check points, clearances and bound; only the limits differ (their velocity jumps)."""
    traj = result.trajectory
    lin = _linear_pieces(traj, problem.times)
    a, b = verify(traj, problem, CFG), verify(traj, problem, CFG, executed=lin)
    for f in ("clearance", "self_clearance", "max_bound"):
        np.testing.assert_allclose(float(getattr(a, f)), float(getattr(b, f)), atol=1e-5)
    np.testing.assert_allclose(np.asarray(a.bound_checks), np.asarray(b.bound_checks), atol=1e-5)
    assert bool(a.limits_ok) and not bool(b.limits_ok)  # piecewise-linear is not C^1


def test_executed_check_jit_equals_eager_and_compiles_once(problem, result):
    from iamp_jax.sim._track import quintic_spline

    times = np.asarray(problem.times, np.float64)
    q = np.asarray(result.trajectory, np.float64)
    motion = quintic_spline(times, q, np.zeros(7), np.zeros(7)).motion()
    jitted = jax.jit(_verify, static_argnames="config")
    a = jitted(result.trajectory, problem, CFG, executed=motion)
    b = _verify(result.trajectory, problem, CFG, executed=motion)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    size = jitted._cache_size()
    rng = np.random.default_rng(4)
    q2 = q + rng.normal(0, 0.01, q.shape)
    q2[0] = q[0]
    other = quintic_spline(times * 1.1, q2, np.zeros(7), np.zeros(7)).motion()
    p2 = problem.replace(times=jnp.asarray(times * 1.1, jnp.float32), delta=0.9)
    c = jitted(jnp.asarray(q2, jnp.float32), p2, CFG, executed=other)
    assert jitted._cache_size() == size
    assert float(c.violation) != float(a.violation)  # other values, the same program


def test_executed_check_errors(problem, result):
    bad = iamp.planner.ExecutedMotion(jnp.zeros((T - 2, 6, 7)))
    with pytest.raises(ValueError, match=r"one polynomial per waypoint interval"):
        _verify(result.trajectory, problem, CFG, executed=bad)
    ok = _linear_pieces(result.trajectory, problem.times)
    with pytest.raises(ValueError, match="substeps >= 1"):
        _verify(result.trajectory, problem, dataclasses.replace(CFG, substeps=0), executed=ok)


def test_end_accelerations_are_the_parabolas():
    """At both ends ``derivatives`` gives the acceleration of the parabola that meets the
    given velocity (the motion from rest or to rest), exact on a parabola."""
    h, a = 0.1, 3.0
    t = np.arange(6) * h
    q = (0.5 * a * t**2)[:, None]  # from rest at constant acceleration a
    _, acc = iamp.planner.derivatives(jnp.asarray(q), jnp.asarray(t), jnp.zeros(1))
    np.testing.assert_allclose(np.asarray(acc)[:-1, 0], a, rtol=1e-5)
    q_stop = q[::-1] - q[-1]  # the same parabola backwards, coming to rest
    v0 = jnp.asarray([-a * t[-1]])
    _, acc = iamp.planner.derivatives(jnp.asarray(q_stop), jnp.asarray(t), v0)
    np.testing.assert_allclose(np.asarray(acc)[1:, 0], a, rtol=1e-4)
