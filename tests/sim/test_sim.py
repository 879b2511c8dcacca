"""Closed loop: the simulated person, the workspace, the replanning loop, the scenarios."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from iamp_jax import metrics, sim, task
from iamp_jax.human import KINECT_UPPER_10, synthetic

TASK = synthetic.TableTaskConfig()


# ---- the reactive person -------------------------------------------------------------


def _person(behaviour="normal", order=None, seed=3):
    subject = synthetic.draw_subject(TASK, seed=12_345)
    order = task.TaskOrder.parse(order or "(0,1)->(2,3)", actions=TASK.ids)
    return sim.SimulatedPerson(TASK, subject, order, behaviour=behaviour, seed=seed)


def test_person_waits_for_the_delivery_and_follows_the_order():
    p = _person(order="0->1->2->3")
    p.advance(6.0, delivered=set())
    assert p.done_actions == [] and p.waiting_s > 5.5  # nothing delivered: waits at rest
    p.advance(30.0, delivered={1, 2, 3})  # 0 is missing and must come first
    assert p.done_actions == []
    p.advance(60.0, delivered={0, 1, 2, 3})
    assert p.done_actions == [0, 1, 2, 3]
    assert p.completion_time() is not None
    np.testing.assert_array_equal(p.progress(p.completion_time() + 0.1), [1, 1, 1, 1])
    # the hand path really went to each object (the skeleton's hand joint follows it
    # through the arm's inverse kinematics)
    for i in range(4):
        path = np.asarray(p._hands["left" if p.targets[i][1] < 0 else "right"])
        assert np.linalg.norm(path - (p.targets[i] + [0, 0, 0.03]), axis=1).min() < 0.01


def test_person_carries_the_object_and_it_leaves_the_table():
    p = _person(order="0->1->2->3")
    p.advance(20.0, delivered={0})
    grasp = [k for k, kind, obj in p._events if kind == "grasp" and obj == 0][0] / p.fps
    assert 0 not in p.held_objects(grasp - 0.1)
    assert 0 in p.held_objects(grasp + 0.1)
    assert 0 in p.taken(19.9)
    # the take carries the object sideways to the bin on its side and lets go over it
    drop = [k for k, kind, obj in p._events if kind == "drop" and obj == 0][0] / p.fps
    assert grasp < drop and 0 in p.held_objects(drop - 0.1) and 0 not in p.held_objects(drop)
    assert 0 in p.taken(drop) and 0 not in p.taken(drop - 0.1)
    # the take ends at rest, at its "done" frame: what the rest test looks back to
    done = [k for k, kind, obj in p._events if kind == "done" and obj == 0][0]
    assert p.last_done_frame(done - 1) == -1 and p.last_done_frame(done) == done
    assert p.last_done_frame(p.n_frames - 2) == done
    assert p.progress((done - 1) / p.fps)[0] == 0 and p.progress(done / p.fps)[0] == 1
    at_bin = p.held_objects(drop - 0.1)[0]
    bin_at = p.bin_position(0)
    assert np.linalg.norm(at_bin[:2] - bin_at[:2]) < 0.05
    target_y = p.targets[0][1]
    assert np.sign(bin_at[1]) == np.sign(target_y) and abs(bin_at[1]) > abs(target_y) + 0.15


def test_blocking_person_reaches_while_the_robot_delivers():
    p = _person("blocking", order="0->1->2->3")
    p.advance(5.0, delivered={0}, robot_delivering=False)
    assert p.done_actions == []  # object 0 is ready, but they hold off
    p.advance(5.5, delivered={0}, robot_delivering=True)
    assert p.done_actions == [0]  # and reach at once when the robot delivers another one


def test_blocking_person_reaches_into_the_robots_path():
    """Paper VII.B: the person reaches for a delivered can "blocking the robot's initially
    planned trajectory": once the robot's flange is near its destination, for the can
    nearest it, with the hand passing above that destination at mid-reach."""
    p = _person("blocking", order="(0,1)->(2,3)")
    goal = p.targets[2]  # the robot delivers object 2; objects 0 and 1 are there
    kw = dict(delivered={0, 1}, robot_delivering=True, robot_goal=goal)
    p.advance(5.0, robot_at=goal + [0.0, 0.5, 0.3], **kw)
    assert p.done_actions == []  # the robot is still 50 cm away: they hold off
    p.advance(5.5, robot_at=goal + [0.0, 0.1, 0.3], **kw)
    assert p.done_actions == [1]  # object 1 lies 12 cm from the destination, 0 lies 24 cm
    via = goal + [0.0, 0.0, p.block_height]
    hands = np.concatenate([np.asarray(p._hands["right"]), np.asarray(p._hands["left"])])
    assert np.linalg.norm(hands - via, axis=1).min() < 0.01
    # and the hand still ends at the object it takes
    assert np.linalg.norm(hands - (p.targets[1] + [0, 0, 0.03]), axis=1).min() < 0.01
    # a normal reach keeps the demonstrations' low path
    q = _person("normal", order="(0,1)->(2,3)")
    q.advance(30.0, **kw, robot_at=goal + [0.0, 0.1, 0.3])
    low = np.concatenate([np.asarray(q._hands["right"]), np.asarray(q._hands["left"])])
    assert low[:, 2].max() < 0.15 < hands[:, 2].max()


def test_bad_blocking_settings_and_arms_are_refused():
    with pytest.raises(ValueError, match="block_within must be > 0"):
        sim.SimulatedPerson(TASK, synthetic.draw_subject(TASK), TASK.task_order, block_within=0)
    with pytest.raises(ValueError, match="room_within must be > 0"):
        sim.SimulatedPerson(TASK, synthetic.draw_subject(TASK), TASK.task_order, room_within=-1)
    with pytest.raises(ValueError, match="room_back must be >= 0"):
        sim.SimulatedPerson(TASK, synthetic.draw_subject(TASK), TASK.task_order, room_back=-0.1)
    with pytest.raises(ValueError, match="arm must be 'pred', 'nopred' or 'blind'"):
        sim.arm_loop(sim.LoopConfig(), "none")
    loop = sim.arm_loop(sim.LoopConfig(), "blind")
    assert not loop.avoid and not loop.prediction
    assert sim.ReproduceConfig(blind=False).arms == ("pred", "nopred")


def test_waving_person_moves_the_hands_while_waiting():
    wave, calm = _person("waving"), _person("normal")
    for p in (wave, calm):
        p.advance(4.0, delivered=set())
    j = synthetic.KINECT_UPPER_10.joints.index("hand_right")
    spread = [np.ptp([p.frame_pose(k)[j, 1] for k in range(20, 55)]) for p in (wave, calm)]
    assert spread[0] > 0.2 and spread[1] < 0.03


def test_waving_person_makes_room_while_the_gripper_is_over_the_targets():
    p = _person("waving")
    over = p.targets[0] + [0.05, 0.05, 0.3]  # 7 cm from a target
    away = np.array([0.15, 0.0, 0.35])  # the robot's home, 40 cm from the nearest one
    p.advance(4.0, delivered=set(), robot_at=away)
    p.advance(8.0, delivered=set(), robot_at=over)
    p.advance(12.0, delivered=set(), robot_at=away)
    j = synthetic.KINECT_UPPER_10.joints.index("hand_right")
    y = np.array([p.frame_pose(k)[j, 1] for k in range(p.n_frames)])
    fps = p.fps

    def spread(t0, t1):
        return np.ptp(y[int(t0 * fps) : int(t1 * fps)])

    # waves while the robot is away, rests (after settling) while it is over the
    # targets, and waves again once it has left
    assert spread(1.5, 4.0) > 0.2 and spread(5.0, 8.0) < 0.03 and spread(9.5, 12.0) > 0.2
    hand = np.asarray(p._hands["right"][int(7.5 * fps)])  # the hand point the body follows
    # at rest, made room: settled room_back towards the person
    assert np.linalg.norm(hand - p.rest["right"] - [p.room_back, 0.0, 0.0]) < 0.03
    assert p.done_actions == []  # making room is still waiting


def test_person_moves_continuously_while_waiting_and_into_a_take():
    """Waiting is one motion however many decision chunks it spans (a 0.3 Hz sway, as in
    the demonstrations' idles), and a take starts where the hands are: before, every
    chunk drew a new sway phase (jumps of 3-6 mm every 0.2 s) and a waving person's
    hands jumped 25 cm back to rest in the take's first frame."""
    hands = [synthetic.KINECT_UPPER_10.joints.index(n) for n in ("hand_right", "hand_left")]

    def steps(p):  # (n - 1,) largest frame-to-frame hand step, m; labels of the frames
        x = np.array([p.frame_pose(k)[hands] for k in range(p.n_frames)])
        lab = np.array([p.label(k) for k in range(p.n_frames)])
        return np.linalg.norm(np.diff(x, axis=0), axis=-1).max(1), lab

    with pytest.raises(ValueError, match="3 finite angles"):
        synthetic.sway(np.arange(4), [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="3 finite angles"):
        synthetic.sway(np.arange(4), [0.0, 1.0])
    calm = _person("normal")
    calm.advance(5.0, delivered=set())
    d, lab = steps(calm)
    assert (lab == -1).all() and d.max() < 0.002
    for behaviour in ("normal", "waving"):
        p = _person(behaviour)
        p.advance(4.0, delivered=set())  # the waving person never makes room here
        p.advance(12.0, delivered={0, 1})
        d, lab = steps(p)
        assert p.done_actions[:1] in ([0], [1])
        start = int(np.argmax(lab >= 0))  # the take's first frame
        assert d[start - 1] < 0.05 and d.max() < 0.06  # a reach peaks near 0.7 m/s


def test_person_and_sensor_errors():
    with pytest.raises(ValueError, match="behaviour must be one of"):
        _person("dancing")
    with pytest.raises(ValueError, match="has"):
        sim.SimulatedPerson(
            TASK, synthetic.draw_subject(TASK), task.TaskOrder.parse("0->1"), behaviour="normal"
        )
    p = _person()
    with pytest.raises(ValueError, match="call advance"):
        p.pose(3.0)
    s = sim.KinectSensor(TASK, synthetic.draw_subject(TASK, seed=1), seed=0)
    p.advance(30.0, delivered=set())
    frames = [s.sense(p.frame_pose(k)) for k in range(p.n_frames - 1)]
    valid = np.array([v.all() for _, v in frames])
    assert 0.0 <= 1 - valid.mean() < 0.3  # dropouts come and go


# ---- workspace, track, scenarios -----------------------------------------------------


def test_workspace_poses_reach_their_targets():
    ws = sim.workspace(TASK, "iiwa14")
    flange = np.stack([np.asarray(ws.robot.flange(q))[:3, 3] for q in ws.q_place])
    np.testing.assert_allclose(flange, ws.targets + [0, 0, ws.place_height], atol=2e-3)
    # picks and places at the table: the tool points down (within the tilt that keeps the
    # wrist out of the shoulder's reach), so the tool capsule hangs 11.5 cm below the
    # flange, with every robot sphere above the table
    moving = np.asarray(ws.robot.sphere_moving)
    for q in np.concatenate([ws.q_pick, ws.q_place]):
        F = np.asarray(ws.robot.flange(q))
        assert F[2, 2] < -np.cos(np.deg2rad(31))
        S = np.asarray(ws.robot.spheres(q))[moving]
        assert np.min(S[:, 2] - S[:, 3]) > 0.005
    # the shortest place-to-next-pickup move, as the loop times it: elbow-up poses, not
    # flipped branches of the arm
    from iamp_jax.sim._timing import nominal_duration

    hops = [nominal_duration(ws, a, b, 1.0) for a in ws.q_place for b in ws.q_pick]
    assert max(hops) < 5.0
    with pytest.raises(ValueError, match="robot must be one of"):
        sim.workspace(TASK, "ur5")


def test_track_commits_and_interpolates():
    tr = sim.Track(np.zeros(2))
    tr.commit([1.0, 2.0], [[0.0, 0.0], [1.0, 2.0]])  # from rest to rest: the min-jerk move
    np.testing.assert_allclose(tr(1.5), [0.5, 1.0])
    np.testing.assert_allclose(tr.velocity(1.5), [1.875, 3.75])
    np.testing.assert_allclose(tr(0.5), [0.0, 0.0])  # held before the first commit
    tr.commit([1.5, 3.0], [[0.5, 1.0], [0.5, 1.0]])  # replaces from 1.5 on, moving on
    np.testing.assert_allclose(tr.velocity(1.5), [1.875, 3.75])  # C^2 at the junction
    assert tr(2.0)[0] > 0.5  # it carries on, then comes back to rest at 3.0
    np.testing.assert_allclose(tr(3.0), [0.5, 1.0])
    assert tr.end == 3.0


def test_scenarios_are_the_papers_rows():
    assert [s.order for s in sim.TABLE1] == [
        "(0,1)->(2,3)", "(1,5)->(2,6)", "(0,4)->(1,5)->(2,6)->(3,7)", "0->1->2->3", "random",
        "(0,2)->(1,3)", "0->(1,2)->3", "0->(1,2)->3", "0->(1,2)->3",
    ]  # fmt: skip
    assert [s.delta for s in sim.TABLE1][-3:] == [0.90, 0.95, 0.99]
    assert {s.robot for s in sim.TABLE2} == {"fetch"}
    assert sim.scenario("2x4").paper["smooth_nopred"] == 4.82
    with pytest.raises(ValueError, match="unknown scenario"):
        sim.scenario("3x3")


# ---- the closed loop -----------------------------------------------------------------


@pytest.fixture(scope="module")
def trained():
    cfg = sim.ReproduceConfig.quick(train_subjects=2, train_demos=2)
    sc = sim.scenario("delta 0.99")
    pred, db = sim.train_predictor(sc, cfg)
    table, model, next_proba = sim.train_policy(sc, db, cfg)
    ws = sim.workspace(sc.task, "iiwa14")
    return dict(pred=pred, table=table, ws=ws, sc=sc, scene=sim.build_scene(ws))


def _episode(trained, seed, prediction=True, max_time=30.0, **loop):
    sc, ws = trained["sc"], trained["ws"]
    cfg = sim.LoopConfig(delta=sc.delta, prediction=prediction, max_time_s=max_time, **loop)
    subject = synthetic.draw_subject(ws.task, seed=10_000 + seed)
    order = sc.task_order
    choose = sim.policy_chooser(trained["table"])
    return sim.run_episode(
        ws, trained["pred"], order, subject=subject, scene=trained["scene"], choose=choose,
        config=cfg, seed=seed,
    )  # fmt: skip


_TIMING = {"predict_ms_p50", "predict_ms_p99", "plan_ms_p50", "plan_ms_p99", "realtime_factor"}


@pytest.mark.slow
def test_closed_loop_no_contact_no_compile_and_deterministic(trained):
    ep = _episode(trained, seed=0)
    m = ep.metrics
    assert m.contacts == 0 and m.contact_s == 0.0  # MuJoCo ground truth, delta 0.99
    assert m.compiles == 0  # everything compiled before the first step
    # at delta 0.99, with deliveries that cross the person's carries, about half of the
    # plans are ok (0.49 measured); the rest brake
    assert m.plan_steps > 10 and m.ok_fraction > 0.4
    assert np.isfinite(m.smoothness) and m.min_distance_m > 0
    assert np.isfinite(m.mhd_cm) and m.mhd_cm < m.mhd_hold_cm
    assert m.fetch_order[:1] == (0,)  # the order starts with 0: the policy fetches it first
    again = _episode(trained, seed=0)
    figures = again.metrics.to_json()
    for k, v in m.to_json().items():
        if k not in _TIMING:
            assert figures[k] == v or (np.isnan(v) and np.isnan(figures[k])), k
    np.testing.assert_array_equal(ep.q, again.q)
    # the default clear_m: an object is there for the person only once the gripper has
    # withdrawn from it, after it let go
    assert ep.deliveries
    assert all(
        (np.inf if d.delivered_s is None else d.delivered_s) > d.released_s for d in ep.deliveries
    )


def test_closed_loop_without_prediction_uses_the_current_pose(trained):
    # 0.8 s dwells: a dwell that ends within the step after the arrival (the default
    # 0.3 s always does) hands over at once, so only a longer one is re-checked
    grasp_s = 0.8
    ep = _episode(trained, seed=1, prediction=False, max_time=20.0, clear_m=0.15,
                  detour_ratio=3.0, grasp_s=grasp_s)  # fmt: skip
    assert ep.metrics.compiles == 0
    assert ep.metrics.plan_steps > 5
    assert ep.human is not None and ep.human.shape == (len(ep.times), 10, 3)
    planned = [s.plan for s in ep.steps if s.plan is not None]
    assert planned and all(p.duration > 0 for p in planned)
    # an escape (the least risky plan) happens only where braking was needed
    assert all(p.braking for p in planned if p.escape)
    assert sum(p.escape for p in planned) == ep.metrics.escapes
    # a yield (braking instead of a detour) happens only for an ok plan that detours,
    # from a moving start; every ok plan is measured against the straight line
    ratio = 3.0  # the detour rules as an option (off by default)
    assert sim.LoopConfig().detour_ratio == 0
    assert all(p.detour is not None for p in planned if p.status == 0)
    assert all(p.status == 0 and p.detour > ratio for p in planned if p.yielded)
    assert sum(p.yielded for p in planned) == ep.metrics.yields
    # the MHD at every second sensed frame: the replanning steps' scores on the frames
    # both saw (one hand record serves both), and more windows than the steps
    m = ep.metrics
    frames = {h.k: h for h in ep.hand_frames}
    both = [s.hand_score for s in ep.steps if s.hand_score and s.hand.k in frames]
    assert both and all(h == frames[h.k] for h in both)
    assert m.mhd_frames_windows == len(frames) > 2 * m.mhd_windows > 0
    assert m.mhd_frames_cm == pytest.approx(100 * np.mean([h.mhd for h in frames.values()]))
    # the predicted hand's size beside its error at the horizon, on the same frames
    sd_end = np.array([h.sd_end for h in frames.values()])
    err_end = np.array([h.err_end for h in frames.values()])
    assert np.all(sd_end > 0) and np.all(err_end >= 0)
    assert m.hand_sd_end_cm == pytest.approx(100 * np.sqrt(np.mean(sd_end**2)))
    assert m.hand_err_end_cm == pytest.approx(100 * np.sqrt(np.mean(err_end**2)))
    # start_after_dwell: the move after a release starts when the release dwell ends,
    # between replanning ticks, not at the next tick after it; but no sooner than the
    # first tick after the arrival (the step that sees the arrival plans from its end)
    # (or at once, where holding the release broke the bound: the dwell was cut)
    step_s = sim.LoopConfig().step_s
    starts = np.array([p.start for p in planned])
    released = [d.released_s for d in ep.deliveries]
    assert released
    cuts = [s.t + 0.5 for s in ep.steps if s.dwell and not s.dwell.ok]
    for r in released:
        tick = step_s * np.ceil(r / step_s - 1e-6)  # the first tick at or after the arrival
        left = np.min(np.abs(starts - max(r + grasp_s, tick)))
        assert left < 0.011 or any(r < c < r + grasp_s for c in cuts), (r, starts, cuts)
    # the re-checks where the loop does not plan: a move's last second (its committed
    # track checked against the new prediction; replanned where it fails) and the dwells
    rechecked = [s for s in ep.steps if s.recheck]
    assert rechecked and any(s.dwell for s in ep.steps)
    for s in rechecked:
        assert s.hand is not None and s.what in ("pick", "place", "home")
        assert (s.status is None) == s.recheck.ok, s  # a failed one replans
    for s in ep.steps:
        if s.dwell and not s.dwell.ok:  # a cut dwell: the next move plans now
            assert s.status is not None and s.plan.start == pytest.approx(s.t + 0.5), s
    assert ep.metrics.rechecks_failed == sum(not s.recheck.ok for s in rechecked)
    assert ep.metrics.dwells_cut == len(cuts)
    # the person takes an object only once the gripper has let go and moved clear_m away
    taken = [d for d in ep.deliveries if d.grasped_s is not None]
    assert taken, ep.deliveries
    robot = trained["ws"].robot

    def flange(t):
        q = [np.interp(t, ep.times, ep.q[:, j]) for j in range(ep.q.shape[1])]
        return np.asarray(robot.flange(jnp.asarray(q, jnp.float32)))[:3, 3]

    for d in taken:
        assert d.released_s < d.delivered_s < d.grasped_s
        moved = np.linalg.norm(flange(d.delivered_s) - flange(d.released_s))
        assert 0.14 <= moved <= 0.2, moved


def test_closed_loop_that_ignores_the_person_is_the_straight_line_baseline(trained):
    """``avoid=False``: every plan sees no one (bound 0, status ok), with the same compiled
    programs, while MuJoCo still measures contacts and distance to the real person."""
    ep = _episode(trained, seed=1, prediction=False, avoid=False, max_time=12.0)
    m = ep.metrics
    planned = [s for s in ep.steps if s.status is not None]
    assert m.compiles == 0 and len(planned) > 5
    assert all(s.status == 0 and s.bound == 0.0 for s in planned)
    assert m.ok_fraction == 1.0 and m.escapes == 0 and m.yields == 0
    assert np.isfinite(m.min_distance_m) and np.isfinite(m.smoothness)
    # the acceleration figures come from the executed motion, through eq. 12's code
    acc = metrics.acceleration_profile(ep.q, ep.times)
    assert m.smoothness == acc.mean() and m.accel_integral == acc.integral() > 0
    assert 0 < m.top1_share <= 1 and m.top1_share == acc.top_share(sim.TOP_FRACTION)
    if ep.deliveries:
        np.testing.assert_allclose(m.accel_integral / m.accel_per_delivery, len(ep.deliveries))
    else:
        assert np.isnan(m.accel_per_delivery)


def test_the_last_delivery_counts_once_the_arm_rests_at_home():
    """On 2x2 the home pose holds the flange 12.7 cm from where objects 5 and 6 are
    released, within ``clear_m``: with one of them fetched last, the gripper never
    withdrew far enough, and the person waited for it until the episode timed out."""
    sc = sim.scenario("2x2")
    pred, _ = sim.train_predictor(sc, sim.ReproduceConfig.quick(train_subjects=2, train_demos=1))
    ws = sim.workspace(sc.task, "iiwa14")
    order = [1, 5, 2, 6]  # 6 last
    cfg = sim.LoopConfig(delta=sc.delta, prediction=False, avoid=False, max_time_s=60.0)
    ep = sim.run_episode(
        ws, pred, sc.task_order, subject=synthetic.draw_subject(ws.task, seed=10_002),
        choose=lambda p, options: next(a for a in order if a in options), config=cfg, seed=2,
    )  # fmt: skip
    assert [f.action for f in ep.fetches] == order
    assert all(d.delivered_s is not None and d.grasped_s is not None for d in ep.deliveries)
    assert ep.metrics.finished and ep.metrics.completion_s < 60.0


def test_closed_loop_with_position_control(trained):
    """MuJoCo's actuators execute the track: the executed motion is MuJoCo's, within
    0.15 rad of the committed track, and nothing compiles in the loop."""
    sc, ws = trained["sc"], trained["ws"]
    scene = sim.build_scene(ws, mode="position")
    cfg = sim.LoopConfig(delta=sc.delta, prediction=False, max_time_s=8.0)
    subject = synthetic.draw_subject(ws.task, seed=10_002)
    ep = sim.run_episode(
        ws, trained["pred"], sc.task_order, subject=subject, scene=scene, config=cfg, seed=2
    )
    m = ep.metrics
    assert m.compiles == 0 and m.contacts == 0 and m.plan_steps > 3
    # the actuators lag behind the 1.2-2.8 s moves between pickups and targets (0.10 rad
    # measured on this episode)
    assert 1e-4 < m.tracking_error_rad < 0.15
    assert np.isfinite(m.smoothness)
    with pytest.raises(ValueError, match="execution must be"):
        sim.ReproduceConfig(execution="torque")


def test_run_episode_refuses_a_predictor_of_another_arrangement(trained):
    ws8 = sim.workspace(synthetic.TableTaskConfig(arrangement="2x4"), "iiwa14")
    with pytest.raises(ValueError, match="knows 4 actions but the 2x4 workspace has 8"):
        sim.run_episode(ws8, trained["pred"], ws8.task.task_order, subject=synthetic.draw_subject())


def test_loop_config_errors():
    with pytest.raises(ValueError, match="delta"):
        sim.LoopConfig(delta=1.5)
    with pytest.raises(ValueError, match="objects"):
        sim.LoopConfig(objects="somewhere")
    with pytest.raises(ValueError, match="clear_m"):
        sim.LoopConfig(clear_m=-0.1)
    with pytest.raises(ValueError, match="physics_dt"):
        sim.LoopConfig(physics_dt=1.0)
    with pytest.raises(ValueError, match="rest_m and rest_s"):
        sim.LoopConfig(rest_s=0.0)
    with pytest.raises(ValueError, match="detour_ratio must be 0"):
        sim.LoopConfig(detour_ratio=0.5)
    with pytest.raises(ValueError, match="slow_down must be"):
        sim.LoopConfig(slow_down=0.5)


def test_acceleration_integral_and_retiming():
    """The loop's detour measure is ``metrics.acceleration_integral`` with the junction to
    the motion before; a diverged plan (NaN) measures NaN instead of stopping the loop."""
    from iamp_jax.sim._timing import accel_integral, retimed

    rng = np.random.default_rng(0)
    dt, q = 0.05, np.cumsum(rng.normal(size=(20, 3)), 0) * 0.01
    qd0 = (q[1] - q[0]) / dt  # arriving at the first segment's velocity: no junction term
    times = 2.0 + dt * np.arange(20)
    eq12 = float(metrics.smoothness(q, dt))  # the mean over the 18 interior points
    np.testing.assert_allclose(accel_integral(q, times, qd0), eq12 * 18 * dt, rtol=1e-5)
    kink = accel_integral(q, times, np.zeros(3))  # arriving at rest adds the junction
    assert kink > accel_integral(q, times, qd0)
    # a non-uniform grid: the differences are exact for a parabola (qdd = 2), so with
    # no junction term the integral is 4 times the interior points' share of [0, 1]
    t = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 30)]))
    par = (t**2)[:, None]
    J = accel_integral(par, t, par[1] / t[1])
    np.testing.assert_allclose(J, 4 * np.sum(0.5 * (t[2:] - t[:-2])), rtol=1e-6)
    assert J == metrics.acceleration_integral(par, t, par[1] / t[1])
    assert np.isnan(accel_integral(np.full_like(q, np.nan), times, qd0))
    with pytest.raises(ValueError, match="strictly increasing"):  # a bug, not a plan: loud
        accel_integral(q, times[::-1], qd0)
    # run twice as slow, the path is the same at twice the elapsed time
    slow = retimed(times, q, 2.0)
    np.testing.assert_allclose(slow(2.0 + 2 * (times - 2.0)), q, atol=1e-12)
    np.testing.assert_allclose(slow(np.array([100.0])), q[-1:])  # holds past the end


def test_format_table_prints_ours_beside_the_paper():
    sc = sim.scenario("1x4")
    metric = dict(mean=1.0, std=0.0)
    summary = {k: metric for k in sim.EpisodeMetrics.scalars()}
    row = dict(
        name=sc.name, group=sc.group, order=sc.order, delta=sc.delta, paper=sc.paper,
        pred=summary, nopred=dataclasses.replace(sc).paper and summary,
    )  # fmt: skip
    text = sim.format_table([row])
    assert "1x4" in text and "2.96 / 1.08" in text and "52.0" in text
    assert "frames" in text.splitlines()[0]
    assert max(len(line) for line in text.splitlines()) <= 160
    # a row without the paired figures (written before them): dashes, the paper's ratio
    paired = text.splitlines()[-1]
    assert paired.startswith("1x4") and paired.count(" - ") >= 3 and "2.74" in paired
    summary["mhd_frames_cm"] = dict(mean=4.25, std=0.0)
    assert "4.2" in sim.format_table([row])
    del summary["mhd_frames_cm"]  # rows written before the frame scoring: a dash
    assert " - " in sim.format_table([row]).splitlines()[2]


def test_task_aware_availability_and_rest():
    """An action can be under way from its delivery until the person has taken it; the
    person is at rest when every joint stays near its mean, whatever the sensor's jitter,
    and not while they reach or wave (even at the turn of a wave)."""
    from iamp_jax.sim._obstacle import at_rest, available_actions

    ids = (0, 1, 2, 3)
    assert available_actions(ids, set(), [0, 0, 0, 0]).tolist() == [False] * 4
    assert available_actions(ids, {0, 2}, [0, 0, 0, 0]).tolist() == [True, False, True, False]
    assert available_actions(ids, {0, 2}, [1, 0, 0, 0]).tolist() == [False, False, True, False]
    # the task order: 2x2's (1,5)->(2,6) and 2x4's (0,4)->(1,5)->(2,6)->(3,7); an object
    # delivered early cannot be taken before its group's turn
    sc = sim.scenario("2x2")
    ids, order = sc.task.ids, sc.task_order  # (1, 2, 5, 6)
    avail = lambda d, p: available_actions(ids, d, p, order).tolist()  # noqa: E731
    assert avail({1, 2}, [0, 0, 0, 0]) == [True, False, False, False]
    assert available_actions(ids, {1, 2}, [0, 0, 0, 0]).tolist() == [True, True, False, False]
    assert avail({1, 2}, [1, 0, 0, 0]) == [False, False, False, False]  # 5 before 2
    assert avail({1, 2, 5}, [1, 0, 1, 0]) == [False, True, False, False]
    assert avail({1, 2, 5, 6}, [1, 0, 1, 0]) == [False, True, False, True]
    sc = sim.scenario("2x4")
    ids, order = sc.task.ids, sc.task_order
    every = set(ids)
    assert avail(every, [0] * 8) == [a in (0, 4) for a in ids]
    assert avail(every, [1, 0, 0, 0, 1, 0, 0, 0]) == [a in (1, 5) for a in ids]
    assert avail({0, 1, 4, 2, 3}, [1, 1, 0, 0, 1, 1, 0, 0]) == [a == 2 for a in ids]
    assert avail(every, [1] * 8) == [False] * 8
    cfg = sim.LoopConfig()
    n = int(round(cfg.rest_s * 15))  # the window at the sensor's 15 Hz
    for seed in range(20):
        still = np.random.default_rng(seed).normal(0, 0.011, (n, 10, 3))  # 11 mm jitter
        assert at_rest(still, cfg.rest_m)
    reach = still.copy()
    reach[:, 4, 0] += np.linspace(0.0, 0.3, n)  # one hand reaches 30 cm
    assert not at_rest(reach, cfg.rest_m)
    wave = still.copy()  # a 0.5 Hz, +-15 cm sweep, the window centred on its turn
    wave[:, 4, 1] += 0.15 * np.cos(2 * np.pi * 0.5 * (np.arange(n) - (n - 1) / 2) / 15)
    assert not at_rest(wave, cfg.rest_m)
    assert sim.LoopConfig().task_aware and not sim.LoopConfig(task_aware=False).task_aware


def test_gaps_fill_from_the_last_seen_frame_and_the_held_pose_places_the_spheres():
    """An untracked joint takes its last tracked position (before its first: the first),
    checked against a frame-by-frame walk; a joint never tracked gives None. The held
    pose's spheres lie on the segments at the skeleton's interpolation weights, T times."""
    from iamp_jax.human import KINECT_UPPER_10
    from iamp_jax.sim._obstacle import fill_gaps, held_pose

    rng = np.random.default_rng(0)
    for _ in range(200):
        n, J = rng.integers(1, 12), rng.integers(1, 6)
        obs, valid = rng.normal(size=(n, J, 3)), rng.random((n, J)) < rng.random()
        got = fill_gaps(obs, valid)
        if not valid.any(0).all():
            assert got is None
            continue
        want = obs.copy()
        for j in range(J):
            seen = obs[np.argmax(valid[:, j]), j]
            for k in range(n):
                seen = obs[k, j] if valid[k, j] else seen
                want[k, j] = seen
        np.testing.assert_array_equal(got, want)
    ja, jb, u, radii = (np.asarray(x) for x in KINECT_UPPER_10.sphere_weights())
    pose = rng.normal(size=(KINECT_UPPER_10.n_joints, 3))
    hs = held_pose(pose, 0.03, ja, jb, u, radii, 7)
    assert hs.means.shape == (1, 7, len(u), 3) and hs.covs.shape == (1, 7, len(u), 3)
    centres = (1 - u[:, None]) * pose[ja] + u[:, None] * pose[jb]
    np.testing.assert_allclose(np.asarray(hs.means[0, 6]), centres, atol=1e-6)
    np.testing.assert_allclose(np.asarray(hs.covs), 0.03**2, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(hs.radii), radii, rtol=1e-6)


def test_the_arm_does_not_yield_to_a_person_who_waits_for_it():
    """A detour while moving brakes (yields) to let the person pass, but not when the
    person waits for the robot: they will not pass (delta 0.99, seed 2, once yielded 23
    times to such a person until the episode ran out of time)."""
    from types import SimpleNamespace

    from iamp_jax import planner, robot
    from iamp_jax.sim._measure import _Tally
    from iamp_jax.sim._stages import _detour_rule

    cfg = sim.LoopConfig(slow_down=1.0)  # no slower alternative: solve is not called
    rob = robot.iiwa14()
    T = cfg.planner.n_waypoints
    q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
    goal = q0 + np.array([0.8, 0.2, 0.0, 0.3, 0.0, -0.2, 0.0])
    qd = 0.3 * (goal - q0)  # moving towards the goal
    prob = planner.PlanningProblem.create(rob, q0, goal, n_waypoints=T, duration=2.0, qd_start=qd)
    times = np.asarray(prob.times, np.float64)
    s = np.linspace(0, 1, T)[:, None]
    bump = np.sin(np.pi * s) * np.array([0.0, -0.5, 0.6, 0.0, 0.5, 0.0, 0.0])  # a swerve
    res = SimpleNamespace(trajectory=jnp.asarray(q0 + s * (goal - q0) + bump, jnp.float32), ok=True)
    move = sim.MoveQuery(0.0, q0, qd, goal, None, 0, 0)
    args = (cfg, None, move, (times, prob, res, None), float(times[-1]), False, _Tally())
    *_, detour, yielded = _detour_rule(*args)
    assert detour > cfg.detour_ratio and yielded is not None  # it yields to a passer-by
    *_, detour, yielded = _detour_rule(*args, waiting=True)
    assert detour > cfg.detour_ratio and yielded is None  # but not to a waiting person


def test_the_held_pose_takes_the_predictions_sensing_variance():
    """The arm without prediction (and a waiting person) is held with the sensing variance
    of the current pose, carried to the spheres by eqs. 8-9 as the prediction's are."""
    from iamp_jax.predict import HumanPrediction
    from iamp_jax.sim._obstacle import sensed_pose

    J, A, n_f = KINECT_UPPER_10.n_joints, 2, 3
    rng = np.random.default_rng(0)
    anchor = rng.normal(size=(J, 3)).astype(np.float32)
    sensing = rng.uniform(1e-5, 4e-4, (J, 3)).astype(np.float32)
    pred = HumanPrediction(
        action_proba=np.full(A, 0.5, np.float32), next_action_proba=np.full(A, 0.5, np.float32),
        mean=np.zeros((A, n_f, J, 3), np.float32), var=np.ones((A, n_f, J, 3), np.float32),
        anchor=anchor, anchor_age=np.float32(0.0), sensing_var=sensing,
    )  # fmt: skip
    ja, jb, u, radii = (np.asarray(x) for x in KINECT_UPPER_10.sphere_weights())
    hs = sensed_pose(pred, ja, jb, u, radii, 5, 0.03)
    w = u[:, None]
    np.testing.assert_allclose(hs.means[0, 3], (1 - w) * anchor[ja] + w * anchor[jb], atol=1e-6)
    cov = (1 - w) ** 2 * sensing[ja] + w**2 * sensing[jb]
    np.testing.assert_allclose(hs.covs[0, 4], cov, rtol=1e-5)
    assert hs.means.shape == (1, 5, len(radii), 3) and float(hs.weights.sum()) == 1.0
    # without a sensor model: the documented isotropic fallback
    bare = sensed_pose(dataclasses.replace(pred, sensing_var=None), ja, jb, u, radii, 5, 0.03)
    np.testing.assert_allclose(bare.covs[0, 0], 0.03**2, rtol=1e-5)


def test_a_failed_plan_is_tried_slower_before_braking():
    """``LoopConfig.slower``: where the plan fails, or fails as executed, the rest of the
    move is planned to arrive later from the same start, warm-started from the slowed
    warm start, and kept only where it is ok and passes as executed."""
    from types import SimpleNamespace

    from iamp_jax.sim._stages import _slower_plan
    from iamp_jax.sim._timing import retimed

    T, dof = 6, 7
    times = np.linspace(1.0, 3.0, T)
    warm = np.linspace(0.0, 1.0, T)[:, None] * np.ones(dof)
    move = sim.MoveQuery(1.0, warm[0], np.zeros(dof), warm[-1], None, 0, 0)
    calls = []

    def solve(move, end, warm_path):
        calls.append((end, warm_path))
        t = move.start + (end - move.start) * np.linspace(0.0, 1.0, T)
        ok = end > 4.0  # only a slower move gets past the person
        return t, "slow", SimpleNamespace(ok=ok, trajectory=warm.copy()), warm_path(t)

    def check(passing):
        return lambda t, q, prob, pcfg: SimpleNamespace(feasible=prob in passing)

    ok = SimpleNamespace(ok=True, trajectory=warm)
    bad = SimpleNamespace(ok=False, trajectory=warm)
    both = check({"p", "slow"})
    # an ok plan that passes as executed runs: nothing is planned again
    assert _slower_plan(5.0, solve, both, move, (times, "p", ok, warm), 3.0, None) is None
    assert not calls
    # an infeasible plan, or an ok one that fails as executed: the slower one is kept
    for res, chk in ((bad, both), (ok, check({"slow"}))):
        calls.clear()
        (_, prob2, res2, _), end2 = _slower_plan(
            5.0, solve, chk, move, (times, "p", res, warm), 3.0, None
        )
        assert end2 == pytest.approx(5.0) and calls[0][0] == pytest.approx(5.0)
        assert prob2 == "slow" and bool(res2.ok)
        # the warm start is the old path at the slowed clock
        np.testing.assert_allclose(calls[0][1](np.array([1.0, 5.0])), warm[[0, -1]], atol=1e-9)
        same = retimed(times, warm, 1.0)  # the old path at its own clock
        np.testing.assert_allclose(calls[0][1](np.array([3.0])), same(np.array([2.0])), atol=1e-9)
    # a slower plan that fails too, or fails as executed, is not kept: the arm brakes
    assert _slower_plan(4.0, solve, both, move, (times, "p", bad, warm), 3.0, None) is None
    assert _slower_plan(5.0, solve, check({"p"}), move, (times, "p", bad, warm), 3.0, None) is None
