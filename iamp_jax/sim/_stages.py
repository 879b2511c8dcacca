"""The stages of one closed-loop step (``_loop`` documents the step), each a function of the
episode's ``LoopContext`` and its ``LoopState``, which it advances in place:

- ``decide``: the robot's phase from the step's end on (the task planner's next fetch,
  the queue of its moves and dwells, a dwell's re-check against the latest prediction);
- ``plan_step``: sense, predict and plan the move under way (a move's last-second
  re-check, the detour rule, braking, escapes), committing the track, and return the
  step's record;
- ``execute``: the step on the committed track, with MuJoCo's ground truth at the
  physics rate (the person, the sensor, grasps, releases and deliveries).

The person each plan sees is ``_obstacle.human_obstacle``.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from .. import planner
from ._obstacle import human_obstacle
from ._phases import Dwell, LoopContext, LoopState, Move, MoveQuery
from ._records import Check, Delivery, Failure, Fetch, PlanOutcome, StepRecord
from ._timing import J_FLOOR, accel_integral, nominal_duration, retimed, waypoint_grid
from ._track import Track

__all__ = ["decide", "plan_step", "execute"]

RECHECK_MIN_S = 0.1
"""s: a move whose committed track ends sooner than this after the next step's start is
not re-checked in its last second (the dwell's re-check takes over at arrival)."""

TRACK_AHEAD_S = 1.0
"""How far ahead each step records the committed track's flange path
(``StepRecord.track_flange``), s."""

_plan = jax.jit(planner.plan, static_argnames="config")
_verify = jax.jit(planner.verify, static_argnames="config")
_line = jax.jit(planner.initial_trajectories, static_argnames="config")


def _executes(track: Track, times, path, prob, pcfg) -> planner.Verification:
    """``verify`` of waypoints ``path`` (T, dof) at ``times`` (T,) as ``track`` would
    execute them (``Track.spline``: the quintic from its state at ``times[0]``)."""
    motion = track.spline(times, path).motion()
    return _verify(jnp.asarray(path, jnp.float32), prob, pcfg, executed=motion)


@jax.jit
def _flanges(robot, q):
    return jax.vmap(robot.flange)(q)[:, :3, 3]


def _progress_state(ctx: LoopContext, state: LoopState, at: float) -> tuple[int, ...]:
    """The progress state at time ``at``, s: the person's counts, then the robot's."""
    human = ctx.person.progress(at)
    robot_counts = np.array([1 if a in state.fetched else 0 for a in ctx.ids])
    return tuple(int(x) for x in np.concatenate([human, robot_counts]))


def _object_positions(ctx: LoopContext, state: LoopState, at: float) -> np.ndarray:
    """(n_objects, 3) where the objects are at time ``at``, m: at the pickups, in the
    person's hand, in the bin once taken, at the target once released."""
    ws, person = ctx.ws, ctx.person
    pos = np.asarray(ws.pickups, np.float64).copy()
    held = person.held_objects(at)
    taken = person.taken(at)
    for i, a in enumerate(ctx.ids):
        if a in taken:
            pos[i] = ctx.bin_pos[a]
        elif a in held:
            pos[i] = held[a]
        elif a in state.released:
            pos[i] = ws.targets[i]
    return pos


def _objects_now(ctx: LoopContext, state: LoopState) -> np.ndarray:
    """(n_objects, 3) the object positions given to the predictor (``LoopConfig.objects``)."""
    if ctx.config.objects == "layout":
        return ctx.objects_layout
    return np.asarray(_object_positions(ctx, state, state.t), np.float32)


def _predict(ctx: LoopContext, state: LoopState, move: MoveQuery, end: float, warm_path):
    """The person at the move's waypoint times, as its planning problem.

    Args:
      ctx, state: the episode's context and state.
      move: the move.
      end: when it arrives, s.
      warm_path: ``times -> (T, dof)`` warm start (a ``Track``), or None.

    Returns:
      (times, problem, warm start, prediction ms, hand record).
    """
    cfg, fps, n_f = ctx.config, ctx.fps, ctx.n_f
    t_s, q1, qd1, goal, objects, k_obs, seed = move
    # eq. 6's window: within the prediction's horizon, and at least the executed step
    horizon = max(min(cfg.window_s, k_obs / fps + n_f / fps - t_s), cfg.step_s)
    times = t_s + waypoint_grid(end - t_s, cfg.planner, horizon)
    hs, ms, hand = human_obstacle(ctx, state, k_obs, objects, times - k_obs / fps)
    warm = None if warm_path is None else warm_path(times)
    prob = planner.PlanningProblem.create(
        ctx.ws.robot, q1, goal, times=times - t_s, qd_start=qd1, boxes=ctx.ws.boxes, human=hs,
        delta=cfg.delta, seed=seed, warm=warm, weights=cfg.weights,
    )  # fmt: skip
    return times, prob, warm, ms, hand


def _solve(ctx: LoopContext, state: LoopState, move: MoveQuery, end: float, warm_path):
    """``_predict``, then plan the move from its start state: (times, problem, plan,
    warm start, prediction ms, hand record, planning ms)."""
    times, prob, warm, ms, hand = _predict(ctx, state, move, end, warm_path)
    t0 = time.perf_counter()
    res = jax.block_until_ready(_plan(prob, config=ctx.config.planner))
    return times, prob, res, warm, ms, hand, 1e3 * (time.perf_counter() - t0)


def _recheck(ctx: LoopContext, state: LoopState, move: MoveQuery, end: float):
    """The committed track from the move's start to ``end`` (holding after its last
    waypoint), checked as executed against the latest prediction (``LoopConfig.recheck``):
    (verification, times, its waypoints there, prediction ms, hand record)."""
    track = state.track
    times, prob, warm, ms, hand = _predict(ctx, state, move, end, track)
    return _executes(track, times, warm, prob, ctx.config.planner), times, warm, ms, hand


def decide(ctx: LoopContext, state: LoopState) -> Check | None:
    """What the robot does from the step's end (``state.t + step_s``) on: ``state.phase``.

    An idle robot takes the next phase of its queue (a move's nominal timing is set as it
    starts), or the task planner's next fetch (``ctx.choose``), or the move home; a move
    that arrives hands over to the dwell after it; a dwell that ends (within the next
    step, with ``start_after_dwell``) ends its fetch's phase. A dwell under way is
    re-checked against the latest prediction (``LoopConfig.recheck``): where holding the
    pose breaks the bound, it ends now.

    Returns:
      The dwell's re-check, or None where none ran.
    """
    cfg, ws, s = ctx.config, ctx.ws, state
    dt = cfg.step_s
    t_next = s.t + dt
    dwell_check = None  # this step's re-check of a dwell (``LoopConfig.recheck``)
    while True:
        if s.phase is None:
            if s.queue:
                s.phase = s.queue.pop(0)
                if isinstance(s.phase, Move):
                    start = max(t_next, s.move_from) if cfg.start_after_dwell else t_next
                    s.phase.start = start
                    s.phase.end = start + nominal_duration(
                        ws, s.track(start), s.phase.goal, cfg.min_move_s
                    )
                    s.phase.planned = False
                continue
            under_way = None if s.fetch_rec is None else s.fetch_rec.action
            options = [a for a in ctx.ids if a not in s.fetched and a != under_way]
            if s.fetch_rec is not None:
                s.fetches.append(
                    dataclasses.replace(s.fetch_rec, after=_progress_state(ctx, s, t_next))
                )
                s.fetch_rec = None
            if options:
                p = _progress_state(ctx, s, t_next)
                a = min(options) if ctx.choose is None else int(ctx.choose(p, options))
                if a not in options:
                    raise ValueError(f"the task policy chose {a}, not one of {options}.")
                i = ctx.ids.index(a)
                s.fetch_rec = Fetch(state=p, action=a, start=t_next)
                s.queue = [
                    Move(goal=ws.q_pick[i], obj=a, what="pick"),
                    Dwell(s=cfg.grasp_s, obj=a, what="grasp"),
                    Move(goal=ws.q_place[i], obj=a, what="place"),
                    Dwell(s=cfg.grasp_s, obj=a, what="release"),
                ]
                continue
            if np.max(np.abs(s.track(t_next) - ws.q_home)) > 1e-3:
                s.queue = [Move(goal=ws.q_home, obj=None, what="home")]
                continue
            break
        phase = s.phase
        if isinstance(phase, Move):
            if phase.planned and phase.end <= t_next + 1e-9:
                nxt = s.queue[0] if s.queue else None
                if isinstance(nxt, Dwell):
                    s.queue.pop(0)
                    nxt.until = phase.end + nxt.s
                    s.events.append((phase.end, nxt.what, nxt.obj))
                    s.phase = nxt
                else:
                    s.phase = None
                continue
            break
        if isinstance(phase, Dwell):
            # with start_after_dwell, a dwell that ends within the next step hands over
            # now: the next move is planned to start at its end
            ends = t_next + dt - 1e-9 if cfg.start_after_dwell else t_next + 1e-9
            if phase.until <= ends:
                if phase.what == "release":
                    s.fetched.append(phase.obj)
                s.move_from = phase.until
                s.phase = None
                continue
            if cfg.recheck and s.k_sensed >= 0 and dwell_check is None:
                # the held pose against the latest prediction: where holding breaks
                # the bound, the dwell ends now and the next move is planned at once
                q = s.track(t_next)
                rest = np.zeros_like(q)
                objects = _objects_now(ctx, s)
                move = MoveQuery(t_next, q, rest, q, objects, s.k_sensed, len(s.steps))
                chk, *_, ms, _ = _recheck(ctx, s, move, t_next + cfg.min_move_s)
                dwell_check = Check(bool(chk.feasible), float(chk.max_bound), phase.what)
                s.tally.pred_ms.append(ms)
                if not dwell_check.ok:
                    s.tally.dwells_cut += 1
                    phase.until = t_next
                    continue
            break
    return dwell_check


def plan_step(ctx: LoopContext, state: LoopState, dwell_check: Check | None = None) -> StepRecord:
    """Sense, predict and plan the move under way from the step's end on, and commit it.

    In a move's last second (``LoopConfig.recheck``) the committed track is re-checked
    against the latest prediction and re-committed as checked; otherwise, or where the
    re-check fails, the move is planned (``_plan_move``). Nothing is planned in a dwell,
    when idle or before the first frame is sensed.

    Args:
      ctx, state: the episode's context and state.
      dwell_check: ``decide``'s re-check of the dwell under way, or None.

    Returns:
      The step's record: its ``dwell`` re-check (``decide``'s), the ``recheck`` of a
      move's last second, the ``plan``'s outcome (``_plan_move``), and the prediction's
      ``hand`` and time, where each ran.
    """
    cfg, track, phase = ctx.config, state.track, state.phase
    dt = cfg.step_s
    t_next = state.t + dt
    step = StepRecord(t=state.t, what=None if phase is None else phase.what, dwell=dwell_check)
    if isinstance(phase, Move) and state.k_sensed >= 0:
        t_s = t_next if phase.planned else max(t_next, phase.start)  # plan start
        q1 = track(t_s)
        qd1 = track.velocity(t_s) if phase.planned else np.zeros_like(q1)
        remaining = phase.end - t_s
        objects = _objects_now(ctx, state)
        move = MoveQuery(t_s, q1, qd1, phase.goal, objects, state.k_sensed, len(state.steps))
        checked = None
        if (
            cfg.recheck and phase.planned and remaining < 2 * dt
            and track.end - t_s >= RECHECK_MIN_S
        ):  # fmt: skip
            # the last second: the committed motion against the latest prediction,
            # re-committed as checked (the spline through its own samples), or replanned
            chk, times, warm, ms, hand = _recheck(ctx, state, move, track.end)
            state.tally.pred_ms.append(ms)
            checked = Check(bool(chk.feasible), float(chk.max_bound))
            if checked.ok:
                track.commit(times, warm)
            else:
                state.tally.rechecks_failed += 1
            step = dataclasses.replace(step, recheck=checked, hand=hand, predict_ms=ms)
        if not phase.planned or remaining >= 2 * dt or (checked and not checked.ok):
            plan, hand, ms = _plan_move(ctx, state, phase, move)
            step = dataclasses.replace(step, plan=plan, hand=hand, predict_ms=ms)
    return step


def _plan_move(ctx: LoopContext, state: LoopState, phase: Move, move: MoveQuery):
    """Plan ``phase`` from ``move``'s start state and commit what runs.

    ``hold_if_infeasible`` in the loop's terms, checked as executed (the track runs the
    spline through the waypoints): the plan if ok (or, by the detour rule, braking to let
    the person pass); else the committed motion or the straight line if either still
    passes; else braking, a delay, and where braking breaks the bound too, an escape: the
    least risky executable motion.

    Returns:
      (``PlanOutcome``, the prediction's ``HandRecord`` or None, its time in ms).
    """
    cfg, track, tally = ctx.config, state.track, state.tally
    pcfg, dt = cfg.planner, cfg.step_s
    t_s, q1, qd1 = move.start, move.q, move.qd
    at_rest = not np.any(np.abs(qd1) > 1e-6)
    floor = cfg.min_move_s if at_rest else 2 * dt
    end = max(phase.end, t_s + nominal_duration(ctx.ws, q1, phase.goal, floor))
    phase.end = end
    solve = functools.partial(_solve, ctx, state)
    times, prob, res, warm, ms, hand, p_ms = solve(move, end, track if phase.planned else None)
    tally.pred_ms.append(ms)
    yielded = detour = None
    if cfg.detour_ratio > 0 and bool(res.ok):
        t0 = time.perf_counter()
        (times, prob, res, warm), end, detour, yielded = _detour_rule(
            cfg, solve, move, (times, prob, res, warm), end, at_rest, tally,
            waiting=hand is not None and hand.waiting,
        )  # fmt: skip
        phase.end = end
        p_ms += 1e3 * (time.perf_counter() - t0)
    slow_end = end
    if cfg.slower > 1 and yielded is None:
        slow_end = t_s + cfg.slower * nominal_duration(ctx.ws, q1, phase.goal, floor)
    if slow_end > end + 1e-6:
        t0 = time.perf_counter()
        check = functools.partial(_executes, track)
        plan = (times, prob, res, warm)
        slow = _slower_plan(slow_end, solve, check, move, plan, end, pcfg)
        p_ms += 1e3 * (time.perf_counter() - t0)
        if slow is not None:
            (times, prob, res, warm), slow_end = slow
            _delay(state, slow_end - end)
            tally.slowed += 1
            end = phase.end = slow_end
    tally.plan_ms.append(p_ms)
    tally.plan_steps += 1
    # ``hold_if_infeasible`` in the loop's terms: the plan if ok, else braking
    # (its own program is not compiled: brake and verify are)
    fb = None if res.ok else planner.brake(prob, pcfg)
    traj = np.asarray(res.trajectory if fb is None else fb.trajectory, np.float64)
    traj[0] = q1
    kept = None
    why = None
    escape = False
    # the track executes the spline through the waypoints: check it as executed
    if yielded is not None:
        yielded[0] = q1
        if not bool(_executes(track, times, yielded, prob, pcfg).feasible):
            yielded = None  # braking to yield fails as executed: the plan runs
    ran_ok = bool(res.ok) and (
        yielded is not None or bool(_executes(track, times, traj, prob, pcfg).feasible)
    )
    if not ran_ok and fb is None:  # an ok plan whose spline fails: brake
        fb = planner.brake(prob, pcfg)
        traj = np.asarray(fb.trajectory, np.float64)
        traj[0] = q1
    if not ran_ok:
        plan_q = np.asarray(res.trajectory, np.float64)
        plan_q[0] = q1
        chk = _executes(track, times, plan_q, prob, pcfg)
        why = Failure(bool(chk.limits_ok), float(chk.max_bound), float(chk.clearance))
        # the committed motion or the plain min-jerk line, checked against the
        # new prediction (as executed), may still do
        line = np.asarray(_line(prob, pcfg)[0], np.float64)
        reaches = warm is not None and np.max(np.abs(warm[-1] - phase.goal)) < 1e-3
        for cand in ([warm] if reaches else []) + [line]:
            if bool(_verify(jnp.asarray(cand, jnp.float32), prob, pcfg).feasible) and (
                bool(_executes(track, times, cand, prob, pcfg).feasible)
            ):
                kept = cand
                break
    if yielded is not None:  # an ok plan, but a swerve: brake, let them pass
        tally.ok_steps += 1
        tally.yields += 1
        track.commit(times, yielded)
        _delay(state, dt)
        phase.end = end + dt
    elif ran_ok or kept is not None:
        tally.ok_steps += 1
        track.commit(times, traj if ran_ok else kept)
    else:
        _delay(state, dt)
        braked = _executes(track, times, traj, prob, pcfg)  # braking as executed
        safe = bool(fb.safe) and bool(braked.feasible)
        tally.unsafe += int(not safe)
        escape = False
        if not safe:  # braking breaks the bound too: take a less risky motion,
            # the plan, or at half speed (within the limits as executed), or
            # the straight line
            slow = retimed(times, plan_q, 2.0)(times)  # the plan, half speed
            for cand, c_chk in ((plan_q, chk), (slow, None), (line, None)):
                c_chk = c_chk or _executes(track, times, cand, prob, pcfg)
                if _executable(c_chk) and _less_risky(c_chk, braked):
                    escape, traj = True, np.asarray(cand, np.float64)
                    break
        tally.escapes += int(escape)
        track.commit(times, traj)
        phase.end = end + dt
    phase.planned = True
    outcome = PlanOutcome(
        status=int(res.status), bound=float(res.max_bound), plan_ms=tally.plan_ms[-1],
        braking=not ran_ok and kept is None, refused=bool(res.ok) and not ran_ok,
        kept=kept is not None, escape=escape, duration=float(end - t_s),
        why=why, start=float(t_s), detour=detour, yielded=yielded is not None,
    )  # fmt: skip
    return outcome, hand, ms


def _delay(state: LoopState, dt: float) -> None:
    """Count ``dt`` s of delay, for the episode and the fetch under way."""
    state.tally.delay += dt
    if state.fetch_rec is not None:
        state.fetch_rec = dataclasses.replace(state.fetch_rec, delay=state.fetch_rec.delay + dt)


def execute(ctx: LoopContext, state: LoopState, step: StepRecord) -> bool:
    """Execute [t, t + step_s] on the committed track, with MuJoCo's ground truth at
    ``physics_dt``, and record ``step`` (with the track's flange path ahead).

    At each physics step the grasps and releases due take effect, released objects count
    as delivered once the gripper is ``clear_m`` away (or the arm is parked), the person
    advances and reacts, the frames due are sensed, and the scene (the person, the
    objects, the robot: set kinematically, or tracked by the position actuators) gives
    the contacts and the robot-human distance.

    Returns:
      Whether the arm is parked: every object fetched and the arm at rest at home.
    """
    cfg, ws, person, scene, track = ctx.config, ctx.ws, ctx.person, ctx.scene, state.track
    dt, robot, ids, s = cfg.step_s, ws.robot, ctx.ids, state
    t, t_next = s.t, s.t + dt
    phys = t + cfg.physics_dt * (np.arange(int(round(dt / cfg.physics_dt))) + 1)
    # the committed track's flange over the next TRACK_AHEAD_S (the demo's GIF draws it;
    # sampled at the physics steps' count, so no new program is compiled)
    ahead = t_next + np.linspace(0.0, TRACK_AHEAD_S, phys.size)
    flange = np.asarray(_flanges(robot, track(ahead).astype(np.float32)))[::5]
    s.steps.append(dataclasses.replace(step, track_flange=flange))
    qs = track(phys)
    qds = np.stack([track.velocity(x) for x in phys]) if ctx.position else None
    flanges = np.asarray(_flanges(robot, qs.astype(np.float32)))
    phase = s.phase
    delivering = isinstance(phase, Move) and phase.what == "place"
    goal = ws.targets[ids.index(phase.obj)] if delivering else None
    # every object fetched and the arm at rest at home: nothing will move near the
    # last release again, though home may lie within clear_m of it
    parked = phase is None and not s.queue and len(s.fetched) == len(ids)
    for n, tau in enumerate(phys):
        for ev in [e for e in s.events if e[0] <= tau + 1e-9]:
            s.events.remove(ev)
            if ev[1] == "grasp":
                s.attached = ev[2]
            elif ev[1] == "release":
                s.attached = None
                s.released[ev[2]] = flanges[n]
                s.handover[ev[2]] = Delivery(obj=int(ev[2]), released_s=float(tau))
        for a, at in s.released.items():
            away = np.linalg.norm(flanges[n] - at) >= cfg.clear_m - 1e-9
            if a not in s.delivered and (away or parked):
                s.delivered.add(a)
                s.handover[a] = dataclasses.replace(s.handover[a], delivered_s=float(tau))
        person.advance(
            tau, s.delivered, robot_delivering=delivering, robot_goal=goal, robot_at=flanges[n]
        )
        while (s.k_sensed + 1) / ctx.fps <= tau + 1e-9:
            s.k_sensed += 1
            o, v = ctx.sensor.sense(person.frame_pose(s.k_sensed))
            s.obs_buf.append(o)
            s.valid_buf.append(v)
        if scene is not None:
            pos = _object_positions(ctx, s, tau)
            if s.attached is not None:
                pos[ids.index(s.attached)] = flanges[n] - np.array([0, 0, ws.approach - 0.025])
            scene.set_human(person.pose(tau))
            scene.set_objects(pos)
            if ctx.position:  # the actuators track the committed track
                s.q_phys.append(scene.step_to(qs[n], ctx.n_sub, qd_target=qds[n]))
                s.t_phys.append(tau)
                scene.forward()
            else:
                scene.set_robot(qs[n])
                scene.forward()
            c = scene.contacts()
            if c.n_human > 0:
                s.tally.contact_t.append(tau)
            s.tally.dist_t.append(float(scene.min_distance().distance))
    return parked


def _detour_rule(cfg, solve, move, plan, end, at_rest, tally, waiting=False):
    """``LoopConfig.detour_ratio`` on an ok plan: measure it against the straight line;
    if it detours, plan the move ``slow_down`` times slower and keep the smoother ok
    plan; if the kept one still detours, the robot is moving and the person is not
    waiting for it, brake instead when braking is certified safe and smoother.

    Args:
      cfg: the ``LoopConfig``.
      solve: ``solve(move, end, warm_path) -> (times, prob, res, warm, ...)`` (``_solve``
        of the episode).
      move: the move (``MoveQuery``).
      plan: the ok plan's (times, prob, res, warm).
      end: its arrival time, s.
      at_rest: whether the robot starts the move at rest.
      tally: counts the slowed moves.
      waiting: the person waits for the robot (``human_obstacle``'s record): they will
        not pass, so braking to let them would only delay.

    Returns:
      (plan, end, detour, yielded): the kept plan and its arrival time, its acceleration
      integral over the straight line's, and the braking trajectory (T, dof) to run
      instead, or None.
    """
    pcfg = cfg.planner
    t_s, qd1 = move.start, move.qd
    times, prob, res, _ = plan
    J = accel_integral(res.trajectory, times - t_s, qd1)
    J0 = max(accel_integral(_line(prob, pcfg)[0], times - t_s, qd1), J_FLOOR)
    detour = J / J0
    if detour > cfg.detour_ratio and cfg.slow_down > 1:  # the move slower
        k, path = cfg.slow_down, np.asarray(res.trajectory, np.float64)
        slow_end = t_s + k * (end - t_s)
        a_times, a_prob, a_res, a_warm, *_ = solve(move, slow_end, retimed(times, path, k))
        J2 = accel_integral(a_res.trajectory, a_times - t_s, qd1)
        if bool(a_res.ok) and J2 < J:
            plan, end, J, detour = (a_times, a_prob, a_res, a_warm), slow_end, J2, J2 / J0
            tally.slowed += 1
    yielded = None
    if detour > cfg.detour_ratio and not at_rest and not waiting:  # or let the person pass
        times, prob = plan[0], plan[1]
        b = planner.brake(prob, pcfg)
        if bool(b.safe) and accel_integral(b.trajectory, times - t_s, qd1) < J:
            yielded = np.asarray(b.trajectory, np.float64)
    return plan, end, detour, yielded


def _slower_plan(slow_end, solve, check, move, plan, end, pcfg):
    """``LoopConfig.slower``: where the move's plan fails, or fails as executed, the rest
    of the move planned to arrive at ``slow_end`` instead of ``end`` (warm-started from
    the failed plan's warm start, slowed down alike). The loop passes ``slower`` times
    the nominal duration from the move's start state, so a move blocked step after step
    is slowed once to that pace, not compounded.

    Args:
      slow_end: the slower plan's arrival time, s (> end).
      solve: ``solve(move, end, warm_path) -> (times, prob, res, warm, ...)``.
      check: ``check(times, path, prob, pcfg) -> Verification`` of a path as executed.
      move: the move (``MoveQuery``).
      plan: the plan's (times, prob, res, warm).
      end: its arrival time, s.
      pcfg: the ``PlannerConfig``.

    Returns:
      ((times, prob, res, warm), arrival time) of the slower plan where it is ok and
      passes as executed; None where the plan ran already or the slower one fails too.
    """
    times, prob, res, warm = plan
    first = np.asarray(res.trajectory, np.float64)
    first[0] = move.q
    if bool(res.ok) and bool(check(times, first, prob, pcfg).feasible):
        return None
    k = (slow_end - move.start) / (end - move.start)
    warm_path = None if warm is None else retimed(times, np.asarray(warm, np.float64), k)
    a_times, a_prob, a_res, a_warm, *_ = solve(move, slow_end, warm_path)
    path = np.asarray(a_res.trajectory, np.float64)
    path[0] = move.q
    if bool(a_res.ok) and bool(check(a_times, path, a_prob, pcfg).feasible):
        return (a_times, a_prob, a_res, a_warm), slow_end
    return None


def _executable(chk) -> bool:
    """Whether a check (``Verification``) passes everything but the human bound: joint
    limits, static and self clearance."""
    return bool(chk.limits_ok) and float(chk.clearance) >= 0 and float(chk.self_clearance) >= 0


def _less_risky(plan, brake) -> bool:
    """Whether a plan's check (``Verification``) is less risky than braking's: a lower
    worst bound, or, where both start at the same bound (the person already at the
    robot, where no motion can lower the bound of its first check points), a lower mean
    bound over the window's check points (the plan moves away, braking stays)."""
    worst_p, worst_b = float(plan.max_bound), float(brake.max_bound)
    if worst_p < worst_b - 1e-6:
        return True
    mean = lambda v: float(np.mean(np.asarray(v.bound_checks)))  # noqa: E731
    return worst_p <= worst_b + 1e-6 and mean(plan) < mean(brake)
