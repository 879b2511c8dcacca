"""Ragged series and input scaling, shared by the IVM and the SPGP.

Ragged input (docs/design.md §5.16): a list of series of different lengths, or a padded array
with per-series ``lengths``, is padded to a length bucket (a multiple of
``LENGTH_BUCKET`` frames) by repeating each series' last frame, so that one compiled
program serves every length in a bucket. The alignment kernels (GAK, DTW) ignore the
padding through the lengths; vector kernels (SE) take series resampled to a fixed number
of frames by linear interpolation in time (``resample``).

Scaling (``scaling``): the mean is removed per channel, and the scale is one of
- ``"global"``: one scale for all channels (the root mean per-channel variance), so a
  nearly constant channel (e.g. the height of a hand on a table) stays small;
- ``"channel"``: each channel z-scored (inflates near-constant channels);
- ``"none"``: no scaling (mean 0, scale 1);
- an int array of group ids (d,): one scale per group of channels (e.g. positions,
  velocities and accelerations, which have different units).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LENGTH_BUCKET", "as_padded", "scaling", "resample"]

LENGTH_BUCKET = 8
"""Padded lengths are rounded up to a multiple of this many frames."""


def as_padded(X, lengths=None, name: str = "X"):
    """Validate series and pad ragged ones to a length bucket.

    Args:
      X: (n, T, d) or (n, T) array, or a list of (T_i, d) / (T_i,) arrays.
      lengths: optional (n,) true lengths of an array X (frames past them are ignored).
      name: argument name for error messages.

    Returns:
      ``(X (n, T_pad, d) float64, lengths (n,) int or None)``; lengths is None when all
      series have the full length (then nothing is padded).
    """
    if isinstance(X, (list, tuple)):
        if lengths is not None:
            raise ValueError(f"pass lengths only with a padded array {name}, not a list.")
        series = [np.asarray(x, np.float64) for x in X]
        series = [x[:, None] if x.ndim == 1 else x for x in series]
        if not series or any(x.ndim != 2 or len(x) < 1 for x in series):
            raise ValueError(f"{name} must be a non-empty list of (T_i, d) series.")
        if len({x.shape[1] for x in series}) > 1:
            raise ValueError(f"the series of {name} have different numbers of channels.")
        lengths = np.array([len(x) for x in series])
        T = int(lengths.max())
        X = np.stack([np.concatenate([x, np.repeat(x[-1:], T - len(x), 0)]) for x in series])
    else:
        X = np.asarray(X, np.float64)
        if X.ndim == 2:
            X = X[:, :, None]
        if X.ndim != 3:
            raise ValueError(
                f"{name} must have shape (n, T, d) (or (n, T) univariate), or be a list "
                f"of (T_i, d) series; got {X.shape}."
            )
    n, T = X.shape[:2]
    if lengths is not None:
        lengths = np.asarray(lengths)
        if lengths.shape != (n,) or not np.issubdtype(lengths.dtype, np.integer):
            raise ValueError(f"lengths must be ({n},) integers, got {lengths.shape}.")
        if lengths.min() < 1 or lengths.max() > T:
            raise ValueError(f"lengths must lie in [1, {T}].")
        frames = np.arange(T)[None, :, None] < lengths[:, None, None]
        last = X[np.arange(n), lengths - 1][:, None]
        X = np.where(frames, X, last)  # padding repeats the last frame (finite)
        if np.all(lengths == T):
            lengths = None
    if not np.all(np.isfinite(X)):
        raise ValueError(
            f"{name} contains NaN or inf; fill missing frames first (for ragged series "
            "pass a list or lengths instead of NaN padding)."
        )
    if lengths is not None:
        Tp = -(-T // LENGTH_BUCKET) * LENGTH_BUCKET
        X = np.concatenate([X, np.repeat(X[:, -1:], Tp - T, axis=1)], axis=1)
        lengths = lengths.astype(np.int32)
    return X, lengths


def _frames(X, lengths):
    """(n_frames, d) the valid frames of padded series."""
    if lengths is None:
        return X.reshape(-1, X.shape[-1])
    keep = np.arange(X.shape[1])[None, :] < lengths[:, None]
    return X[keep]


def scaling(X, lengths=None, mode="global"):
    """Per-channel mean and scale of series X (n, T, d) over their valid frames.

    Args:
      X: (n, T, d) series (or (n, d) vectors).
      lengths: optional (n,) lengths.
      mode: "global" | "channel" | "none" | (d,) int group ids (module docstring).

    Returns:
      ``(mean (d,), scale (d,))``, scale > 0.
    """
    F = X.reshape(-1, X.shape[-1]) if X.ndim == 2 else _frames(X, lengths)
    d = F.shape[-1]
    if isinstance(mode, str):
        if mode == "none":
            return np.zeros(d), np.ones(d)
        if mode not in ("global", "channel"):
            raise ValueError(
                f"standardize must be 'global', 'channel', 'none' or (d,) group ids, got {mode!r}."
            )
        groups = np.arange(d) if mode == "channel" else np.zeros(d, int)
    else:
        groups = np.asarray(mode)
        if groups.shape != (d,) or not np.issubdtype(groups.dtype, np.integer):
            raise ValueError(f"group ids must be ({d},) integers, got shape {groups.shape}.")
    mean, var = F.mean(0), F.var(0)
    scale = np.ones(d)
    for g in np.unique(groups):
        sel = groups == g
        s = float(np.sqrt(np.mean(var[sel])))
        scale[sel] = s if s > 1e-12 else 1.0
    return mean, scale


def resample(X, lengths, n_frames: int):
    """Series resampled to ``n_frames`` frames by linear interpolation in time.

    Frame 0 maps to frame 0 and the last valid frame to the last output frame.

    Args:
      X: (n, T, d) padded series.
      lengths: (n,) lengths or None (all T).
      n_frames: output length.

    Returns:
      (n, n_frames, d).
    """
    n, T, d = X.shape
    L = np.full(n, T) if lengths is None else np.asarray(lengths)
    u = np.linspace(0.0, 1.0, n_frames)[None, :] * (L[:, None] - 1)  # (n, n_frames)
    i0 = np.floor(u).astype(int)
    i1 = np.minimum(i0 + 1, L[:, None] - 1)
    w = (u - i0)[..., None]
    rows = np.arange(n)[:, None]
    return (1 - w) * X[rows, i0] + w * X[rows, i1]
