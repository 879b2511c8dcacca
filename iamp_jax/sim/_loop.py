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

The person as each plan sees them (prediction or held pose) is ``_obstacle``; the move
timing and the detour measure are ``_timing``; here are the settings, the step itself
(``_run``, with the detour rule ``_detour_rule``) and the measurement (``_measure``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import metrics, planner
from ..human import KINECT_UPPER_10
from ..planner import CostWeights
from ..task import TaskOrder
from ._metrics import TOP_FRACTION, EpisodeMetrics
from ._obstacle import (
    as_seen,
    cv_forecast,
    held_pose,
    human_obstacle,
    score_frames,
    score_hand,
    sensed_pose,
    spheres_fn,
    synthetic_pose,
)
from ._person import KinectSensor, SimulatedPerson
from ._timing import J_FLOOR, accel_integral, nominal_duration, retimed, waypoint_grid
from ._track import Track
from ._workspace import Workspace

__all__ = ["LoopConfig", "Episode", "Move", "Dwell", "Phase", "MoveQuery", "run_episode", "warm_up"]

RECHECK_MIN_S = 0.1
"""s: a move whose committed track ends sooner than this after the next step's start is
not re-checked in its last second (the dwell's re-check takes over at arrival)."""

_plan = jax.jit(planner.plan, static_argnames="config")
_verify = jax.jit(planner.verify, static_argnames="config")
_line = jax.jit(planner.initial_trajectories, static_argnames="config")


def _executes(track: Track, times, path, prob, pcfg) -> planner.Verification:
    """``verify`` of waypoints ``path`` (T, dof) at ``times`` (T,) as ``track`` would
    execute them (``Track.spline``: the quintic from its state at ``times[0]``)."""
    motion = track.spline(times, path).motion()
    return _verify(jnp.asarray(path, jnp.float32), prob, pcfg, executed=motion)


TRACK_AHEAD_S = 1.0
"""How far ahead each step records the committed track's flange path
(``Episode.steps[i]["track_flange"]``), s."""


@jax.jit
def _flanges(robot, q):
    return jax.vmap(robot.flange)(q)[:, :3, 3]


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
    weights: CostWeights = field(default_factory=lambda: CostWeights(acceleration=5e-2, static=1e4))
    """Cost weights of every plan (traced: changing them does not recompile). The
    acceleration weight is 50x the planner's default: eq. 12 is the loop's figure of
    merit."""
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
    grasp_s: float = 0.5
    """Dwell at pick and at place, s."""
    recheck: bool = True
    """Re-check the committed motion against every new prediction where the loop used
    not to plan: in a move's last second (shorter than two steps, so not replanned), the
    committed track is checked as executed (``verify`` of the spline through its own
    samples, which is then committed, so the executed motion is the checked one) and
    replanned, from its state then, when it breaks the bound; in a dwell (grasp,
    release), holding the pose is checked over the window, and where it breaks the bound
    the dwell ends at once and the next move is planned (a person crossing the target
    meets a robot that leaves, not one that holds). False: the earlier loop, which never
    looked in those moments."""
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
        if self.slow_down < 1:
            raise ValueError(
                f"slow_down must be >= 1 (1: no slower alternative), got {self.slow_down}."
            )


@dataclass(slots=True)
class Move:
    """A phase of the robot's task: move to ``goal``. The loop sets its timing as it plans."""

    goal: np.ndarray
    """(dof,) joint angles to reach, rad."""
    obj: int | None
    """The object fetched (None: going home)."""
    what: str
    """"pick", "place" or "home"."""
    start: float = float("nan")
    """When the move starts, s."""
    end: float = float("nan")
    """When it arrives (moved later by replanning and braking), s."""
    planned: bool = False
    """Whether a plan of it has been committed."""


@dataclass(slots=True)
class Dwell:
    """A phase of the robot's task: hold the pose for ``s`` (grasp or release)."""

    s: float
    """How long, s."""
    obj: int
    """The object grasped or released."""
    what: str
    """"grasp" or "release"."""
    until: float = float("nan")
    """When it ends (set as it starts; cut short by a failed re-check), s."""


class MoveQuery(NamedTuple):
    """A move to plan, or to re-check, from the robot's state at its start."""

    start: float
    """When the move starts, s."""
    q: np.ndarray
    """(dof,) joint angles then, rad."""
    qd: np.ndarray
    """(dof,) joint velocities then, rad / s."""
    goal: np.ndarray
    """(dof,) where it ends, rad."""
    objects: np.ndarray
    """(n_objects, 3) object positions given to the predictor, m."""
    frame: int
    """The last sensed frame the prediction uses."""
    seed: int
    """The planner's seed (the step's index)."""


Phase = Move | Dwell
"""What the robot does: the queue of a fetch is Move, Dwell, Move, Dwell."""


@dataclass
class Episode:
    """What one closed-loop episode measured (times in s, distances in m)."""

    metrics: EpisodeMetrics
    """The episode's figures (each field documents its own)."""
    times: np.ndarray
    """(N,) executed-trajectory sample times at ``smooth_dt``."""
    q: np.ndarray
    """(N, dof) executed joint angles."""
    steps: list = field(default_factory=list)
    """Per replanning step: time, status, bound, planning and prediction ms, hand
    prediction (mean and sd of the moving hand over the horizon) and the truth, and its
    MHD (``hand_score``, None where no hand moves); for a
    step that planned, ``braking`` (no plan was ok), ``escape`` (braking broke the bound
    too, so the least risky plan ran instead), ``kept`` (the committed motion or the
    straight line still passed) and ``duration`` (the planned move's remaining time, s)."""
    fetches: list = field(default_factory=list)
    """Per robot fetch: progress state before, object id, delay, progress state after."""
    deliveries: list = field(default_factory=list)
    """Per delivered object: ``obj``, ``released_s`` (the gripper lets go),
    ``delivered_s`` (it has moved ``clear_m`` away; missing if it never did) and
    ``grasped_s`` (the person's hand closes on it; None if they never took it)."""
    contact_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Physics times with at least one robot-human contact."""
    min_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(M,) robot-human distance at each physics step."""
    human: np.ndarray | None = None
    """(N, J, 3) the person's true pose at ``times``."""
    hand_frames: list = field(default_factory=list)
    """The moving hand scored at every second sensed frame (``_obstacle.score_frames``:
    ``k``, ``joint``, ``mhd``, ``mhd_cv``, ``mhd_hold``, m), behind ``mhd_frames_cm``."""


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
    n_p = predictor.config_.features.n_p
    n_f = predictor.config_.features.n_f
    fps = float(task.fps)
    spheres = spheres_fn(KINECT_UPPER_10)
    warm_up(ws, predictor, cfg, spheres)

    with _Compiles() as compiles:
        return _run(
            ws, predictor, person, sensor, scene, choose, cfg, spheres, n_p, n_f, fps, compiles,
            progress,
        )  # fmt: skip


def _run(ws, predictor, person, sensor, scene, choose, cfg, spheres, n_p, n_f, fps, compiles,
         progress):  # fmt: skip
    """The episode's body (``run_episode`` documents it)."""
    from tqdm.auto import tqdm

    pcfg, task = cfg.planner, ws.task
    ids = list(task.ids)
    A = len(ids)
    ja, jb, u, radii = (np.asarray(x) for x in KINECT_UPPER_10.sphere_weights())
    dt = cfg.step_s

    wall0 = time.perf_counter()
    robot = ws.robot
    track = Track(ws.q_home, 0.0)
    obs_buf, valid_buf = [], []
    released: dict[int, np.ndarray] = {}  # object id -> flange position at its release
    delivered: set[int] = set()  # released, and the gripper has moved clear_m away
    handover: dict[int, dict] = {}
    fetched: list[int] = []
    attached = None
    events: list[tuple[float, str, int]] = []
    phase, queue = None, []
    move_from = 0.0  # when the last dwell ends: the next move starts then
    steps, fetches = [], []
    tally = _Tally()
    objects_layout = np.asarray(ws.targets, np.float32)
    bin_pos = {a: person.bin_position(a) for a in ids}
    fetch_rec = None
    position = scene is not None and scene.mode == "position"
    if scene is not None:
        scene.set_robot(ws.q_home)
    n_sub = max(1, int(round(cfg.physics_dt / scene.model.opt.timestep))) if position else 0
    q_phys, t_phys = [ws.q_home.astype(np.float64)], [0.0]  # executed motion (position mode)
    bar = tqdm(total=int(cfg.max_time_s), unit="sim s", disable=not progress, leave=False)
    t = 0.0
    k_sensed = -1

    def progress_state(at):
        human = person.progress(at)
        robot_counts = np.array([1 if a in fetched else 0 for a in ids])
        return tuple(int(x) for x in np.concatenate([human, robot_counts]))

    def predict(move, end, warm_path):
        """The person at the move's waypoint times, as its planning problem.

        move: the ``MoveQuery``; end: when it arrives, s; warm_path: ``times -> (T, dof)``
        warm start, or None. Returns (times, problem, warm start, prediction ms, hand
        record)."""
        t_s, q1, qd1, goal, objects, k_obs, seed = move
        # eq. 6's window: within the prediction's horizon, and at least the executed step
        horizon = max(min(cfg.window_s, k_obs / fps + n_f / fps - t_s), cfg.step_s)
        times = t_s + waypoint_grid(end - t_s, pcfg, horizon)
        hs, ms, hand = human_obstacle(
            predictor, cfg, obs_buf, valid_buf, n_p, n_f, fps, person, k_obs, objects,
            spheres, times - k_obs / fps, ja, jb, u, radii, delivered,
        )  # fmt: skip
        warm = None if warm_path is None else warm_path(times)
        prob = planner.PlanningProblem.create(
            robot, q1, goal, times=times - t_s, qd_start=qd1, boxes=ws.boxes, human=hs,
            delta=cfg.delta, seed=seed, warm=warm, weights=cfg.weights,
        )  # fmt: skip
        return times, prob, warm, ms, hand

    def solve(move, end, warm_path):
        """``predict``, then plan the move from its start state: (times, problem, plan,
        warm start, prediction ms, hand record, planning ms)."""
        times, prob, warm, ms, hand = predict(move, end, warm_path)
        t0 = time.perf_counter()
        res = jax.block_until_ready(_plan(prob, config=pcfg))
        return times, prob, res, warm, ms, hand, 1e3 * (time.perf_counter() - t0)

    def recheck(move, end):
        """The committed track from the move's start to ``end`` (holding after its last
        waypoint), checked as executed against the latest prediction (``LoopConfig.recheck``):
        (verification, times, its waypoints there, prediction ms, hand record)."""
        times, prob, warm, ms, hand = predict(move, end, track)
        return _executes(track, times, warm, prob, pcfg), times, warm, ms, hand

    def object_positions(at, q_at=None):
        pos = np.asarray(ws.pickups, np.float64).copy()
        held = person.held_objects(at)
        taken = person.taken(at)
        for i, a in enumerate(ids):
            if a in taken:
                pos[i] = bin_pos[a]
            elif a in held:
                pos[i] = held[a]
            elif a in released:
                pos[i] = ws.targets[i]
        return pos

    def objects_now():
        if cfg.objects == "layout":
            return objects_layout
        return np.asarray(object_positions(t), np.float32)

    while t < cfg.max_time_s:
        t_next = t + dt
        dwell_check = None  # this step's re-check of a dwell (``LoopConfig.recheck``)
        # ---- decide what the robot does from t_next on ------------------------------
        while True:
            if phase is None:
                if queue:
                    phase = queue.pop(0)
                    if isinstance(phase, Move):
                        start = max(t_next, move_from) if cfg.start_after_dwell else t_next
                        phase.start = start
                        phase.end = start + nominal_duration(
                            ws, track(start), phase.goal, cfg.min_move_s
                        )
                        phase.planned = False
                    continue
                options = [a for a in ids if a not in fetched and a not in (fetch_rec or {})]
                if fetch_rec is not None:
                    fetch_rec["after"] = progress_state(t_next)
                    fetches.append(fetch_rec)
                    fetch_rec = None
                if options:
                    p = progress_state(t_next)
                    a = min(options) if choose is None else int(choose(p, options))
                    if a not in options:
                        raise ValueError(f"the task policy chose {a}, not one of {options}.")
                    i = ids.index(a)
                    fetch_rec = dict(state=p, action=a, delay=0.0, start=t_next)
                    queue = [
                        Move(goal=ws.q_pick[i], obj=a, what="pick"),
                        Dwell(s=cfg.grasp_s, obj=a, what="grasp"),
                        Move(goal=ws.q_place[i], obj=a, what="place"),
                        Dwell(s=cfg.grasp_s, obj=a, what="release"),
                    ]
                    continue
                if np.max(np.abs(track(t_next) - ws.q_home)) > 1e-3:
                    queue = [Move(goal=ws.q_home, obj=None, what="home")]
                    continue
                break
            if isinstance(phase, Move):
                if phase.planned and phase.end <= t_next + 1e-9:
                    nxt = queue[0] if queue else None
                    if isinstance(nxt, Dwell):
                        queue.pop(0)
                        nxt.until = phase.end + nxt.s
                        events.append((phase.end, nxt.what, nxt.obj))
                        phase = nxt
                    else:
                        phase = None
                    continue
                break
            if isinstance(phase, Dwell):
                # with start_after_dwell, a dwell that ends within the next step hands over
                # now: the next move is planned to start at its end
                ends = t_next + dt - 1e-9 if cfg.start_after_dwell else t_next + 1e-9
                if phase.until <= ends:
                    if phase.what == "release":
                        fetched.append(phase.obj)
                    move_from = phase.until
                    phase = None
                    continue
                if cfg.recheck and k_sensed >= 0 and dwell_check is None:
                    # the held pose against the latest prediction: where holding breaks
                    # the bound, the dwell ends now and the next move is planned at once
                    q = track(t_next)
                    rest = np.zeros_like(q)
                    move = MoveQuery(t_next, q, rest, q, objects_now(), k_sensed, len(steps))
                    chk, *_, ms, _ = recheck(move, t_next + cfg.min_move_s)
                    ok = bool(chk.feasible)
                    dwell_check = dict(ok=ok, bound=float(chk.max_bound), what=phase.what)
                    tally.pred_ms.append(ms)
                    if not ok:
                        tally.dwells_cut += 1
                        phase.until = t_next
                        continue
                break
        # ---- sense, predict and plan the move ------------------------------------------
        step = dict(t=t, status=None, what=None if phase is None else phase.what)
        if dwell_check is not None:
            step["dwell"] = dwell_check
        if isinstance(phase, Move) and k_sensed >= 0:
            t_s = t_next if phase.planned else max(t_next, phase.start)  # plan start
            q1 = track(t_s)
            qd1 = track.velocity(t_s) if phase.planned else np.zeros_like(q1)
            remaining = phase.end - t_s
            objects = objects_now()
            checked = None
            if (
                cfg.recheck and phase.planned and remaining < 2 * dt
                and track.end - t_s >= RECHECK_MIN_S
            ):  # fmt: skip
                # the last second: the committed motion against the latest prediction,
                # re-committed as checked (the spline through its own samples), or replanned
                move = MoveQuery(t_s, q1, qd1, phase.goal, objects, k_sensed, len(steps))
                chk, times, warm, ms, hand = recheck(move, track.end)
                tally.pred_ms.append(ms)
                checked = dict(ok=bool(chk.feasible), bound=float(chk.max_bound))
                if checked["ok"]:
                    track.commit(times, warm)
                else:
                    tally.rechecks_failed += 1
                step.update(recheck=checked, hand=hand, predict_ms=ms)
            if not phase.planned or remaining >= 2 * dt or (checked and not checked["ok"]):
                at_rest = not np.any(np.abs(qd1) > 1e-6)
                floor = cfg.min_move_s if at_rest else 2 * dt
                end = max(phase.end, t_s + nominal_duration(ws, q1, phase.goal, floor))
                phase.end = end
                move = MoveQuery(t_s, q1, qd1, phase.goal, objects, k_sensed, len(steps))
                times, prob, res, warm, ms, hand, p_ms = solve(
                    move, end, track if phase.planned else None
                )
                tally.pred_ms.append(ms)
                yielded = detour = None
                if cfg.detour_ratio > 0 and bool(res.ok):
                    t0 = time.perf_counter()
                    (times, prob, res, warm), end, detour, yielded = _detour_rule(
                        cfg, solve, move, (times, prob, res, warm), end, at_rest, tally,
                        waiting=bool(hand and hand.get("waiting")),
                    )  # fmt: skip
                    phase.end = end
                    p_ms += 1e3 * (time.perf_counter() - t0)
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
                    why = dict(limits=bool(chk.limits_ok), bound=float(chk.max_bound),
                               clearance=float(chk.clearance))  # fmt: skip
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
                    tally.delay += dt
                    if fetch_rec is not None:
                        fetch_rec["delay"] += dt
                    phase.end = end + dt
                elif ran_ok or kept is not None:
                    tally.ok_steps += 1
                    track.commit(times, traj if ran_ok else kept)
                else:
                    tally.delay += dt
                    if fetch_rec is not None:
                        fetch_rec["delay"] += dt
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
                step.update(
                    status=int(res.status), bound=float(res.max_bound), plan_ms=tally.plan_ms[-1],
                    predict_ms=ms, hand=hand, braking=not ran_ok and kept is None,
                    refused=bool(res.ok) and not ran_ok,
                    kept=kept is not None, escape=escape, duration=float(end - t_s),
                    why=why, start=float(t_s), detour=detour, yielded=yielded is not None,
                )  # fmt: skip
        # ---- execute [t, t_next] with MuJoCo ground truth ------------------------------
        phys = t + cfg.physics_dt * (np.arange(int(round(dt / cfg.physics_dt))) + 1)
        # the committed track's flange over the next TRACK_AHEAD_S (the demo's GIF draws it;
        # sampled at the physics steps' count, so no new program is compiled)
        ahead = t_next + np.linspace(0.0, TRACK_AHEAD_S, phys.size)
        step["track_flange"] = np.asarray(_flanges(robot, track(ahead).astype(np.float32)))[::5]
        steps.append(step)
        qs = track(phys)
        qds = np.stack([track.velocity(x) for x in phys]) if position else None
        flanges = np.asarray(_flanges(robot, qs.astype(np.float32)))
        delivering = isinstance(phase, Move) and phase.what == "place"
        goal = ws.targets[ids.index(phase.obj)] if delivering else None
        # every object fetched and the arm at rest at home: nothing will move near the
        # last release again, though home may lie within clear_m of it
        parked = phase is None and not queue and len(fetched) == A
        for n, tau in enumerate(phys):
            for ev in [e for e in events if e[0] <= tau + 1e-9]:
                events.remove(ev)
                if ev[1] == "grasp":
                    attached = ev[2]
                elif ev[1] == "release":
                    attached = None
                    released[ev[2]] = flanges[n]
                    handover[ev[2]] = dict(obj=int(ev[2]), released_s=float(tau))
            for a, at in released.items():
                away = np.linalg.norm(flanges[n] - at) >= cfg.clear_m - 1e-9
                if a not in delivered and (away or parked):
                    delivered.add(a)
                    handover[a]["delivered_s"] = float(tau)
            person.advance(
                tau, delivered, robot_delivering=delivering, robot_goal=goal, robot_at=flanges[n]
            )
            while (k_sensed + 1) / fps <= tau + 1e-9:
                k_sensed += 1
                o, v = sensor.sense(person.frame_pose(k_sensed))
                obs_buf.append(o)
                valid_buf.append(v)
            if scene is not None:
                pos = object_positions(tau)
                if attached is not None:
                    pos[ids.index(attached)] = flanges[n] - np.array([0, 0, ws.approach - 0.025])
                scene.set_human(person.pose(tau))
                scene.set_objects(pos)
                if position:  # the actuators track the committed track
                    q_phys.append(scene.step_to(qs[n], n_sub, qd_target=qds[n]))
                    t_phys.append(tau)
                    scene.forward()
                else:
                    scene.set_robot(qs[n])
                    scene.forward()
                c = scene.contacts()
                if c.n_human > 0:
                    tally.contact_t.append(tau)
                tally.dist_t.append(float(scene.min_distance().distance))
        t = t_next
        bar.update(dt)
        done = person.completion_time()
        if done is not None and t >= done and parked:
            break
    bar.close()
    wall = time.perf_counter() - wall0
    n_compiles = compiles.count  # the metrics below compile their own small ops
    executed = (np.asarray(q_phys), np.asarray(t_phys)) if position else None
    recs = [s["hand"] for s in steps if s.get("hand") is not None]
    rec_k = np.array([r["k"] for r in recs], np.int64)

    def objects_at(k):  # the objects the latest prediction at or before frame k was given
        return recs[max(int(np.searchsorted(rec_k, k, side="right")) - 1, 0)]["objects"]

    frames = (
        score_frames(predictor, person, obs_buf, valid_buf, n_p, n_f, fps, objects_at)
        if recs
        else []
    )
    return _measure(
        cfg, robot, person, track, executed, tally, steps, fetches, handover, len(fetched) == A,
        t, wall, n_compiles, n_f, fps, frames,
    )  # fmt: skip


def _detour_rule(cfg, solve, move, plan, end, at_rest, tally, waiting=False):
    """``LoopConfig.detour_ratio`` on an ok plan: measure it against the straight line;
    if it detours, plan the move ``slow_down`` times slower and keep the smoother ok
    plan; if the kept one still detours, the robot is moving and the person is not
    waiting for it, brake instead when braking is certified safe and smoother.

    Args:
      cfg: the ``LoopConfig``.
      solve: ``solve(move, end, warm_path) -> (times, prob, res, warm, ...)`` (``_run``).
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


@dataclass
class _Tally:
    """What an episode counts as it runs: planning outcomes, delay, timings and the ground
    truth at the physics rate."""

    plan_steps: int = 0
    ok_steps: int = 0
    unsafe: int = 0
    escapes: int = 0
    slowed: int = 0
    yields: int = 0
    dwells_cut: int = 0
    rechecks_failed: int = 0
    delay: float = 0.0
    """s, the steps that waited or yielded."""
    plan_ms: list = field(default_factory=list)
    pred_ms: list = field(default_factory=list)
    contact_t: list = field(default_factory=list)
    """Physics times with a robot-human contact."""
    dist_t: list = field(default_factory=list)
    """Robot-human distance at each physics step, m."""


def _measure(cfg, robot, person, track, executed, tally, steps, fetches, handover, all_fetched,
             t, wall, n_compiles, n_f, fps, frames) -> Episode:  # fmt: skip
    """The ``Episode`` of a finished run: the executed motion (the committed track, or
    MuJoCo's ``executed = (q, t)`` at the physics rate) sampled at ``smooth_dt``, and its
    ``EpisodeMetrics`` (``frames``: ``score_frames`` of the episode)."""
    sample_t = np.arange(0.0, t + 1e-9, cfg.smooth_dt)
    q_ref = track(sample_t)
    if executed is not None:  # the executed motion is MuJoCo's, sampled at smooth_dt
        q_phys, t_phys = executed
        q_exec = np.stack([np.interp(sample_t, t_phys, q_phys[:, j]) for j in range(robot.dof)], 1)
    else:
        q_exec = q_ref
    contact_t = np.asarray(tally.contact_t)
    dist_t = np.asarray(tally.dist_t)
    n_events = int(np.sum(np.diff(contact_t) > 1.5 * cfg.physics_dt) + 1) if contact_t.size else 0
    contact_steps = len({int(x // cfg.step_s) for x in contact_t})
    hand_j = KINECT_UPPER_10.joints.index("hand_right")
    for s in steps:
        rec = s.get("hand")
        if rec is not None and rec["k"] + n_f < person.n_frames:
            s["hand_plot"] = dict(
                t=(rec["k"] + n_f) / fps, mean=rec["mean"][-1, hand_j], sd=rec["sd"][-1, hand_j],
                truth=person.frame_pose(rec["k"] + n_f)[hand_j],
            )  # fmt: skip
    for s in steps:
        if s.get("hand") is not None:
            s["hand_score"] = score_hand(person, s["hand"], n_f)
    hands = [s["hand_score"] for s in steps if s.get("hand_score") is not None]

    def mhd(key, scores=hands):
        vals = [h[key] for h in scores if h.get(key) is not None]
        return 100 * float(np.mean(vals)) if vals else float("nan")

    def rms(key, scores):
        vals = [h[key] for h in scores if h.get(key) is not None]
        return 100 * float(np.sqrt(np.mean(np.square(vals)))) if vals else float("nan")

    pct = lambda x, q: float(np.percentile(x, q)) if len(x) else float("nan")  # noqa: E731
    acc = metrics.acceleration_profile(q_exec, sample_t)  # eq. 12's integrand, as executed
    n_released = len(handover)
    m = EpisodeMetrics(
        smoothness=acc.mean(),
        accel_integral=acc.integral(),
        accel_per_delivery=acc.integral() / n_released if n_released else float("nan"),
        top1_share=acc.top_share(TOP_FRACTION),
        mhd_cm=mhd("mhd"),
        mhd_hold_cm=mhd("mhd_hold"),
        mhd_cv_cm=mhd("mhd_cv"),
        mhd_windows=len(hands),
        mhd_frames_cm=mhd("mhd", frames),
        mhd_frames_cv_cm=mhd("mhd_cv", frames),
        mhd_frames_hold_cm=mhd("mhd_hold", frames),
        mhd_frames_windows=len(frames),
        hand_sd_end_cm=rms("sd_end", frames),
        hand_err_end_cm=rms("err_end", frames),
        predict_ms_p50=pct(tally.pred_ms[1:], 50),
        predict_ms_p99=pct(tally.pred_ms[1:], 99),
        plan_ms_p50=pct(tally.plan_ms[1:], 50),
        plan_ms_p99=pct(tally.plan_ms[1:], 99),
        completion_s=float(t),
        human_done_s=float(person.completion_time() or float("nan")),
        delay_s=float(tally.delay),
        human_wait_s=float(person.waiting_s),
        contacts=n_events,
        contact_s=float(contact_t.size * cfg.physics_dt),
        contact_step_fraction=contact_steps / max(len(steps), 1),
        min_distance_m=float(dist_t.min()) if dist_t.size else float("nan"),
        ok_fraction=tally.ok_steps / max(tally.plan_steps, 1),
        plan_steps=tally.plan_steps,
        unsafe_brakes=tally.unsafe,
        escapes=tally.escapes,
        slowed=tally.slowed,
        yields=tally.yields,
        rechecks_failed=tally.rechecks_failed,
        dwells_cut=tally.dwells_cut,
        compiles=int(n_compiles),
        realtime_factor=float(t / wall) if wall > 0 else float("nan"),
        tracking_error_rad=float(np.max(np.abs(q_exec - q_ref))),
        finished=bool(person.completion_time() is not None and all_fetched),
        fetch_order=tuple(int(f["action"]) for f in fetches),
        person_order=tuple(int(a) for a in person.done_actions),
    )
    last = (person.n_frames - 2) / fps
    human = np.stack([person.pose(min(x, last)) for x in sample_t])
    for rec in handover.values():
        rec["grasped_s"] = person.grasp_time(rec["obj"])
    return Episode(
        metrics=m, times=sample_t, q=q_exec, steps=steps, fetches=fetches,
        deliveries=list(handover.values()), contact_times=contact_t, min_distance=dist_t,
        human=human, hand_frames=frames,
    )  # fmt: skip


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
