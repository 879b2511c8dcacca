"""What an episode measures: the counts it keeps as it runs (``_Tally``) and, once it ends,
the ``Episode`` with its ``EpisodeMetrics`` (``_measure``), on the executed motion and the
ground truth of ``_stages.execute``."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .. import metrics
from ..human import KINECT_UPPER_10
from ._metrics import TOP_FRACTION, EpisodeMetrics
from ._obstacle import score_frames, score_hand
from ._records import Delivery, Fetch, HandPlot, HandScore, StepRecord

if TYPE_CHECKING:
    from ._phases import LoopContext, LoopState

__all__ = ["Episode"]


@dataclass
class Episode:
    """What one closed-loop episode measured (times in s, distances in m)."""

    metrics: EpisodeMetrics
    """The episode's figures (each field documents its own)."""
    times: np.ndarray
    """(N,) executed-trajectory sample times at ``smooth_dt``."""
    q: np.ndarray
    """(N, dof) executed joint angles."""
    steps: list[StepRecord] = field(default_factory=list)
    """Per step, its ``StepRecord``: the phase, the re-checks, the plan's outcome
    (``PlanOutcome``: status, bound, braking, escapes, ...), the prediction's hand
    record and its score against the truth (``hand_score``, None where no hand moves)."""
    fetches: list[Fetch] = field(default_factory=list)
    """Per finished robot fetch, its ``Fetch`` (progress state before and after, object,
    delay): one Q-learning step (``Fetch.transition``)."""
    deliveries: list[Delivery] = field(default_factory=list)
    """Per released object, its ``Delivery``: when the gripper let go, when the object
    was there for the person and when their hand closed on it."""
    contact_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Physics times with at least one robot-human contact."""
    min_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(M,) robot-human distance at each physics step."""
    human: np.ndarray | None = None
    """(N, J, 3) the person's true pose at ``times``."""
    hand_frames: list[HandScore] = field(default_factory=list)
    """The moving hand scored at every second sensed frame (``_obstacle.score_frames``),
    behind ``mhd_frames_cm``."""


@dataclass
class _Tally:
    """What an episode counts as it runs: planning outcomes, delay, timings and the ground
    truth at the physics rate."""

    plan_steps: int = 0
    """Steps that planned a move."""
    ok_steps: int = 0
    """Of them, those that committed a plan, a kept motion or a yield (not braking)."""
    unsafe: int = 0
    """Brakes not certified safe as executed (they break the bound)."""
    escapes: int = 0
    """Unsafe brakes replaced by a less risky motion."""
    slowed: int = 0
    """Moves slowed down (``LoopConfig.slower``, the detour rule)."""
    yields: int = 0
    """Steps the detour rule braked to let the person pass."""
    dwells_cut: int = 0
    """Dwells ended early by a failed re-check."""
    rechecks_failed: int = 0
    """Last-second re-checks of a move that broke the bound (then replanned)."""
    delay: float = 0.0
    """s, the steps that waited or yielded."""
    plan_ms: list = field(default_factory=list)
    """Per planning step, the planning wall time (with the detour rule's), ms."""
    pred_ms: list = field(default_factory=list)
    """Per prediction (plans and re-checks), its wall time, ms."""
    contact_t: list = field(default_factory=list)
    """Physics times with a robot-human contact."""
    dist_t: list = field(default_factory=list)
    """Robot-human distance at each physics step, m."""


def _measure(ctx: LoopContext, state: LoopState, wall: float, n_compiles: int) -> Episode:
    """The ``Episode`` of a finished run: the executed motion (the committed track, or
    what MuJoCo executed at the physics rate in position mode) sampled at ``smooth_dt``,
    and its ``EpisodeMetrics``, with the moving hand scored at every second sensed frame
    (``score_frames``).

    Args:
      ctx: the episode's context.
      state: its state once the loop ended (``state.t`` the end time, s); its step and
        delivery records get their scores here.
      wall: the wall-clock time the loop took, s.
      n_compiles: the backend compiles during the loop.
    """
    cfg, robot, person, n_f, fps = ctx.config, ctx.ws.robot, ctx.person, ctx.n_f, ctx.fps
    track, tally, steps, t = state.track, state.tally, state.steps, state.t
    handover, fetches = state.handover, state.fetches
    all_fetched = len(state.fetched) == len(ctx.ids)
    executed = (np.asarray(state.q_phys), np.asarray(state.t_phys)) if ctx.position else None
    frames = _frames(ctx, state)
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
    steps = [_scored(s, person, n_f, fps, hand_j) for s in steps]
    hands = [s.hand_score for s in steps if s.hand_score is not None]

    def mhd(key, scores=hands):
        vals = [getattr(h, key) for h in scores]
        return 100 * float(np.mean(vals)) if vals else float("nan")

    def rms(key, scores):
        vals = [getattr(h, key) for h in scores]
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
        fetch_order=tuple(int(f.action) for f in fetches),
        person_order=tuple(int(a) for a in person.done_actions),
    )
    last = (person.n_frames - 2) / fps
    human = np.stack([person.pose(min(x, last)) for x in sample_t])
    deliveries = [replace(d, grasped_s=person.grasp_time(d.obj)) for d in handover.values()]
    return Episode(
        metrics=m, times=sample_t, q=q_exec, steps=steps, fetches=list(fetches),
        deliveries=deliveries, contact_times=contact_t, min_distance=dist_t,
        human=human, hand_frames=frames,
    )  # fmt: skip


def _scored(step: StepRecord, person, n_f: int, fps: float, hand_j: int) -> StepRecord:
    """``step`` with its hand record scored against the truth (``score_hand``) and, where
    its horizon falls within the episode, the right hand there (``HandPlot``)."""
    rec = step.hand
    if rec is None:
        return step
    plot = None
    if rec.k + n_f < person.n_frames:
        plot = HandPlot(
            t=(rec.k + n_f) / fps, mean=rec.mean[-1, hand_j], sd=rec.sd[-1, hand_j],
            truth=person.frame_pose(rec.k + n_f)[hand_j],
        )  # fmt: skip
    return replace(step, hand_score=score_hand(person, rec, n_f), hand_plot=plot)


def _frames(ctx: LoopContext, state: LoopState) -> list[HandScore]:
    """``score_frames`` of the episode: each prediction window scored with the objects the
    latest prediction at or before its frame was given (none: no prediction was made)."""
    recs = [s.hand for s in state.steps if s.hand is not None]
    rec_k = np.array([r.k for r in recs], np.int64)

    def objects_at(k):  # the objects the latest prediction at or before frame k was given
        return recs[max(int(np.searchsorted(rec_k, k, side="right")) - 1, 0)].objects

    if not recs:
        return []
    return score_frames(
        ctx.predictor, ctx.person, state.obs_buf, state.valid_buf, ctx.n_p, ctx.n_f, ctx.fps,
        objects_at,
    )  # fmt: skip
