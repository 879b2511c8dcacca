"""Feature vectors F (paper IV.A) and the training windows F_prev / xi_next.

F stacks, per frame: joint positions, velocities and accelerations (central differences at
the frame rate), and hand-to-object offsets. Untracked joints are filled before
differencing (``fill_invalid``), so features are always finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
from jax import lax

from ._data import Demonstration
from ._skeleton import Skeleton

__all__ = ["FeatureConfig", "fill_invalid", "frame_features", "features", "windows", "Windows"]


@dataclass(frozen=True)
class FeatureConfig:
    """Which features to stack and the window lengths (static, hashable)."""

    positions: bool = True
    velocities: bool = True
    accelerations: bool = True
    object_offsets: bool = True
    """Hand-to-object offsets (needs the demonstration's objects)."""
    n_p: int = 10
    """Frames in F_prev (0.67 s at 15 Hz)."""
    n_f: int = 15
    """Frames in xi_next (1 s at 15 Hz, the paper's MHD horizon)."""

    def __post_init__(self):
        if self.n_p < 1 or self.n_f < 1:
            raise ValueError(f"n_p and n_f must be >= 1, got {self.n_p} and {self.n_f}.")
        if not (self.positions or self.velocities or self.accelerations or self.object_offsets):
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
    """Per-frame features of a filled pose sequence.

    Args:
      positions: (T, J, 3) finite positions, m.
      fps: frame rate, Hz.
      objects: optional (O, 3) object positions, m.
      hands: hand joint indices for the object offsets.
      config: which features.

    Returns:
      (T, D) features; D = 3J per kinematic block + 3 |hands| O offsets.
    """
    positions = jnp.asarray(positions)
    T, J, _ = positions.shape
    blocks = []
    dt = 1.0 / fps
    vel = jnp.gradient(positions, dt, axis=0) if T > 1 else jnp.zeros_like(positions)
    if config.positions:
        blocks.append(positions.reshape(T, -1))
    if config.velocities:
        blocks.append(vel.reshape(T, -1))
    if config.accelerations:
        acc = jnp.gradient(vel, dt, axis=0) if T > 1 else jnp.zeros_like(positions)
        blocks.append(acc.reshape(T, -1))
    if config.object_offsets and objects is not None and len(hands):
        h = positions[:, jnp.asarray(hands)]  # (T, nh, 3)
        off = h[:, :, None, :] - jnp.asarray(objects)[None, None]  # (T, nh, O, 3)
        blocks.append(off.reshape(T, -1))
    return jnp.concatenate(blocks, axis=1)


def features(demo: Demonstration, skeleton: Skeleton, config: FeatureConfig = FeatureConfig()):
    """Feature matrix F of a demonstration (untracked joints filled first).

    Args:
      demo: the demonstration.
      skeleton: its skeleton (for the hand joints).
      config: which features.

    Returns:
      (T, D) float32 numpy array.
    """
    if demo.n_joints != skeleton.n_joints:
        raise ValueError(
            f"demonstration has {demo.n_joints} joints, skeleton {skeleton.name} has "
            f"{skeleton.n_joints}."
        )
    never = ~demo.valid.any(axis=0)
    if never.any():
        names = [skeleton.joints[j] for j in np.flatnonzero(never)]
        raise ValueError(
            f"joints {names} are never tracked in this demonstration; drop the "
            "demonstration or use a skeleton without them."
        )
    pos = fill_invalid(demo.positions, demo.valid)
    F = frame_features(pos, demo.fps, demo.objects, skeleton.hands, config)
    return np.asarray(F, np.float32)


@dataclass(frozen=True)
class Windows:
    """Training windows of one or more demonstrations (paper IV.A)."""

    F_prev: np.ndarray
    """(N, n_p, D) features of the frames s - n_p + 1 .. s."""
    xi_now: np.ndarray
    """(N, J, 3) filled pose at frame s (the reference for displacements)."""
    xi_next: np.ndarray
    """(N, n_f, J, 3) filled poses of the frames s + 1 .. s + n_f."""
    truth_next: np.ndarray | None
    """(N, n_f, J, 3) noise-free future poses when the demonstrations have them."""
    demo: np.ndarray
    """(N,) index of the demonstration."""
    frame: np.ndarray
    """(N,) frame index s."""


def windows(
    demos, skeleton: Skeleton, config: FeatureConfig = FeatureConfig(), stride: int = 1
) -> Windows:
    """All windows ``(F_prev, xi_next)`` with ``n_p - 1 <= s <= T - n_f - 1`` (0-based).

    Args:
      demos: a Demonstration, a list of them, or a MotionDatabase.
      skeleton: their skeleton.
      config: features and window lengths.
      stride: keep every stride-th frame s.
    """
    if isinstance(demos, Demonstration):
        demos = [demos]
    n_p, n_f = config.n_p, config.n_f
    out = {k: [] for k in ("F_prev", "xi_now", "xi_next", "truth_next", "demo", "frame")}
    have_truth = all(d.truth is not None for d in demos)
    for i, d in enumerate(demos):
        F = features(d, skeleton, config)
        pos = np.asarray(fill_invalid(d.positions, d.valid))
        s = np.arange(n_p - 1, d.n_frames - n_f, stride)
        if len(s) == 0:
            continue
        out["F_prev"].append(F[s[:, None] + np.arange(-n_p + 1, 1)[None]])
        out["xi_now"].append(pos[s])
        out["xi_next"].append(pos[s[:, None] + np.arange(1, n_f + 1)[None]])
        if have_truth:
            out["truth_next"].append(d.truth[s[:, None] + np.arange(1, n_f + 1)[None]])
        out["demo"].append(np.full(len(s), i))
        out["frame"].append(s)
    if not out["F_prev"]:
        raise ValueError(
            f"no demonstration is long enough for windows of n_p={n_p} + n_f={n_f} frames."
        )
    cat = {k: (np.concatenate(v) if v else None) for k, v in out.items()}
    return Windows(
        F_prev=cat["F_prev"].astype(np.float32),
        xi_now=cat["xi_now"].astype(np.float32),
        xi_next=cat["xi_next"].astype(np.float32),
        truth_next=cat["truth_next"],
        demo=cat["demo"],
        frame=cat["frame"],
    )
