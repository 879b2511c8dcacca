"""What status ok guarantees: the whole body, in continuous time, with numbers that agree.

Monte Carlo on random scenarios (not the crossing problem), a case that separates the body
check from the per-pair check, a fast motion that only the continuous check catches, the
sweep bound against dense sampling, agreement with the kernels, and the braking fallback.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import iamp_jax as iamp
from iamp_jax import kernels
from iamp_jax.planner import (
    PlannerConfig,
    PlanningProblem,
    brake,
    check_points,
    hold_if_infeasible,
    monte_carlo_collision,
    random_problem,
    static_human,
)
from iamp_jax.planner import verify as _verify_eager

verify = jax.jit(_verify_eager, static_argnames="config")
check_points_jit = jax.jit(check_points, static_argnames="config")


def _moving(robot):
    return np.asarray(robot.sphere_moving)


@pytest.mark.parametrize("robot_name", ["iiwa14", "fetch_arm"])
def test_sweep_bound_covers_dense_sampling(robot_name):
    robot = getattr(iamp.robot, robot_name)()
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.q_limits).T
    f = jax.jit(jax.vmap(robot.spheres))
    sw = jax.jit(robot.swept_spheres)
    L = np.asarray(robot.lever_arms())
    taus = np.linspace(-1, 1, 201)
    for it in range(40):
        q = rng.uniform(lo, hi)
        dq = rng.normal(0, 0.3 if it % 2 else 0.05, robot.dof)
        S = np.asarray(f(jnp.asarray(q + taus[:, None] * dq, jnp.float32)))
        travel = np.max(np.linalg.norm(S[:, :, :3] - S[100, :, :3], axis=-1), axis=0)
        grown = np.asarray(sw(jnp.asarray(q, jnp.float32), jnp.asarray(dq, jnp.float32)))
        bound = grown[:, 3] - np.asarray(robot.sphere_radius)
        assert np.all(travel <= bound + 1e-5)
        np.testing.assert_allclose(grown[:, :3], S[100, :, :3], atol=1e-5)
    # static lever arms bound the distance to every axis at random configurations
    assert np.all(L >= 0) and np.all(L[~_moving(robot)] == 0)


def _held(robot, q, T):
    return np.broadcast_to(np.asarray(q, np.float32), (T, robot.dof))


def _six_beside_the_arm(gap: float):
    """The arm held at one pose, six human spheres (sd 3 cm) ``gap`` m beyond contact along
    +y from six of its spheres (the arm lies in the xz plane at this q)."""
    robot = iamp.robot.iiwa14()
    T, q = 3, np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    S = np.asarray(robot.spheres(jnp.asarray(q, jnp.float32)))[_moving(robot)]
    pick = np.linspace(3, len(S) - 1, 6).astype(int)
    centres = S[pick, :3] + np.array([0.0, 1.0, 0.0]) * (S[pick, 3:4] + 0.05 + gap)
    human = static_human(centres, 0.03, 0.05, T)
    p = PlanningProblem.create(robot, q, q, n_waypoints=T, human=human, delta=0.95)
    return p, jnp.asarray(_held(robot, q, T))


def test_body_check_fails_where_every_pair_passes():
    """Six human spheres, each alone well under 1 - delta against the arm, together over."""
    p, traj = _six_beside_the_arm(0.08)
    by = {r: verify(traj, p, PlannerConfig(n_waypoints=3, risk=r)) for r in ("pair", "body")}
    assert float(by["pair"].max_bound) <= 0.05 < float(by["body"].max_bound)
    assert bool(by["pair"].feasible) and not bool(by["body"].feasible)


def test_grid_bound_certifies_a_body_the_box_bound_cannot():
    """The old union bound (eq. 11 and the box, "min") exceeds 1 - delta = 0.05 on a body
    whose Monte Carlo probability is 0.017; the grid bound certifies it, and both stay
    above the truth."""
    p, traj = _six_beside_the_arm(0.09)
    old, new = (verify(traj, p, PlannerConfig(n_waypoints=3, bound=b)) for b in ("min", "grid"))
    P, se = monte_carlo_collision(p, np.asarray(traj), np.asarray(p.times), n_samples=200_000)
    truth = float(np.max(P + 3 * se))
    assert truth < float(new.max_bound) <= 0.05 < float(old.max_bound)
    assert bool(new.feasible) and not bool(old.feasible)


def test_plan_check_refines_the_cheapest_starts_and_bounds_the_rest():
    """``verify_starts``: the two cheapest starts get the full grid bound, the others the
    one-column (box) bound; every start's bound stays at or above the full one, so the
    same trajectory is certified where refined and not where not."""
    from iamp_jax.planner._verify import verify_starts

    p, traj = _six_beside_the_arm(0.09)
    trajs = jnp.stack([traj, traj + 1e-3, traj - 1e-3, traj])
    costs = jnp.array([3.0, 1.0, jnp.nan, 0.5])  # NaN: never refined
    cfg = PlannerConfig(n_waypoints=3, refine_starts=2)
    got = jax.jit(verify_starts, static_argnames="config")(trajs, costs, p, cfg)
    full = [verify(q, p, cfg) for q in trajs]
    cheap = [verify(q, p, dataclasses.replace(cfg, grid_cells=1)) for q in trajs]
    for i in range(4):
        want = full[i] if i in (1, 3) else cheap[i]
        np.testing.assert_allclose(got.bound_checks[i], want.bound_checks, rtol=1e-5, atol=1e-9)
        assert bool(got.feasible[i]) == bool(want.feasible)
        assert np.all(np.asarray(got.bound_checks[i]) >= np.asarray(full[i].bound_checks) - 1e-7)
    assert bool(got.feasible[3]) and not bool(got.feasible[0])  # the same trajectory
    every = dataclasses.replace(cfg, refine_starts=0)
    allfull = verify_starts(trajs, costs, p, every)
    np.testing.assert_allclose(allfull.bound_checks[0], full[0].bound_checks, rtol=1e-5)
    for bad in (-1, True, 1.5):
        with pytest.raises(ValueError, match="refine_starts must be an int >= 0"):
            PlannerConfig(refine_starts=bad)


def test_fast_motion_caught_only_in_continuous_time():
    """Joint 1 swings 1.2 rad per waypoint interval; an obstacle sits where the arm passes
    half-way between two waypoints."""
    robot = iamp.robot.iiwa14()
    base = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    qs = np.stack([base + [a, 0, 0, 0, 0, 0, 0] for a in (-1.2, 0.0, 1.2)])
    mid = base + [-0.6, 0, 0, 0, 0, 0, 0]
    flange = np.asarray(robot.flange(jnp.asarray(mid, jnp.float32)))[:3, 3]
    # both problems have one obstacle sphere and one human sphere (the human case gets a
    # far, zero-radius obstacle; the static case has the weight-0 placeholder person), so
    # each check compiles once
    far = [[10.0, 10.0, 10.0, 0.0]]
    for kind in ("static", "human"):
        if kind == "static":
            kw = dict(obstacle_spheres=[[*flange, 0.04]])
        else:
            kw = dict(
                obstacle_spheres=far, human=static_human(flange[None], 0.01, 0.04, 3), delta=0.95
            )
        p = PlanningProblem.create(robot, qs[0], qs[-1], n_waypoints=3, duration=20.0, **kw)
        p = p.replace(weights=p.weights)
        traj = jnp.asarray(qs, jnp.float32)
        way = verify(traj, p, PlannerConfig(n_waypoints=3, substeps=0))
        cont = verify(traj, p, PlannerConfig(n_waypoints=3, substeps=4))
        assert bool(way.feasible) and not bool(cont.feasible), kind


def _scenario(robot, rng, T, n_actions=2, H=4):
    return random_problem(
        robot, int(rng.integers(1 << 30)), n_waypoints=T, n_actions=n_actions, n_spheres=H
    )


@pytest.mark.parametrize(
    "robot_name", ["iiwa14", pytest.param("fetch_arm", marks=pytest.mark.slow)]
)
def test_monte_carlo_whole_body_continuous(robot_name):
    """Every status-ok plan: P(any robot sphere touches any human sphere) <= 1 - delta (+3
    SE) at every waypoint and at 10 points between each pair, with 20k samples (3 SE at
    1 - delta = 0.1 is 0.006). Both arms plan (at least two of three queries ok, with
    static and self clearance >= 0)."""
    robot = getattr(iamp.robot, robot_name)()
    T = 6
    cfg = PlannerConfig(n_waypoints=T, n_starts=8, n_iters=40)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(3):
        p = _scenario(robot, rng, T)
        res = iamp.plan(p, config=cfg)
        if not res.ok:
            continue
        checked += 1
        times = np.asarray(p.times)
        ts = np.unique(np.concatenate([np.linspace(a, b, 12) for a, b in zip(times, times[1:])]))
        P, se = monte_carlo_collision(p, res.trajectory, ts, n_samples=20_000, seed=checked)
        limit = 1 - float(p.delta)
        assert np.all(P <= limit + 3 * se)
        assert float(res.max_bound) <= limit
        assert float(res.clearance) >= 0 and float(res.self_clearance) >= 0
    assert checked >= 2


def _exhaustive(cp, problem, moving, risk, method):
    """Every pair with the kernels, at every check point."""
    idx = jnp.asarray(np.flatnonzero(moving))
    args = (cp.spheres, cp.human_means, cp.human_covs, cp.human_radii)
    return np.asarray(_exhaustive_jit(idx, problem.human.weights, *args, risk, method))


@functools.partial(jax.jit, static_argnums=(6, 7))
def _exhaustive_jit(idx, w, spheres, means, covs, radii, risk, method):
    def one(spheres, means, covs, radii):
        args = (spheres[idx], w, means, covs, radii)
        if risk == "body":
            return kernels.body_collision_bound(*args, method=method)
        return jnp.max(kernels.collision_bound_matrix(*args, method=method))

    return jax.vmap(one, in_axes=(0, 1, 1, 0))(spheres, means, covs, radii)


@pytest.mark.parametrize("risk", ["body", "pair"])
@pytest.mark.parametrize("substeps", [0, pytest.param(2, marks=pytest.mark.slow)])
def test_verify_never_below_exhaustive_and_equal_when_all_pairs_exact(risk, substeps):
    robot = iamp.robot.iiwa14()
    T = 6
    rng = np.random.default_rng(3)
    moving = _moving(robot)
    for _trial in range(2):
        p = _scenario(robot, rng, T, n_actions=3, H=3)
        traj = jnp.asarray(np.linspace(p.q_start, p.q_goal, T))
        cfg = PlannerConfig(n_waypoints=T, risk=risk, substeps=substeps, verify_pairs=4)
        cp = check_points_jit(traj, p, cfg)
        truth = _exhaustive(cp, p, moving, risk, cfg.bound)
        got = np.asarray(verify(traj, p, cfg).bound_checks)
        assert np.all(got >= truth * (1 - 1e-4) - 1e-12)
        every = dataclasses.replace(cfg, verify_pairs=int(moving.sum()) * 3)
        check = verify(traj, p, every)
        np.testing.assert_allclose(np.asarray(check.bound_checks), truth, rtol=2e-4, atol=1e-12)
        assert float(check.max_bound) == pytest.approx(truth.max(), rel=2e-4)


def test_min_bound_no_looser_than_volume():
    robot = iamp.robot.iiwa14()
    p = _scenario(robot, np.random.default_rng(5), 6)
    traj = jnp.asarray(np.linspace(p.q_start, p.q_goal, 6))
    vol = verify(traj, p, PlannerConfig(n_waypoints=6, bound="volume"))
    mn = verify(traj, p, PlannerConfig(n_waypoints=6, bound="min"))
    assert np.all(np.asarray(mn.bound_checks) <= np.asarray(vol.bound_checks) * (1 + 1e-5))


def test_brake_shares_the_compiled_check_with_verify():
    # brake runs two programs, the braking trajectory and verify as jax.jit(verify)
    # compiles it, so a caller's own check of the same problem shape compiles nothing
    # more (a braking program with the check inside would need a second copy)
    robot = iamp.robot.iiwa14()
    T = 7  # a shape no other test here uses
    cfg = PlannerConfig(n_waypoints=T)
    p = _scenario(robot, np.random.default_rng(5), T)
    p = p.replace(qd_start=jnp.full((robot.dof,), 0.3, jnp.float32))
    b = brake(p, cfg)
    compiled = []

    def listen(event, seconds, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiled.append(seconds)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        ref = verify(b.trajectory, p, cfg)
        jax.block_until_ready(ref)
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert compiled == []
    assert bool(b.safe) == bool(ref.feasible)
    np.testing.assert_array_equal(np.asarray(b.check.bound_checks), np.asarray(ref.bound_checks))


def test_a_joint_near_its_limit_brakes_on_its_own_and_stays_within_it():
    # a4 moving at -0.5 rad/s, 14 mm from its limit (-2.0944 rad), while a1 at 1.4 rad/s
    # sets the common stop time (0.18 s): stopping with a1 would carry a4 23 mm past the
    # limit (the closed loop once planned from there and failed). a4 stops on its own,
    # at 8.7 rad/s^2 (within its 11.36).
    robot = iamp.robot.iiwa14()
    T = 7
    q0 = np.array([0.0, 0.6, 0.0, -2.08, 0.0, 0.8, 0.0])
    qd = np.array([1.4, 0.0, 0.0, -0.5, 0.0, 0.0, 0.0])
    p = PlanningProblem.create(robot, q0, q0, n_waypoints=T, duration=0.6, qd_start=qd)
    b = brake(p, PlannerConfig(n_waypoints=T))
    q = np.asarray(b.trajectory, np.float64)
    lo = np.asarray(robot.q_limits)[3, 0]
    assert np.all(q[:, 3] >= lo - 1e-6) and q[-1, 3] == pytest.approx(lo, abs=1e-4)
    assert bool(b.check.limits_ok)
    t_s = 1.4 / (0.9 * float(robot.a_limits[0]))
    assert float(b.stop_time) == pytest.approx(t_s, rel=1e-5)  # a1 still sets it
    np.testing.assert_allclose(q[-1, 0], q0[0] + 1.4 * t_s / 2, atol=1e-5)


@pytest.mark.slow
def test_braking_within_limits_and_reports_unsafe():
    robot = iamp.robot.iiwa14()
    T = 12
    # the config and problem shapes of the iamp_jax.planner docstring example: one compiled
    # plan for both (through the session's compilation cache)
    cfg = PlannerConfig(n_waypoints=T, n_starts=4, n_iters=20)
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    qd = np.array([1.2, -0.8, 0.5, 0.9, 0.0, 0.0, 1.0])
    p = PlanningProblem.create(robot, q0, q0, n_waypoints=T, duration=1.5, qd_start=qd)
    b = brake(p, cfg)
    q = np.asarray(b.trajectory)
    a_max = np.asarray(robot.a_limits)
    assert bool(b.check.limits_ok) and bool(b.safe)
    np.testing.assert_allclose(q[-1], q[-2], atol=1e-6)  # at rest
    assert float(b.stop_time) == pytest.approx(np.max(np.abs(qd) / (0.9 * a_max)), rel=1e-5)
    # the stop point is where uniform deceleration ends: q0 + qd t_s / 2
    np.testing.assert_allclose(q[-1], q0 + qd * float(b.stop_time) / 2, atol=1e-5)
    # a person right where the arm stops: even braking is not safe, and the result says so
    # (one sphere, the shape of the placeholder person of p: brake compiles once)
    S = np.asarray(robot.spheres(jnp.asarray(q[-1], jnp.float32)))[_moving(robot)]
    unsafe = p.replace(human=static_human(S[-1:, :3], 0.02, 0.06, T))
    res = iamp.plan(unsafe, config=cfg)
    fb = hold_if_infeasible(res, unsafe, 0.5, cfg)
    assert not res.ok and bool(fb.braking) and not bool(fb.safe) and float(fb.delay) == 0.5


@pytest.mark.slow
def test_new_functions_reject_bad_input():
    robot = iamp.robot.iiwa14()
    with pytest.raises(ValueError, match=r"q and dq must have shape \(7,\)"):
        robot.swept_spheres(np.zeros(7), np.zeros(6))
    p = random_problem(robot, 0, n_waypoints=6)  # the shapes of the scenarios above
    traj = np.linspace(p.q_start, p.q_goal, 6)
    with pytest.raises(ValueError, match="within the problem's waypoint times"):
        monte_carlo_collision(p, traj, [-1.0, 0.5])
    with pytest.raises(ValueError, match="no safe start and goal"):
        random_problem(robot, 0, n_waypoints=6, radius=2.0, max_tries=2)


def test_correlated_body_model_sampled_and_bounded():
    """The prediction's own model (joints Gaussian, spheres on their segments): the held
    arm beside a forearm of 5 spheres. Its marginals are the planner's spheres; the union
    over spheres that move together is smaller than with independent spheres, and the
    certified bound stays above both."""
    from iamp_jax.human import KINECT_UPPER_10
    from iamp_jax.planner import joint_gaussians
    from iamp_jax.predict import HumanPrediction

    robot = iamp.robot.iiwa14()
    q = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    S = np.asarray(robot.spheres(jnp.asarray(q, jnp.float32)))[_moving(robot)]
    sk = KINECT_UPPER_10
    ja, jb, _, radius = sk.sphere_weights()
    seg = int(np.argmax(np.bincount(ja * sk.n_joints + jb)))  # the segment with most spheres
    a, b = divmod(seg, sk.n_joints)
    # the whole body far away, that segment alongside the arm's outer half, 8 cm out
    mean = np.full((1, 15, sk.n_joints, 3), 5.0, np.float32)
    side = np.array([0.0, S[:, 3].max() + radius.max() + 0.08, 0.0])
    mean[:, :, a] = S[len(S) // 2, :3] + side
    mean[:, :, b] = S[-1, :3] + side
    var = np.full_like(mean, 0.06**2)
    pred = HumanPrediction(np.ones(1, np.float32), np.ones(1, np.float32), mean, var, dt=1 / 15)
    T = 3
    times = np.linspace(0.0, 0.4, T)
    jg = joint_gaussians(pred, sk, times)
    p = PlanningProblem.create(
        robot, q, q, n_waypoints=T, duration=0.4, human=jg.spheres(), delta=0.9
    )
    traj = jnp.asarray(_held(robot, q, T))
    ts = np.asarray(times)
    P_ind, se_i = monte_carlo_collision(p, np.asarray(traj), ts, n_samples=200_000)
    P_cor, se_c = monte_carlo_collision(p, np.asarray(traj), ts, n_samples=200_000, joints=jg)
    bound = float(verify(traj, p, PlannerConfig(n_waypoints=T)).max_bound)
    assert P_cor.max() > 0.02  # the case is not vacuous (0.042 against 0.070)
    assert np.all(P_cor < 0.8 * P_ind - 3 * (se_i + se_c))
    assert bound >= P_ind.max()
    with pytest.raises(ValueError, match="JointGaussians"):
        monte_carlo_collision(p, np.asarray(traj), ts, joints=joint_gaussians(pred, sk, times[:2]))
