"""The closed loop: sense -> predict -> plan -> execute, with the task planner on top.

One episode (paper V, VII; docs/design.md §5.12) runs in steps of ``step_s`` (0.5 s). At the
start of step k (time t):

1. **Sense.** The Kinect frames up to t (15 Hz, noise and dropouts) are in the buffer.
2. **Predict.** ``IntentionPredictor.predict`` on the last n_p frames, with the person's
   progress state (which objects they have taken: the scene knows it), gives a
   ``HumanPrediction``; ``planner.human_spheres`` turns it into sphere Gaussians at the
   plan's waypoint times, measured from the time of the last sensed frame, so the
   prediction's age and the planning latency are part of the time offset. The
   "no prediction" arm uses only the current sensed pose, held still with the
   prediction's sensing variance (the same sensor model as the prediction arm's).
   When a joint was untracked for the whole window, the last seen pose is held with
   ``hold_sigma + 1 m/s x age`` (a documented conservative fallback).
3. **Plan** (``iamp.plan``) the robot's move from the state it will have at t + step_s
   (position and velocity on the committed track) to the move's goal, warm-started from
   the committed track; the waypoints span [t + step_s, end], ``end`` the move's
   nominal finish (min-jerk at half the velocity and acceleration limits, at least
   ``min_move_s``). If no start is feasible, the arm brakes (``planner.brake``, as
   ``planner.hold_if_infeasible`` does), the step counts as delay, and the move ends later.
   The track executes the C^2 spline through the waypoints (``Track``), so a plan is
   committed only if ``verify`` passes that spline too (``executed``); an ok plan whose
   spline fails is treated as not ok, and braking, checked the same way, counts as
   unsafe when its spline fails. Where the loop does not plan (a move's last second, a
   dwell), it re-checks what the robot will do against the new prediction
   (``LoopConfig.recheck``): the committed track as executed, replanned when it breaks
   the bound; the held pose of a dwell, which ends at once when it does.
4. **Execute** [t, t + step_s] by kinematic playback of the committed track (the spline
   ``verify`` checked as executed), or, with a scene built with ``mode="position"``,
   by MuJoCo's position actuators tracking it (gravity compensated), while MuJoCo gives
   the ground truth at ``physics_dt``: robot-human contacts and the minimum robot-human
   distance, between replanning steps too. The person advances with the scene and reacts
   to deliveries. Plans start from the committed track (the controller's reference), and
   every figure (smoothness, contacts, distance) is measured on the executed motion.

When the robot is idle the task planner picks the next ``Fetch_i`` (pick above the
object, grasp, place above its target, release); each fetch's measured delay is returned
so that Q-learning can learn from it. Nothing compiles inside the loop: the predictor's
online paths, the planner and its checks are compiled first (``warm_up``), and the result
counts the backend compiles during the episode (``metrics["compiles"]``) to prove it.

The code follows the step: the phases and the episode's state are ``_phases`` (``Move``,
``Dwell``, ``MoveQuery``, ``LoopState``, ``LoopContext``); the stages are ``_stages``
(``decide``: the robot's phase; ``plan_step``: sense, predict, plan and commit, with the
detour rule ``_detour_rule``; ``execute``: the step with MuJoCo's ground truth); the
measurement is ``_measure`` (``Episode``). The person as each plan sees them (prediction
or held pose) is ``_obstacle``; the move timing and the detour measure are ``_timing``.
Here are the settings, the episode (``run_episode``: ``_run`` calls the stages in turn)
and the warm-up.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .. import planner
from ..human import KINECT_UPPER_10
from ..planner import CostWeights
from ..task import TaskOrder
from ._measure import Episode, _measure
from ._obstacle import as_seen, cv_forecast, held_pose, sensed_pose, spheres_fn, synthetic_pose
from ._person import KinectSensor, SimulatedPerson
from ._phases import Dwell, LoopContext, LoopState, Move, MoveQuery, Phase
from ._stages import _executes, _flanges, _line, _plan, _verify, decide, execute, plan_step
from ._timing import waypoint_grid
from ._track import Track
from ._workspace import Workspace

__all__ = ["LoopConfig", "Episode", "Move", "Dwell", "Phase", "MoveQuery", "run_episode", "warm_up"]


class _Compiles:
    """Counts XLA backend compiles while active (the no-compile-in-the-loop check)."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self):
        self.count = 0

    def _on(self, name, *_a, **_k):
        if name == self.EVENT:
            self.count += 1

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._on)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._on)


@dataclass(frozen=True)
class LoopConfig:
    """Static settings of an episode."""

    step_s: float = 0.5
    """Replanning period (the paper's 0.5 s), s."""
    physics_dt: float = 0.01
    """MuJoCo ground-truth rate, s."""
    smooth_dt: float = 0.05
    """Sampling of the executed trajectory for eq. 12 (the authors' waypoint spacing), s."""
    delta: float = 0.95
    """Confidence level: the plan's collision bound stays <= 1 - delta."""
    prediction: bool = True
    """False: the "no prediction" baseline (the current sensed pose only)."""
    avoid: bool = True
    """False: the robot plans as if no one were there (the person's spheres get weight 0,
    whatever ``prediction`` says): the straight-line baseline. Its smoothness is what the
    task costs with nothing to avoid, and its contacts and closest approach show how
    often, and how far, the person comes into the robot's path; where it never touches the
    person there is nothing for prediction to anticipate."""
    planner: planner.PlannerConfig = field(
        default_factory=lambda: planner.PlannerConfig(
            n_waypoints=16,
            n_starts=8,
            n_iters=40,
            window=(0, 9),
            risk="pair",
            bound="min",
            learning_rate=0.2,
            lr_decay=0.05,
            covariant=True,
            stop_every=0,
            static_margin=0.025,
            limit_fraction=0.6,
        )
    )
    """The planner of every step: 16 waypoints, 8 starts, all 40 iterations (no early
    stopping), the covariant update. The dynamic window (0, 9) covers the first 2 steps
    (``waypoint_grid``); the static cost asks for 2.5 cm of clearance. ``risk="pair"`` is
    the paper's eq. 7, used to reproduce its tables (docs/design.md §5.7); pass
    ``risk="body"`` for the whole-body union bound. ``bound="min"`` (eq. 11 and the box
    bound): the bound the Tables I/II figures were measured with; the tighter grid bound
    let the arms come closer and touch the person (docs/closed-loop.md, "The grid bound
    in the loop")."""
    weights: CostWeights = field(default_factory=lambda: CostWeights(acceleration=4.0, static=1e4))
    """Cost weights of every plan (traced: changing them does not recompile). The
    acceleration weight is 4000x the planner's default: eq. 12 is the loop's figure of
    merit, and the executed spline interpolates every waypoint, so a waypoint the cost
    leaves out of line becomes an acceleration peak (at 0.05, the weight of the tables
    before 2026-12-25, both arms that avoid the person were 2-5x as rough as at 4;
    docs/closed-loop.md, "The acceleration weight and the slower plan")."""
    window_s: float = 0.75
    """Longest time the dynamic window covers from the plan's start, s. The window also
    ends where the prediction does (its horizon, n_f frames after the last sensed frame
    the plan was given: eq. 6 stops at the horizon), and covers at least ``step_s`` (the
    step the plan will execute). With the paper's 1 s horizon and 0.5 s steps it spans
    the 0.5 s the robot will execute."""
    hold_sigma: float = 0.03
    """Standard deviation of the held current pose where the sensor model is unknown
    (a predictor without one) and, grown by 1 m/s times the age, of a pose held over a
    window that never tracked a joint, m. Otherwise a held pose (the no-prediction arm, a
    waiting person) takes the prediction's sensing variance of the current pose
    (``HumanPrediction.current_var``), the same model the prediction arm's spheres start
    from."""
    task_aware: bool = True
    """The prediction arm uses what the robot knows of the task (paper VII: "the human
    waits till the robot delivers the object"): an action ``Take_i`` can be under way
    only from the robot's delivery of object ``i`` until the person has finished taking
    it, and only where the task order allows it after the takes finished so far. With
    none of them and the person at rest (``rest_m``; over the last ``rest_s``, or since
    their last take ended, at rest, if that is sooner), the person is waiting: the
    current pose is held with its sensing variance, the no-prediction arm's
    obstacle, instead of the predictor's mixture (which, from a resting window, predicts
    a reach that cannot start yet). False: the predictor's mixture at every step."""
    condition_on_task: bool = False
    """With ``task_aware``, also condition the predictor's action weights on the actions
    that can be under way (``predict(available=)``). Default off: it was rougher in the
    loop, and it narrows the mixture of a person doing what no demonstration showed (Table
    II's waving person) to the reach hypotheses (docs/closed-loop.md)."""
    rest_m: float = 0.045
    rest_s: float = 1.0
    """The person is at rest when every tracked joint, smoothed over 3 frames, stayed
    within ``rest_m`` (m) of its mean over the last ``rest_s`` (s); defaults 4.5 cm and
    1 s (between the smoothed sensor jitter and the motion of a reach or a wave)."""
    clear_m: float = 0.15
    """An object counts as delivered, for the person and for the task-aware prediction,
    once the gripper has released it and moved this far from where it let go, m; or once
    every object is fetched and the arm rests at home (home may lie within ``clear_m`` of
    the last release). Default 0.15 m. 0: from the release on; the person then reaches
    after their reaction time (``TableTaskConfig.idle``, 0.3-0.6 s) while the gripper
    leaves (paper VII: the person picks up what the robot delivers, "which can cause
    collisions with the robot arm")."""
    grasp_s: float = 0.3
    """Dwell at pick and at place, s: short enough for the robot's next delivery to arrive
    while the person carries the last one (docs/closed-loop.md, "The scene")."""
    recheck: bool = True
    """Re-check the committed motion against every new prediction where the loop used
    not to plan: in a move's last second (shorter than two steps, so not replanned), the
    committed track is checked as executed (``verify`` of the spline through its own
    samples, which is then committed, so the executed motion is the checked one) and
    replanned, from its state then, when it breaks the bound; in a dwell (grasp,
    release) that lasts past the next replanning tick, holding the pose is checked over
    the window, and where it breaks the bound the dwell ends at once and the next move is
    planned (a person crossing the target meets a robot that leaves, not one that holds).
    A dwell that ends within the step after the arrival (the default ``grasp_s`` always
    does) hands over at once, and its hold is not re-checked. False: the earlier loop,
    which never looked in those moments."""
    start_after_dwell: bool = True
    """A move starts as soon as the dwell before it ends (planned one step ahead, from the
    pose the robot holds), not at the next replanning tick after it: the robot no longer
    idles up to ``step_s`` after every grasp and release, and after a release it is on its
    way before the person's reach for the object gets there."""
    detour_ratio: float = 0.0
    """The detour rules, off by default (0): the paper's robot waits only when no plan is
    feasible, and these rules reshape the figures. With a ratio r > 0, a plan detours
    when its acceleration integral (eq. 12 times the duration, with the junction to the
    current motion) exceeds r times the straight line's (at least ``J_FLOOR``); the loop
    then tries the move ``slow_down`` times slower and keeps the smoother of the two ok
    plans; if the kept plan still detours and the robot is moving, it yields instead:
    brakes to rest for one step, when braking is certified safe and smoother (a delay,
    like a wait), but not to a person who waits for the robot (``task_aware``: nothing
    to take, at rest), who will not pass."""
    slow_down: float = 1.5
    """Duration factor of the slower alternative to a detour (1: none)."""
    slower: float = 2.0
    """Where the move's plan fails (or fails as executed), plan the rest of the move to
    arrive ``slower`` times the nominal duration from the move's start state before
    braking (where that is later than the arrival planned), and commit that plan if it is
    ok and passes as executed (a move blocked step after step is slowed once to that
    pace, not compounded): the arm slows down ahead of a person it sees coming instead of braking
    when they arrive (a plan, not a rule that overrides one: the paper's robot waits only
    where no plan is feasible). The extra time counts as delay. 0: off."""
    min_move_s: float = 1.0
    """Shortest move, s."""
    max_time_s: float = 120.0
    """Give up after this much simulated time, s."""
    objects: str = "layout"
    """Object positions given to the predictor: "layout" (the arrangement it was trained
    on) or "current" (where the objects are now: at the pickups until delivered)."""

    def __post_init__(self):
        if self.step_s <= 0 or self.physics_dt <= 0 or self.physics_dt > self.step_s:
            raise ValueError("need 0 < physics_dt <= step_s.")
        if not 0 < self.delta < 1:
            raise ValueError(f"delta must lie in (0, 1), got {self.delta}.")
        if self.clear_m < 0:
            raise ValueError(f"clear_m must be >= 0, got {self.clear_m}.")
        if self.rest_m <= 0 or self.rest_s <= 0:
            raise ValueError(
                f"rest_m and rest_s must be positive, got {self.rest_m}, {self.rest_s}."
            )
        if self.objects not in ("layout", "current"):
            raise ValueError(f"objects must be 'layout' or 'current', got {self.objects!r}.")
        if self.detour_ratio < 0 or (0 < self.detour_ratio <= 1):
            raise ValueError(
                f"detour_ratio must be 0 (off) or > 1, got {self.detour_ratio}: a plan detours "
                "when its acceleration integral is that many times the straight line's."
            )
        if self.slower != 0 and self.slower <= 1:
            raise ValueError(f"slower must be 0 (off) or > 1, got {self.slower}.")
        if self.slow_down < 1:
            raise ValueError(
                f"slow_down must be >= 1 (1: no slower alternative), got {self.slow_down}."
            )


def run_episode(
    ws: Workspace,
    predictor,
    order: TaskOrder,
    *,
    subject: dict,
    scene=None,
    choose=None,
    behaviour: str = "normal",
    config: LoopConfig | None = None,
    seed: int = 0,
    progress: bool = False,
) -> Episode:
    """Run one episode of the table task in closed loop.

    Args:
      ws: the workspace (robot, pickups, targets, poses).
      predictor: a fitted ``IntentionPredictor`` on ``ws.task``'s actions (used for the
        prediction arm; the no-prediction arm uses it only for the MHD figure).
      order: the person's partial-order task.
      subject: the simulated person (``synthetic.draw_subject`` with an unseen seed).
      scene: an ``iamp_jax.sim.Scene`` for the ground truth (None: no contact checks);
        built with ``mode="position"``, its actuators execute the motion.
      choose: ``choose(progress_state, options) -> object id`` (the task policy; progress
        state = human counts then robot counts, as ``task.TaskModel``); default: the
        lowest id not yet fetched.
      behaviour: the person's behaviour ("normal", "blocking", "waving").
      config: ``LoopConfig``.
      seed: seeds the person's motion and the sensor.
      progress: show a progress bar over simulated time.

    Returns:
      ``Episode`` whose ``metrics`` is an ``EpisodeMetrics``: on the executed motion at
      ``smooth_dt``, eq. 12 (``smoothness``), the acceleration integral (in all and per
      delivery) and the share of it the top 1 % of the samples hold; the moving hand's
      MHD at the replanning steps and at every second sensed frame, beside holding still
      and constant velocity; prediction and planning times; completion, delay and the
      person's waiting; contacts, contact time and the closest approach (MuJoCo); the
      planning outcomes (ok, unsafe brakes, escapes, slowed moves, yields); compiles
      during the episode, the real-time factor, the tracking error, whether it finished,
      and the fetch and take orders.
    """
    cfg = config or LoopConfig()
    task = ws.task
    if len(predictor.action_names_) != len(task.ids):
        raise ValueError(
            f"the predictor knows {len(predictor.action_names_)} actions but the "
            f"{task.arrangement} workspace has {len(task.ids)} objects; train it on this "
            "arrangement (sim.train_predictor)."
        )
    person = SimulatedPerson(task, subject, order, behaviour=behaviour, seed=seed)
    sensor = KinectSensor(task, subject, seed=seed)
    spheres = spheres_fn(KINECT_UPPER_10)
    warm_up(ws, predictor, cfg, spheres)

    with _Compiles() as compiles:
        ctx = LoopContext.create(ws, predictor, person, sensor, scene, choose, cfg, spheres)
        return _run(ctx, compiles, progress)


def _run(ctx: LoopContext, compiles: _Compiles, progress: bool) -> Episode:
    """The episode's body (``run_episode`` documents it): from the arm at home, each step
    ``decide``s the robot's phase, plans it (``plan_step``) and ``execute``s it, until the
    person is done and the arm parked, or ``max_time_s``."""
    from tqdm.auto import tqdm

    cfg = ctx.config
    dt = cfg.step_s
    wall0 = time.perf_counter()
    state = LoopState.at_home(ctx.ws.q_home)
    if ctx.scene is not None:
        ctx.scene.set_robot(ctx.ws.q_home)
    bar = tqdm(total=int(cfg.max_time_s), unit="sim s", disable=not progress, leave=False)
    while state.t < cfg.max_time_s:
        dwell_check = decide(ctx, state)
        step = plan_step(ctx, state, dwell_check)
        parked = execute(ctx, state, step)
        state.t = state.t + dt
        bar.update(dt)
        done = ctx.person.completion_time()
        if done is not None and state.t >= done and parked:
            break
    bar.close()
    wall = time.perf_counter() - wall0
    n_compiles = compiles.count  # the metrics below compile their own small ops
    return _measure(ctx, state, wall, n_compiles)


def warm_up(ws: Workspace, predictor, config: LoopConfig, spheres=None) -> float:
    """Compile everything a step of ``config``'s arm runs, so that no step compiles.

    Runs the predictor's online path for every progress state, the planner, braking,
    ``verify`` (of the waypoints, and as executed: of the track's spline through them)
    and the straight line for the human obstacles the arm plans against (the
    held pose; with ``config.prediction`` and ``config.avoid`` also the prediction's
    mixture), and the flange positions. Returns the seconds it took.
    """
    t0 = time.perf_counter()
    spheres = spheres or spheres_fn(KINECT_UPPER_10)
    predictor.warm_up()
    pcfg, dt = config.planner, config.step_s
    n_p, n_f, fps = predictor.config_.features.n_p, predictor.config_.features.n_f, predictor.fps_
    J = KINECT_UPPER_10.n_joints
    obs = np.asarray(synthetic_pose(ws), np.float64)[None].repeat(n_p, 0)
    valid = np.ones((n_p, J), bool)
    rel = waypoint_grid(2.0, pcfg, config.window_s) + dt
    ja, jb, u, radii = (np.asarray(x) for x in KINECT_UPPER_10.sphere_weights())
    A = len(ws.task.ids)
    pred = predictor.predict(obs, np.zeros(A), valid=valid, objects=np.asarray(ws.targets))
    obstacles = [
        held_pose(obs[-1], config.hold_sigma, ja, jb, u, radii, len(rel)),
        sensed_pose(pred, ja, jb, u, radii, len(rel), config.hold_sigma),
    ]
    if config.prediction and config.avoid:
        obstacles.append(spheres(pred, jnp.asarray(rel, jnp.float32), pred.anchor))
    obstacles = [as_seen(hs, config) for hs in obstacles]  # without avoid: weight 0
    cv_forecast(obs[None].astype(np.float32), n_f, fps)
    q = np.asarray(ws.q_home)
    for hs in obstacles:
        prob = planner.PlanningProblem.create(
            ws.robot, q, ws.q_pick[0], times=rel - dt, boxes=ws.boxes, human=hs,
            delta=config.delta, warm=np.repeat(q[None], len(rel), 0),
        )  # fmt: skip
        res = _plan(prob, config=pcfg)
        fb = planner.brake(prob, pcfg)
        _verify(res.trajectory, prob, pcfg)
        _verify(jnp.asarray(np.asarray(_line(prob, pcfg)[0]), jnp.float32), prob, pcfg)
        _executes(Track(q), rel - dt, np.asarray(res.trajectory, np.float64), prob, pcfg)
        jax.block_until_ready(fb.trajectory)
    n = int(round(dt / config.physics_dt))
    jax.block_until_ready(_flanges(ws.robot, jnp.zeros((n, ws.robot.dof), jnp.float32)))
    return time.perf_counter() - t0
