"""Feature vectors F (paper IV.A) and the training windows F_prev / xi_next.

F stacks, per frame of a window of n_p frames, in this order (``feature_groups`` names
the blocks):
- positions, by ``FeatureConfig.positions``: ``"body"`` (default) relative to the
  centroid of all joints at the window's current (last) frame, ``"relative"`` relative to
  each joint's own current position, ``"absolute"`` in the world frame, or ``"none"``;
  body- and self-relative positions transfer across people who sit or stand in different
  places (for a one-joint skeleton ``"body"`` equals ``"relative"``);
- velocities and accelerations: central differences at the frame rate inside the
  window, one-sided at its edges;
- hand-to-object offsets (world positions of the hands minus the objects).

docs/design.md §5.16: features are computed from the window alone, identically in training
(``windows``) and online use (``window_features``, which ``IntentionPredictor.predict``
calls). Untracked joints are filled by interpolation inside the window
(``fill_invalid``), so the training features of a window never see the frames after it;
differencing over the whole demonstration would leak the targets into the last frames.
Training windows are featurised by one jitted, vmapped program over chunks of a fixed
size, so nothing compiles per demonstration length.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ._data import Demonstration
from ._skeleton import Skeleton

__all__ = [
    "FeatureConfig",
    "fill_invalid",
    "frame_features",
    "window_features",
    "feature_groups",
    "features",
    "windows",
    "Windows",
]

POSITION_MODES = ("body", "relative", "absolute", "none")


@dataclass(frozen=True)
class FeatureConfig:
    """Which features to stack and the window lengths (static, hashable)."""

    positions: str = "body"
    """"body" | "relative" | "absolute" | "none" (see the module docstring)."""
    velocities: bool = True
    accelerations: bool = True
    object_offsets: bool = True
    """Hand-to-object offsets (needs the demonstration's objects)."""
    n_p: int = 10
    """Frames in F_prev (0.67 s at 15 Hz)."""
    n_f: int = 15
    """Frames in xi_next (1 s at 15 Hz, the paper's MHD horizon)."""

    def __post_init__(self):
        if self.positions is True:  # the format-1 boolean
            object.__setattr__(self, "positions", "absolute")
        elif self.positions is False:
            object.__setattr__(self, "positions", "none")
        if self.positions not in POSITION_MODES:
            raise ValueError(f"positions must be one of {POSITION_MODES}, got {self.positions!r}.")
        if self.n_p < 1 or self.n_f < 1:
            raise ValueError(f"n_p and n_f must be >= 1, got {self.n_p} and {self.n_f}.")
        if not (
            self.positions != "none" or self.velocities or self.accelerations or self.object_offsets
        ):
            raise ValueError("FeatureConfig selects no features.")


def fill_invalid(positions, valid):
    """Fill untracked joints by linear interpolation in time between tracked frames.

    Before the first (after the last) tracked frame of a joint, its first (last) tracked
    position is held. A joint never tracked in the span is filled with zeros (check
    ``valid.any(axis=0)`` first; ``features`` raises for it).

    Args:
      positions: (T, J, 3) positions (any values where invalid, NaN included).
      valid: (T, J) bool.

    Returns:
      (T, J, 3) finite positions; tracked entries are unchanged. Pure jnp (jit-friendly).
    """
    positions = jnp.asarray(positions)
    valid = jnp.asarray(valid, bool)
    T = positions.shape[0]
    t = jnp.arange(T)[:, None]
    prev = lax.cummax(jnp.where(valid, t, -1), axis=0)  # last tracked frame <= t
    nxt = lax.cummin(jnp.where(valid, t, T), axis=0, reverse=True)  # first tracked >= t
    has_prev, has_next = prev >= 0, nxt < T
    p_idx = jnp.clip(prev, 0, T - 1)
    n_idx = jnp.clip(nxt, 0, T - 1)
    safe = jnp.where(valid[..., None], positions, 0.0)
    jj = jnp.arange(positions.shape[1])[None, :]
    p_pos, n_pos = safe[p_idx, jj], safe[n_idx, jj]
    span = jnp.maximum(nxt - prev, 1)
    w = jnp.where(has_prev & has_next, (t - prev) / span, jnp.where(has_prev, 0.0, 1.0))
    filled = (1 - w)[..., None] * p_pos + w[..., None] * n_pos
    filled = jnp.where((has_prev | has_next)[..., None], filled, 0.0)
    return jnp.where(valid[..., None], safe, filled)


def frame_features(
    positions, fps: float, objects=None, hands=(), config: FeatureConfig = FeatureConfig()
):
    """Per-frame features of a filled pose sequence (a window; see the module docstring).

    Args:
      positions: (T, J, 3) finite positions, m. "body" and "relative" positions are taken
        relative to the last frame.
      fps: frame rate, Hz.
      objects: optional (O, 3) object positions, m.
      hands: hand joint indices for the object offsets.
      config: which features.

    Returns:
      (T, D) features; blocks in the order of ``feature_groups``.
    """
    positions = jnp.asarray(positions)
    T, J, _ = positions.shape
    blocks = []
    dt = 1.0 / fps
    vel = jnp.gradient(positions, dt, axis=0) if T > 1 else jnp.zeros_like(positions)
    mode = config.positions
    if mode != "none":
        if mode == "body":
            ref = jnp.mean(positions[-1], axis=0)[None, None]
        elif mode == "relative":
            ref = positions[-1][None]
        else:
            ref = 0.0
        blocks.append((positions - ref).reshape(T, -1))
    if config.velocities:
        blocks.append(vel.reshape(T, -1))
    if config.accelerations:
        acc = jnp.gradient(vel, dt, axis=0) if T > 2 else jnp.zeros_like(positions)
        blocks.append(acc.reshape(T, -1))
    if _has_offsets(config, objects, hands):
        h = positions[:, jnp.asarray(hands)]  # (T, nh, 3)
        off = h[:, :, None, :] - jnp.asarray(objects)[None, None]  # (T, nh, O, 3)
        blocks.append(off.reshape(T, -1))
    return jnp.concatenate(blocks, axis=1)


def _has_offsets(config, objects, hands) -> bool:
    return bool(config.object_offsets and objects is not None and len(hands))


def window_features(
    positions, valid, fps: float, objects=None, hands=(), config: FeatureConfig = FeatureConfig()
):
    """Features of one window from its own frames only: fill, then ``frame_features``.

    This one function serves training (``windows``) and online prediction, so the two
    are identical by construction (docs/design.md §5.16).

    Args:
      positions: (n_p, J, 3) positions, m (any finite values where untracked).
      valid: (n_p, J) bool tracking mask; every joint needs one tracked frame.
      fps: frame rate, Hz.
      objects: optional (O, 3) object positions, m.
      hands: hand joint indices.
      config: which features.

    Returns:
      ``(F (n_p, D), pose (n_p, J, 3))``: the features and the filled window.
    """
    pos = fill_invalid(positions, valid)
    return frame_features(pos, fps, objects, hands, config), pos


def feature_groups(
    config: FeatureConfig, n_joints: int, n_hands: int = 0, n_objects: int = 0
) -> tuple[np.ndarray, tuple[str, ...]]:
    """The block of every feature channel, for scaling per group of channels.

    Args:
      config: the feature configuration.
      n_joints: J.
      n_hands: hand joints (offsets need at least one, and objects).
      n_objects: O.

    Returns:
      ``(groups (D,) int, names)``: ``groups[i]`` indexes ``names`` ("positions",
      "velocities", "accelerations", "offsets").
    """
    sizes = []
    if config.positions != "none":
        sizes.append(("positions", 3 * n_joints))
    if config.velocities:
        sizes.append(("velocities", 3 * n_joints))
    if config.accelerations:
        sizes.append(("accelerations", 3 * n_joints))
    if config.object_offsets and n_hands and n_objects:
        sizes.append(("offsets", 3 * n_hands * n_objects))
    groups = np.concatenate([np.full(n, k) for k, (_, n) in enumerate(sizes)])
    return groups.astype(np.int32), tuple(name for name, _ in sizes)


def _check_skeleton(demo: Demonstration, skeleton: Skeleton):
    if demo.n_joints != skeleton.n_joints:
        raise ValueError(
            f"demonstration has {demo.n_joints} joints, skeleton {skeleton.name} has "
            f"{skeleton.n_joints}."
        )


_FILL_BUCKET = 64


@jax.jit
def _fill_padded(positions, valid):
    return fill_invalid(positions, valid)


def fill_demonstration(demo: Demonstration) -> np.ndarray:
    """(T, J, 3) positions of a whole demonstration with untracked joints filled.

    Uses the frames after each gap too (fine for targets and plots, not for features).
    Padded to a multiple of 64 frames, so it compiles once per length bucket.
    """
    T = demo.n_frames
    n = -(-T // _FILL_BUCKET) * _FILL_BUCKET
    pos = np.zeros((n, demo.n_joints, 3), np.float32)
    valid = np.zeros((n, demo.n_joints), bool)
    pos[:T] = np.where(demo.valid[..., None], demo.positions, 0.0)
    valid[:T] = demo.valid
    return np.asarray(_fill_padded(pos, valid))[:T]


def features(demo: Demonstration, skeleton: Skeleton, config: FeatureConfig = FeatureConfig()):
    """Feature matrix F of a whole demonstration (for inspection and plots).

    Positions are relative to the last frame for the "body" and "relative" modes, and
    the gaps are filled using later frames: training and prediction use ``windows`` and
    ``window_features`` instead, which see each window alone.

    Args:
      demo: the demonstration.
      skeleton: its skeleton (for the hand joints).
      config: which features.

    Returns:
      (T, D) float32 numpy array.
    """
    _check_skeleton(demo, skeleton)
    never = ~demo.valid.any(axis=0)
    if never.any():
        names = [skeleton.joints[j] for j in np.flatnonzero(never)]
        raise ValueError(
            f"joints {names} are never tracked in this demonstration; drop the "
            "demonstration or use a skeleton without them."
        )
    F = frame_features(fill_demonstration(demo), demo.fps, demo.objects, skeleton.hands, config)
    return np.asarray(F, np.float32)


@dataclass(frozen=True)
class Windows:
    """Training windows of one or more demonstrations (paper IV.A)."""

    F_prev: np.ndarray
    """(N, n_p, D) features of the frames s - n_p + 1 .. s (from those frames alone)."""
    xi_now: np.ndarray
    """(N, J, 3) the anchor: the window's filled pose at frame s (the reference for
    displacements; online prediction anchors at the same pose)."""
    xi_next: np.ndarray
    """(N, n_f, J, 3) filled poses of the frames s + 1 .. s + n_f."""
    truth_next: np.ndarray | None
    """(N, n_f, J, 3) noise-free future poses when the demonstrations have them."""
    demo: np.ndarray
    """(N,) index of the demonstration."""
    frame: np.ndarray
    """(N,) frame index s."""
    pose: np.ndarray | None = None
    """(N, n_p, J, 3) the filled window poses (for physical extrapolation)."""


_CHUNK = 256


@partial(jax.jit, static_argnames=("fps", "hands", "config"))
def _featurise(positions, valid, objects, *, fps, hands, config):
    fn = lambda p, v, o: window_features(p, v, fps, o, hands, config)  # noqa: E731
    return jax.vmap(fn)(positions, valid, objects)


def windows(
    demos, skeleton: Skeleton, config: FeatureConfig = FeatureConfig(), stride: int = 1
) -> Windows:
    """All windows ``(F_prev, xi_next)`` with ``n_p - 1 <= s <= T - n_f - 1`` (0-based).

    Each window's features come from its own n_p frames (``window_features``); a window
    in which some joint is never tracked is skipped (online prediction refuses it too).
    Demonstrations may have any lengths: one program, compiled once per feature
    configuration and skeleton, featurises all windows in chunks of 256.

    Args:
      demos: a Demonstration, a list of them, or a MotionDatabase.
      skeleton: their skeleton.
      config: features and window lengths.
      stride: keep every stride-th frame s.
    """
    if isinstance(demos, Demonstration):
        demos = [demos]
    demos = list(demos)
    if not demos:
        raise ValueError("windows needs at least one demonstration.")
    n_p, n_f = config.n_p, config.n_f
    with_obj = [d.objects is not None for d in demos]
    use_obj = _has_offsets(config, demos[0].objects, skeleton.hands)
    if use_obj and (not all(with_obj) or len({d.objects.shape for d in demos}) > 1):
        raise ValueError(
            "all demonstrations must have objects of the same shape for object offsets "
            "(or set FeatureConfig(object_offsets=False))."
        )
    have_truth = all(d.truth is not None for d in demos)
    keys = ("raw", "valid", "obj", "xi_next", "truth_next", "demo", "frame")
    out = {k: [] for k in keys}
    for i, d in enumerate(demos):
        _check_skeleton(d, skeleton)
        s = np.arange(n_p - 1, d.n_frames - n_f, stride)
        if len(s) == 0:
            continue
        span = s[:, None] + np.arange(-n_p + 1, 1)[None]
        v = d.valid[span]  # (n, n_p, J)
        ok = v.any(axis=1).all(axis=1)
        s, span, v = s[ok], span[ok], v[ok]
        if len(s) == 0:
            continue
        raw = np.where(d.valid[..., None], d.positions, 0.0)
        future = s[:, None] + np.arange(1, n_f + 1)[None]
        out["raw"].append(raw[span])
        out["valid"].append(v)
        if use_obj:
            out["obj"].append(np.broadcast_to(d.objects, (len(s),) + d.objects.shape))
        out["xi_next"].append(fill_demonstration(d)[future])
        if have_truth:
            out["truth_next"].append(d.truth[future])
        out["demo"].append(np.full(len(s), i))
        out["frame"].append(s)
    if not out["raw"]:
        raise ValueError(
            f"no demonstration is long enough (and tracked) for windows of n_p={n_p} + "
            f"n_f={n_f} frames."
        )
    raw = np.concatenate(out["raw"]).astype(np.float32)
    valid = np.concatenate(out["valid"])
    obj = np.concatenate(out["obj"]).astype(np.float32) if use_obj else None
    F, pose = _featurise_all(raw, valid, obj, float(demos[0].fps), skeleton.hands, config)
    return Windows(
        F_prev=F,
        xi_now=pose[:, -1],
        xi_next=np.concatenate(out["xi_next"]).astype(np.float32),
        truth_next=np.concatenate(out["truth_next"]) if have_truth else None,
        demo=np.concatenate(out["demo"]),
        frame=np.concatenate(out["frame"]),
        pose=pose,
    )


def _featurise_all(raw, valid, obj, fps, hands, config):
    """Featurise (N, n_p, J, 3) windows in fixed-size chunks (one compile)."""
    N = len(raw)
    n = -(-N // _CHUNK) * _CHUNK

    def pad(a):
        return None if a is None else np.concatenate([a, np.repeat(a[:1], n - N, axis=0)])

    raw, valid, obj = pad(raw), pad(valid), pad(obj)
    Fs, poses = [], []
    for k in range(0, n, _CHUNK):
        o = None if obj is None else obj[k : k + _CHUNK]
        F, pose = _featurise(
            raw[k : k + _CHUNK],
            valid[k : k + _CHUNK],
            o,
            fps=fps,
            hands=tuple(hands),
            config=config,
        )
        Fs.append(np.asarray(F))
        poses.append(np.asarray(pose))
    return np.concatenate(Fs)[:N].astype(np.float32), np.concatenate(poses)[:N].astype(np.float32)
