"""The executed track: a C^2 quintic spline through the waypoints, and ``verify`` of it as
executed (dense sampling as the oracle, a spline that overshoots into a box, a spline too
fast between its waypoints)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

import iamp_jax as iamp
from iamp_jax.planner import (
    PlannerConfig,
    PlanningProblem,
    check_points,
    static_human,
)
from iamp_jax.planner import verify as _verify
from iamp_jax.planner._verify import static_distances
from iamp_jax.sim import Track
from iamp_jax.sim._track import quintic_spline

verify = jax.jit(_verify, static_argnames="config")
check_points_jit = jax.jit(check_points, static_argnames="config")

BASE = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
T = 6
CFG = PlannerConfig(n_waypoints=T)


def _grid(times, per=200):
    """(N,) dense times: ``per`` per interval, and the last knot."""
    times = np.asarray(times)
    f = np.arange(per) / per
    inner = (times[:-1, None] + f * np.diff(times)[:, None]).ravel()
    return np.concatenate([inner, times[-1:]])


def _kinks(track, t, eps=1e-6):
    """Jumps of position, velocity and acceleration across t (one-sided samples)."""
    return [
        float(np.max(np.abs(f(t + eps) - f(t - eps))))
        for f in (track, track.velocity, track.acceleration)
    ]


# ---- the spline ------------------------------------------------------------------------


def test_quintic_spline_equals_scipys_and_passes_through_the_waypoints():
    rng = np.random.default_rng(0)
    times = np.concatenate([np.linspace(0, 0.75, 9), np.linspace(0.75, 3.0, 8)[1:]]) + 4.0
    q = np.cumsum(rng.normal(0, 0.1, (16, 7)), 0)
    v0, a0 = rng.normal(size=7), rng.normal(size=7)
    sp = quintic_spline(times, q, v0, a0)
    ref = make_interp_spline(
        times, q, k=5, bc_type=([(1, v0), (2, a0)], [(1, np.zeros(7)), (2, np.zeros(7))])
    )
    t = _grid(times, 50)
    for order in range(3):
        np.testing.assert_allclose(sp(t, order), ref(t, order), atol=1e-9 * 10**order)
    np.testing.assert_allclose(sp(times), q, atol=1e-12)
    np.testing.assert_allclose(sp(times[0], 1), v0, atol=1e-10)
    np.testing.assert_allclose(sp(times[0], 2), a0, atol=1e-9)


def test_track_is_c2_through_knots_and_a_commit_junction_and_rests_at_the_end():
    rng = np.random.default_rng(1)
    tr = Track(BASE, 0.0)
    times = 0.5 + np.linspace(0.0, 2.0, 9)
    q = BASE + np.cumsum(rng.normal(0, 0.05, (9, 7)), 0)
    q[0] = BASE
    tr.commit(times, q)
    np.testing.assert_allclose(tr(times), q, atol=1e-12)
    for t in times[1:-1]:
        dq, dv, da = _kinks(tr, t)
        assert dq < 1e-5 and dv < 1e-4 and da < 1e-3, (t, dq, dv, da)
    # a new plan from the middle of an interval: C^2 at the junction, the rest replaced
    tc = 1.3
    state = tr(tc), tr.velocity(tc), tr.acceleration(tc)
    new_t = tc + np.linspace(0.0, 1.5, 6)
    new_q = tr(tc) + np.cumsum(rng.normal(0, 0.05, (6, 7)), 0)
    new_q[0] = tr(tc)
    tr.commit(new_t, new_q)
    np.testing.assert_allclose(tr(tc), state[0], atol=1e-12)
    np.testing.assert_allclose(tr.velocity(tc), state[1], atol=1e-9)
    np.testing.assert_allclose(tr.acceleration(tc), state[2], atol=1e-7)
    dq, dv, da = _kinks(tr, tc)
    assert dq < 1e-5 and dv < 1e-4 and da < 1e-3
    np.testing.assert_allclose(tr(new_t), new_q, atol=1e-12)
    assert tr.end == new_t[-1]
    # at rest at the last waypoint, and holds there (velocity and acceleration 0)
    after = tr.end + np.array([0.0, 1e-3, 1.0, 10.0])
    np.testing.assert_allclose(tr(after), np.broadcast_to(new_q[-1], (4, 7)), atol=1e-12)
    np.testing.assert_allclose(tr.velocity(tr.end - 1e-9), 0.0, atol=1e-6)
    np.testing.assert_allclose(tr.acceleration(tr.end - 1e-9), 0.0, atol=1e-5)
    assert np.all(tr.velocity(after[1:]) == 0) and np.all(tr.acceleration(after[1:]) == 0)
    # the past before the junction is kept
    assert tr(0.25).shape == (7,) and tr(np.array([0.25, 0.75])).shape == (2, 7)
    np.testing.assert_allclose(tr(0.25), BASE)


def test_a_commit_after_the_end_holds_until_it():
    tr = Track(np.zeros(2), 0.0)
    tr.commit([0.0, 1.0], [[0.0, 0.0], [1.0, 2.0]])
    tr.commit([3.0, 4.0], [[1.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(tr(np.array([1.0, 2.0, 3.0])), [[1.0, 2.0]] * 3, atol=1e-12)
    assert np.all(tr.velocity(2.0) == 0)
    np.testing.assert_allclose(tr(4.0), [0.0, 0.0], atol=1e-12)
    # a commit inside a piece keeps everything before it, and returns the new piece
    before = tr(np.array([2.0, 3.25]))
    piece = tr.commit([3.5, 4.5], [tr(3.5), [0.5, 0.5]])
    np.testing.assert_allclose(tr(np.array([2.0, 3.25])), before, atol=1e-12)
    np.testing.assert_allclose(piece(4.0), tr(4.0), atol=1e-12)
    assert piece.coeffs.shape == (1, 6, 2) and tr.end == 4.5


def test_commit_errors_say_what_to_fix():
    tr = Track(np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        tr.commit([1.0, 1.0], [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="before the track does"):
        tr.commit([0.5, 2.0], [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match=r"q \(T, 2\)"):
        tr.commit([1.0, 2.0], [[0, 0, 0], [1, 1, 1]])
    with pytest.raises(ValueError, match="where the track is"):
        tr.commit([1.0, 2.0], [[0.5, 0], [1, 1]])
    with pytest.raises(ValueError, match="finite"):
        tr.commit([1.0, 2.0], [[0, 0], [np.nan, 1]])
    with pytest.raises(ValueError, match="one configuration"):
        Track(np.zeros((2, 2)))


# ---- verify as executed ----------------------------------------------------------------


def _problem(times, q, boxes, human_at, qd_start=None):
    """One box and one human sphere: every problem below has the same shapes."""
    robot = iamp.robot.iiwa14()
    return PlanningProblem.create(
        robot, q[0], q[-1], times=times, boxes=boxes, qd_start=qd_start,
        human=static_human(np.asarray(human_at, np.float64)[None], 0.01, 0.05, len(times)),
    )  # fmt: skip


def _box_beyond(robot, q_from, q_to, sphere, offset, half=(0.05, 0.005, 0.005)):
    """A thin box whose near face lies ``offset`` m past robot sphere ``sphere`` at q_from,
    in the direction in which the sphere moves towards q_to."""
    a = np.asarray(robot.spheres(jnp.asarray(q_from, jnp.float32)))[sphere]
    b = np.asarray(robot.spheres(jnp.asarray(q_to, jnp.float32)))[sphere]
    u = (b[:3] - a[:3]) / np.linalg.norm(b[:3] - a[:3])
    w = np.cross(u, [0.0, 0.0, 1.0])
    w /= np.linalg.norm(w)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([u, np.cross(w, u), w], 1)
    pose[:3, 3] = a[:3] + u * (a[3] + offset + half[0])
    return pose, np.asarray(half)


def test_executed_check_covers_dense_sampling_of_the_spline():
    """The spheres of every configuration the spline passes through lie inside the check
    point's grown spheres, so no static or human clearance is below the certified one."""
    robot = iamp.robot.iiwa14()
    rng = np.random.default_rng(2)
    spheres = jax.jit(jax.vmap(robot.spheres))
    moving = np.asarray(robot.sphere_moving)
    times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.1, 0.4, T - 1)]))
    n = CFG.substeps
    for trial in range(4):
        q = BASE + np.cumsum(rng.normal(0, 0.15, (T, 7)), 0)
        q[0] = BASE
        qd0 = rng.normal(0, 0.3, 7)
        sp = quintic_spline(times, q, qd0, rng.normal(0, 1.0, 7))
        t = _grid(times)
        S = np.asarray(spheres(jnp.asarray(sp(t), jnp.float32)))  # (N, S, 4)
        mid = S[len(t) // 2, moving]
        box = (np.eye(4), np.array([0.04, 0.04, 0.04]))
        box[0][:3, 3] = mid[0, :3] + [0.0, 0.0, 0.12]
        human_at = mid[-1, :3] + [0.1, 0.0, 0.0]
        p = _problem(times, q, [box], human_at, qd_start=qd0)
        motion = sp.motion()
        cp = check_points_jit(jnp.asarray(q, jnp.float32), p, CFG, motion)
        chk = verify(jnp.asarray(q, jnp.float32), p, CFG, executed=motion)
        # the check point whose sub-interval holds each dense sample
        i = np.clip(np.searchsorted(times, t, "right") - 1, 0, T - 2)
        sub = np.clip(np.floor((t - times[i]) / np.diff(times)[i] * n), 0, n - 1)
        C = np.asarray(cp.spheres)[(i * n + sub).astype(int)]  # (N, S, 4)
        gap = np.linalg.norm(S[..., :3] - C[..., :3], axis=-1) + S[..., 3] - C[..., 3]
        assert np.all(gap <= 1e-5), (trial, gap.max())
        dense = np.asarray(static_distances(p, jnp.asarray(S[:, moving])))
        assert dense.min() >= float(chk.clearance) - 1e-5
        d_h = np.linalg.norm(S[:, moving, :3] - human_at, axis=-1) - S[:, moving, 3] - 0.05
        cert = np.linalg.norm(np.asarray(cp.spheres)[:, moving, :3] - human_at, axis=-1)
        cert = cert - np.asarray(cp.spheres)[:, moving, 3] - np.asarray(cp.human_radii)[:, :1]
        assert d_h.min() >= cert.min() - 1e-5
        # and the certificate is tight: within a few mm of the dense truth
        assert dense.min() - float(chk.clearance) < 0.02


def test_a_spline_that_overshoots_into_a_box_is_refused_where_the_waypoints_pass():
    """The base joint moves 0.1 rad per 0.25 s and stops; the quintic overshoots the stop
    by about 0.01 rad, and a box waits half the overshoot's travel past the tip."""
    robot = iamp.robot.iiwa14()
    times = 0.25 * np.arange(T)
    q = BASE + 0.1 * np.array([0, 1, 2, 3, 3, 3.0])[:, None] * np.eye(7)[0]
    sp = quintic_spline(times, q, np.zeros(7), np.zeros(7))
    t = _grid(times)
    over = sp(t)[:, 0]
    peak = sp(t[np.argmax(over)])
    assert over.max() - q[-1, 0] > 0.005  # it overshoots
    S = np.asarray(jax.vmap(robot.spheres)(jnp.asarray(sp(t), jnp.float32)))
    s = 25  # the sphere that travels farthest past the stop
    travel = np.linalg.norm(
        np.asarray(robot.spheres(jnp.asarray(peak, jnp.float32)))[s, :3]
        - np.asarray(robot.spheres(jnp.asarray(q[-1], jnp.float32)))[s, :3]
    )
    box = _box_beyond(robot, q[-1], peak, s, 0.5 * travel)
    p = _problem(times, q, [box], [2.0, 2.0, 2.0])
    lin = verify(jnp.asarray(q, jnp.float32), p, CFG)
    ex = verify(jnp.asarray(q, jnp.float32), p, CFG, executed=sp.motion())
    assert bool(lin.feasible) and float(lin.clearance) > 0.3 * travel
    assert bool(ex.limits_ok) and not bool(ex.feasible) and float(ex.clearance) < 0
    # the executed motion does touch the box (dense sampling), the linear one does not
    moving = np.asarray(robot.sphere_moving)
    assert np.asarray(static_distances(p, jnp.asarray(S[:, moving]))).min() < 0
    lerp = np.stack([np.interp(t, times, q[:, j]) for j in range(7)], 1)
    L = np.asarray(jax.vmap(robot.spheres)(jnp.asarray(lerp, jnp.float32)))[:, moving]
    assert np.asarray(static_distances(p, jnp.asarray(L))).min() > 0


def test_a_spline_too_fast_between_its_waypoints_is_refused():
    """Joint 0 swings 0.7 v_max x 1 s back and forth: the waypoints' finite differences stay
    within the limits, the spline through them peaks at 1.17 v_max."""
    robot = iamp.robot.iiwa14()
    vmax, amax = float(robot.v_limits[0]), float(robot.a_limits[0])
    times = np.arange(T, dtype=np.float64)
    q = BASE + 0.7 * vmax * np.array([0, 1, 0, 1, 0, 1.0])[:, None] * np.eye(7)[0]
    sp = quintic_spline(times, q, np.zeros(7), np.zeros(7))
    t = _grid(times)
    assert np.abs(sp(t, 1)[:, 0]).max() > 1.1 * vmax
    assert np.abs(sp(t, 2)[:, 0]).max() < 0.8 * amax  # the velocity alone breaks a limit
    box = (np.eye(4), np.full(3, 0.01))
    box[0][:3, 3] = [3.0, 3.0, 3.0]
    p = _problem(times, q, [box], [2.0, 2.0, 2.0])
    lin = verify(jnp.asarray(q, jnp.float32), p, CFG)
    ex = verify(jnp.asarray(q, jnp.float32), p, CFG, executed=sp.motion())
    assert bool(lin.limits_ok) and bool(lin.feasible)
    assert not bool(ex.limits_ok) and not bool(ex.feasible)
    # run 1.25x slower, the same path passes
    slow = quintic_spline(1.25 * times, q, np.zeros(7), np.zeros(7))
    p_slow = p.replace(times=jnp.asarray(1.25 * times, jnp.float32))
    assert bool(verify(jnp.asarray(q, jnp.float32), p_slow, CFG, executed=slow.motion()).limits_ok)
