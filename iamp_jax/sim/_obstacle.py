"""The person as each plan sees them: the predictor's mixture as body-sphere Gaussians,
or the current sensed pose held still (the no-prediction arm, a waiting person, a joint
untracked over the whole window), with the hand record the MHD figures are scored on;
and the small tests of the sensed window (gaps, rest, which actions can be under way)."""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from .. import metrics, planner
from ..human import KINECT_UPPER_10, synthetic
from ..predict import constant_velocity
from ._records import HandRecord, HandScore
from ._workspace import Workspace

if TYPE_CHECKING:
    from ._phases import LoopContext, LoopState

__all__ = [
    "as_seen",
    "at_rest",
    "available_actions",
    "cv_forecast",
    "fill_gaps",
    "hand_record",
    "held_pose",
    "human_obstacle",
    "recent_frames",
    "score_frames",
    "score_hand",
    "sensed_pose",
    "spheres_fn",
    "synthetic_pose",
]


REST_MIN_FRAMES = 3
"""The fewest sensed frames the rest test looks at (its 3-frame smoothing needs them):
just after a take ends, the window since its end is that short."""

cv_forecast = jax.jit(constant_velocity, static_argnums=(1, 2))
"""``predict.constant_velocity`` as one program (the hand record's baseline, every step)."""


def spheres_fn(skeleton):
    """A jitted ``fn(prediction, times (T,), current (J, 3)) -> HumanSpheres``: the
    prediction's mixture as ``skeleton``'s body-sphere Gaussians (``planner.human_spheres``)."""

    @jax.jit
    def fn(pred, times, current):
        return planner.human_spheres(pred, skeleton, times, current=current)

    return fn


def human_obstacle(
    ctx: LoopContext, state: LoopState, k_obs: int, objects, rel_times
) -> tuple[planner.HumanSpheres, float, HandRecord | None]:
    """The person as one plan sees them: their sphere Gaussians, the prediction time (ms)
    and the hand record.

    The last ``ctx.n_p`` sensed frames up to frame ``k_obs`` (``state.obs_buf`` /
    ``valid_buf``, gaps filled) go to ``ctx.predictor.predict`` with the person's progress
    and the ``objects`` (n_objects, 3) positions; the prediction arm
    (``LoopConfig.prediction``) plans against its mixture at ``rel_times`` (T,) s after
    that frame (``ctx.spheres``), unless the task says the person can only be waiting
    (``LoopConfig.task_aware``: nothing in ``state.delivered`` left to take, and at
    rest), when it holds the current pose with its sensing variance as the no-prediction
    arm always does (``sensed_pose``, on the skeleton's ``ctx.sphere_weights``). Without
    ``LoopConfig.avoid`` the held pose gets weight 0: the plan sees no one. The record
    (None when a joint was untracked over the whole window) holds the mixture's mean and
    sd, constant velocity and the held pose over the n_f frames (``hand_record``), for the
    MHD figures, and the object positions the prediction was given."""
    cfg, person, predictor = ctx.config, ctx.person, ctx.predictor
    n_p, n_f, fps = ctx.n_p, ctx.n_f, ctx.fps
    obs_buf, valid_buf, delivered = state.obs_buf, state.valid_buf, state.delivered
    ja, jb, u, radii = ctx.sphere_weights
    t0 = time.perf_counter()
    obs, valid = recent_frames(obs_buf, valid_buf, k_obs, n_p)
    if len(obs) < n_p:  # pad the start of the episode with its first frame
        pad = n_p - len(obs)
        obs = np.concatenate([np.repeat(obs[:1], pad, 0), obs])
        valid = np.concatenate([np.repeat(valid[:1], pad, 0), valid])
    filled = fill_gaps(obs, valid)
    T = len(rel_times)
    if filled is None:  # a joint untracked over the whole window: hold the last seen pose
        seen = np.asarray(valid_buf).any(0)
        last = fill_gaps(np.asarray(obs_buf), np.asarray(valid_buf)) if seen.all() else None
        pose = last[-1] if last is not None else person.frame_pose(0)
        age = n_p / fps
        hs = held_pose(pose, cfg.hold_sigma + 1.0 * age, ja, jb, u, radii, T)
        return as_seen(hs, cfg), 1e3 * (time.perf_counter() - t0), None
    progress = person.progress(k_obs / fps)
    available = (
        available_actions(person.ids, delivered, progress, person.order)
        if cfg.task_aware else None
    )  # fmt: skip
    waiting = False
    if available is not None and not available.any():
        # at rest over the last rest_s, or since the last take ended (a take ends at rest)
        n = int(round(cfg.rest_s * fps))
        n = max(min(n, k_obs - person.last_done_frame(k_obs) + 1), REST_MIN_FRAMES)
        recent = fill_gaps(*recent_frames(obs_buf, valid_buf, k_obs, n))
        waiting = at_rest(filled if recent is None else recent, cfg.rest_m)
    use = available if cfg.condition_on_task and available is not None and available.any() else None
    pred = predictor.predict(obs, progress, valid=valid, objects=objects, available=use)
    if cfg.prediction and cfg.avoid and not waiting:
        hs = ctx.spheres(pred, jnp.asarray(rel_times, jnp.float32), pred.anchor)
    else:  # no prediction, or nothing the person could take (they wait), or no avoidance
        hs = sensed_pose(pred, ja, jb, u, radii, T, cfg.hold_sigma)
    hs = jax.block_until_ready(as_seen(hs, cfg))
    ms = 1e3 * (time.perf_counter() - t0)
    record = hand_record(pred, filled, k_obs, n_f, fps, waiting=waiting, objects=objects)
    return hs, ms, record


def hand_record(pred, filled, k, n_f, fps, waiting=False, objects=None) -> HandRecord:
    """What the MHD figures score of one prediction made at sensed frame ``k`` from the
    gap-filled window ``filled`` (n_p, J, 3): the eq. 4 mixture's mean and sd (n_f, J, 3),
    constant velocity over the same frames, the pose held still, and per action
    hypothesis its weight (A,) and the hands' mean and sd (A, n_f, 2, 3; right, left);
    ``waiting`` and ``objects`` (n_objects, 3) as the plan used them."""
    proba = np.asarray(pred.action_proba)[:, None, None, None]
    means, var = np.asarray(pred.mean), np.asarray(pred.var)
    mean = np.sum(proba * means, 0)
    mix_var = np.sum(proba * (var + means**2), 0) - mean**2  # eq. 4's mixture variance
    cv = np.asarray(cv_forecast(filled[None].astype(np.float32), n_f, fps))[0]
    hands = [KINECT_UPPER_10.joints.index(n) for n in ("hand_right", "hand_left")]
    return HandRecord(
        k=int(k), mean=mean, sd=np.sqrt(np.maximum(mix_var, 0)), cv=cv, hold=filled[-1],
        proba=proba[:, 0, 0, 0], hands_mean=means[:, :, hands],
        hands_sd=np.sqrt(np.maximum(var[:, :, hands], 0)), waiting=bool(waiting),
        objects=None if objects is None else np.asarray(objects),
    )  # fmt: skip


def score_frames(predictor, person, obs_buf, valid_buf, n_p, n_f, fps, objects_at, step=2):
    """``score_hand`` at every ``step``-th sensed frame of an episode, not only where the
    loop replanned: the predictor on the last ``n_p`` sensed frames, with the person's
    progress then and ``objects_at(k)`` (A, 3), scored on the frames whose hand moves.
    Replanning steps fall where the robot's moves put them, which need not sample the
    person's motion evenly; this does. The predictions are not conditioned on the task
    (``LoopConfig.condition_on_task`` shapes the steps' only). Returns the
    ``HandScore`` of each."""
    out = []
    for k in range(n_p - 1, len(obs_buf), step):
        if k + n_f >= person.n_frames:
            break
        obs, valid = recent_frames(obs_buf, valid_buf, k, n_p)
        filled = fill_gaps(obs, valid)
        if filled is None or person.moving_hand(k, n_f) is None:
            continue
        pred = predictor.predict(obs, person.progress(k / fps), valid=valid, objects=objects_at(k))
        out.append(score_hand(person, hand_record(pred, filled, k, n_f, fps), n_f))
    return [h for h in out if h is not None]


def as_seen(hs, cfg):
    """The obstacle as the plan sees it: without ``cfg.avoid`` (the straight-line
    baseline) no one, the same shapes with weight 0 (so nothing recompiles)."""
    return hs if cfg.avoid else dataclasses.replace(hs, weights=jnp.zeros_like(hs.weights))


def fill_gaps(obs, valid):
    """Forward-fill (then back-fill) untracked joints of a window (n, J, 3); None when a
    joint is untracked in every frame."""
    out = np.asarray(obs, np.float64)
    valid = np.asarray(valid, bool)
    if not valid.any(0).all():
        return None
    n, J = valid.shape
    last = np.maximum.accumulate(np.where(valid, np.arange(n)[:, None], -1), axis=0)
    idx = np.where(last < 0, np.argmax(valid, axis=0)[None], last)  # before the first: back-fill
    return out[idx, np.arange(J)[None]]


def synthetic_pose(ws: Workspace) -> np.ndarray:
    """(J, 3) a seated person at rest in the workspace (for compiling, not for metrics)."""
    subj = synthetic.draw_subject(ws.task, seed=0)
    rest = synthetic.rest_positions(subj, ws.task)
    return synthetic.body_poses(rest["right"][None], rest["left"][None], subj, ws.task)[0]


def score_hand(person, rec: HandRecord, n_f) -> HandScore | None:
    """MHD of the moving hand over the horizon (mixture mean, constant velocity, hold),
    and at the horizon's last frame the RMS over the axes of the mixture's sd and of its
    mean's error (``sd_end``, ``err_end``, m): how large the predicted hand is beside how
    far off it is. None where no hand moves, or past the episode's end."""
    k = rec.k
    if k + n_f >= person.n_frames:
        return None
    j = person.moving_hand(k, n_f)
    if j is None:
        return None
    truth = np.stack([person.frame_pose(k + 1 + i)[j] for i in range(n_f)])
    hold = np.repeat(rec.hold[None, j], n_f, 0)
    score = lambda x: float(metrics.modified_hausdorff(x, truth))  # noqa: E731
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    end_err = rec.mean[-1, j] - truth[-1]
    return HandScore(k=int(k), joint=int(j), mhd=score(rec.mean[:, j]),
                     mhd_cv=score(rec.cv[:, j]), mhd_hold=score(hold),
                     sd_end=rms(rec.sd[-1, j]), err_end=rms(end_err))  # fmt: skip


def recent_frames(obs_buf, valid_buf, k_obs, n):
    """The last ``n`` sensed frames up to frame ``k_obs`` (fewer at the episode's start):
    positions (m, J, 3) and tracking mask (m, J)."""
    lo = max(0, k_obs - n + 1)
    return np.asarray(obs_buf[lo : k_obs + 1]), np.asarray(valid_buf[lo : k_obs + 1])


def available_actions(ids, delivered, progress, order=None) -> np.ndarray:
    """(A,) bool: the actions ``Take_i`` that can be under way: those whose object the
    robot has delivered, that the person has not finished taking (progress count 0) and,
    with the task ``order`` (a ``TaskOrder``), that the order allows next after the
    actions finished so far (an action under way is among them: it started so)."""
    allowed = None
    if order is not None:
        done = [a for i, a in enumerate(ids) if progress[i] > 0]
        allowed = set(order.allowed_next(done))
    return np.array([
        a in delivered and progress[i] == 0 and (allowed is None or a in allowed)
        for i, a in enumerate(ids)
    ])  # fmt: skip


def at_rest(window, rest_m: float) -> bool:
    """True when every joint of the (n, J, 3) window, after a 3-frame moving average (of
    the sensor's jitter), stays within ``rest_m`` (m) of its mean over the window."""
    w = np.asarray(window, np.float64)
    if len(w) >= 3:
        w = (w[:-2] + w[1:-1] + w[2:]) / 3
    return bool(np.max(np.linalg.norm(w - w.mean(0), axis=-1)) <= rest_m)


def held_pose(pose, sigma, ja, jb, u, radii, T):
    """The current pose's body spheres, held still with isotropic ``sigma`` (m): T
    waypoints of one hypothesis (one compiled program per T)."""
    pose = np.asarray(pose, np.float64)
    centres = (1 - u[:, None]) * pose[ja] + u[:, None] * pose[jb]
    return _static_human(centres.astype(np.float32), sigma, radii, T)


def sensed_pose(pred, ja, jb, u, radii, T, fallback_sigma):
    """The prediction's current pose (``pred.anchor``, (J, 3)) held still for T waypoints
    with its sensing variance (``pred.current_var()``, (J, 3); eqs. 8-9 carry it to the
    spheres as to the prediction's own): the person as the arm without prediction sees
    them, with the sensing model of the arm with it. A prediction without a sensing model
    holds the pose with isotropic ``fallback_sigma`` (m)."""
    var = pred.current_var()
    if var is None:
        return held_pose(np.asarray(pred.anchor), fallback_sigma, ja, jb, u, radii, T)
    return _held_var(pred.anchor, var, jnp.asarray(ja), jnp.asarray(jb), jnp.asarray(u),
                     jnp.asarray(radii), T)  # fmt: skip


@functools.partial(jax.jit, static_argnums=6)
def _held_var(pose, var, ja, jb, u, radii, T):
    w = u[:, None].astype(jnp.float32)
    pose, var = jnp.asarray(pose, jnp.float32), jnp.asarray(var, jnp.float32)
    centres = (1 - w) * pose[ja] + w * pose[jb]  # (H, 3), eq. 8
    covs = (1 - w) ** 2 * var[ja] + w**2 * var[jb]  # (H, 3), eq. 9 (diagonal)
    H = centres.shape[0]
    return planner.HumanSpheres(
        weights=jnp.ones(1, jnp.float32),
        means=jnp.broadcast_to(centres, (1, T, H, 3)),
        covs=jnp.broadcast_to(covs, (1, T, H, 3)),
        radii=jnp.asarray(radii, jnp.float32),
    )


_static_human = jax.jit(planner.static_human, static_argnums=3)
