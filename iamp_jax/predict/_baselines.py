"""Simple baselines and the physical extrapolation under the learned motion model.

Every prediction figure is reported beside these (issue 5/8):
- ``hold_still``: the person stays at the current pose;
- ``constant_velocity``: a least-squares line through each joint's last ``frames``
  frames of the window (3 by default: a one-frame difference of Kinect data carries
  0.1-0.2 m/s of jitter), extrapolated from its value at the current frame;
- ``one_nn_dtw``: the action of the nearest training window under DTW
  (``kernels.dtw_matrix``), the classic time-series baseline.

``damped_velocity`` is the physical prior of the ``IntentionPredictor`` motion model:
constant velocity with one gain per lead time, ``x_k = x_0 + g_k v t_k`` (x_0 and v from
the same line fit, so x_0 is the current pose with the jitter averaged), the gains fitted
by least squares on the training windows (``fit_gains``; a reach slows to rest, so
``g_k`` falls below 1 at long leads). The SPGP predicts the residual over it, so it can
only add information: with uninformative inputs its mean is the mean residual.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .. import kernels

__all__ = [
    "line_fit",
    "velocity",
    "hold_still",
    "constant_velocity",
    "damped_velocity",
    "fit_gains",
    "one_nn_dtw",
]


def line_fit(pose, fps: float, frames: int = 3):
    """Least-squares line through the last ``frames`` frames of a window, per channel.

    Args:
      pose: (..., n_p, J, 3) filled window poses, m.
      fps: frame rate, Hz.
      frames: frames in the fit (>= 2, clipped to n_p).

    Returns:
      ``(x0 (..., J, 3), v (..., J, 3))``: the line at the last frame (m) and its slope
      (m/s). With one frame, the pose and zero velocity.
    """
    pose = jnp.asarray(pose)
    if pose.shape[-3] < 2:
        return pose[..., -1, :, :], jnp.zeros(pose.shape[:-3] + pose.shape[-2:], pose.dtype)
    k = max(2, min(int(frames), pose.shape[-3]))
    t = np.arange(k) - (k - 1) / 2.0
    w_v = (t / np.sum(t * t) * fps).astype(np.float32)
    w_x = (1.0 / k + t * t[-1] / np.sum(t * t)).astype(np.float32)  # mean + slope * t_last
    window = pose[..., -k:, :, :]
    return jnp.einsum("k,...kjx->...jx", w_x, window), jnp.einsum("k,...kjx->...jx", w_v, window)


def velocity(pose, fps: float, frames: int = 3):
    """(..., J, 3) the slope of ``line_fit``, m/s."""
    return line_fit(pose, fps, frames)[1]


def _leads(n_f: int, fps: float):
    return (np.arange(1, n_f + 1) / fps).astype(np.float32)


def hold_still(pose, n_f: int):
    """(..., n_f, J, 3): the last frame of the window held for n_f frames."""
    last = jnp.asarray(pose)[..., -1:, :, :]
    return jnp.repeat(last, n_f, axis=-3)


def damped_velocity(pose, n_f: int, fps: float, gains, frames: int = 3):
    """(..., n_f, J, 3): ``x_0 + g_k v t_k`` (module docstring); gains (n_f,)."""
    x0, v = line_fit(pose, fps, frames)
    g = jnp.asarray(gains)[:, None, None] * _leads(n_f, fps)[:, None, None]
    return x0[..., None, :, :] + g * v[..., None, :, :]


def constant_velocity(pose, n_f: int, fps: float, frames: int = 3):
    """(..., n_f, J, 3): the current velocity extrapolated linearly (gains 1)."""
    return damped_velocity(pose, n_f, fps, np.ones(n_f, np.float32), frames)


def fit_gains(pose, future, fps: float, frames: int = 3, bounds=(0.0, 1.5)) -> np.ndarray:
    """Least-squares gains g_k of ``damped_velocity`` on training windows.

    Args:
      pose: (N, n_p, J, 3) filled window poses, m.
      future: (N, n_f, J, 3) the poses that followed (observed or true), m.
      fps: frame rate, Hz.
      frames: velocity frames.
      bounds: clip range of the gains.

    Returns:
      (n_f,) gains.
    """
    pose, future = np.asarray(pose, np.float64), np.asarray(future, np.float64)
    n_f = future.shape[1]
    x0, v = (np.asarray(a, np.float64) for a in line_fit(pose.astype(np.float32), fps, frames))
    disp = future - x0[:, None]  # (N, n_f, J, 3)
    vt = v[:, None] * _leads(n_f, fps)[None, :, None, None]
    num = np.sum(vt * disp, axis=(0, 2, 3))
    den = np.sum(vt * vt, axis=(0, 2, 3))
    g = np.where(den > 0, num / np.maximum(den, 1e-30), 0.0)
    return np.clip(g, *bounds).astype(np.float32)


def one_nn_dtw(train_X, train_y, test_X, train_lengths=None, test_lengths=None, chunk=256):
    """Labels of the nearest training series under DTW (1-NN DTW).

    Args:
      train_X: (n, T, d) training series (padded when ragged).
      train_y: (n,) labels.
      test_X: (m, T', d) test series.
      train_lengths: optional (n,) lengths.
      test_lengths: optional (m,) lengths.
      chunk: test series per DTW call (bounds memory).

    Returns:
      (m,) predicted labels.
    """
    train_X = np.asarray(train_X, np.float32)
    test_X = np.asarray(test_X, np.float32)
    train_y = np.asarray(train_y)
    both = train_lengths is not None or test_lengths is not None
    if both:
        train_lengths = (
            np.full(len(train_X), train_X.shape[1]) if train_lengths is None else train_lengths
        )
        test_lengths = (
            np.full(len(test_X), test_X.shape[1]) if test_lengths is None else test_lengths
        )
    out = []
    for k in range(0, len(test_X), chunk):
        sl = slice(k, k + chunk)
        D = kernels.dtw_matrix(
            test_X[sl],
            train_X,
            x_lengths=None if not both else np.asarray(test_lengths[sl], np.int32),
            y_lengths=None if not both else np.asarray(train_lengths, np.int32),
        )
        out.append(train_y[np.argmin(np.asarray(D), axis=1)])
    return np.concatenate(out)
