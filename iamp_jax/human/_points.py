"""Point data: trackers that report one point per frame, as first-class demonstrations.

A wrist marker, a hand centroid or any one-channel-group time series becomes a
``Demonstration`` on the one-joint skeleton ``POINT_1`` (joint ``"hand"``, one sphere of
``POINT_RADIUS`` = 0.10 m). Features, windows, the predictor and the planner's human
spheres then work as for a full skeleton, with xi 3-dimensional.

Points of fewer than three coordinates are padded to 3-D with zeros: ``x`` becomes
``(x, 0, 0)`` and ``(x, y)`` becomes ``(x, y, 0)``. Positions are metres in the robot's
world frame for the planner; a series in other units (e.g. the z-normalised GunPoint
hand x) trains and predicts the same, but its sphere radius then has no physical meaning.
A frame with any non-finite coordinate is untracked (``valid = False``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._data import Demonstration, MotionDatabase
from ._skeleton import POINT_1

__all__ = ["from_points", "points_database", "to_points"]

_SHAPES = "(T, d) with d in 1..3, or (T, 1, 3)"


def _as_points(x, what: str, frames: bool = True) -> np.ndarray:
    """(T, 3) float64 from (T, d) (d in 1..3, zero-padded) or (T, 1, 3); NaN kept."""
    a = np.array(x, dtype=np.float64)  # a copy: untracked frames are overwritten with NaN
    if a.ndim == 3:
        if a.shape[1:] != (1, 3):
            raise ValueError(
                f"{what} of shape (T, J, 3) must have J = 1 (POINT_1 tracks one point), got "
                f"shape {a.shape}; to keep one joint of a skeleton's database use "
                "human.to_points."
            )
        a = a[:, 0]
    elif a.ndim != 2:
        hint = (
            " For a univariate series x of T frames pass x[:, None]."
            if a.ndim == 1 and frames
            else ""
        )
        raise ValueError(f"{what} must have shape {_SHAPES}, got shape {a.shape}.{hint}")
    T, d = a.shape
    if not 1 <= d <= 3:
        raise ValueError(
            f"{what} have {d} coordinates per frame; POINT_1 takes 1 to 3 (x[, y[, z]]), padded "
            f"to 3-D with zeros. Select the channels first, e.g. {what}[:, :3]."
        )
    if frames and T < 1:
        raise ValueError(f"{what} have no frames; a demonstration needs at least one.")
    return np.pad(a, ((0, 0), (0, 3 - d))) if d < 3 else a


def from_points(
    points,
    labels,
    fps: float = 15.0,
    valid=None,
    objects=None,
    truth=None,
    subject: str = "",
) -> Demonstration:
    """A demonstration on ``POINT_1`` from one tracked point per frame.

    Args:
      points: (T, d) positions with d in 1..3 (padded to 3-D with zeros: x -> (x, 0, 0)),
        or (T, 1, 3); m. A frame with any NaN or inf coordinate is untracked.
      labels: (T,) int action label per frame, or one int for the whole demonstration.
      fps: frame rate, Hz.
      valid: optional (T,) or (T, 1) bool tracking mask; a frame is valid where it is True
        and its point is finite.
      objects: optional (O, d) or (d,) task object positions, padded like the points; m.
      truth: optional noise-free positions, shaped and padded like ``points``; m.
      subject: subject identifier (for held-out-subject splits).

    Returns:
      A ``Demonstration`` with positions (T, 1, 3), valid (T, 1) and NaN at untracked
      frames.

    Example:
      >>> import numpy as np
      >>> from iamp_jax import human
      >>> x = np.linspace(0.0, 0.3, 20)  # a 30 cm reach along x, m
      >>> x[5] = np.nan  # a dropped frame
      >>> demo = human.from_points(x[:, None], labels=0)
      >>> demo.positions.shape, demo.valid.shape
      ((20, 1, 3), (20, 1))
      >>> demo.positions[-1, 0].tolist(), bool(demo.valid[5, 0])
      ([0.3, 0.0, 0.0], False)
    """
    pos = _as_points(points, "points")
    T = len(pos)
    ok = np.all(np.isfinite(pos), axis=1)
    if valid is not None:
        v = np.asarray(valid, bool)
        if v.shape not in ((T,), (T, 1)):
            raise ValueError(f"valid must have shape ({T},) or ({T}, 1), got {v.shape}.")
        ok &= v.reshape(T)
    pos[~ok] = np.nan
    lab = np.asarray(labels)
    if lab.ndim == 0:
        lab = np.full(T, lab)
    elif lab.shape != (T,):
        raise ValueError(
            f"labels must be one int or have shape ({T},) to match points, got {lab.shape}."
        )
    obj = None
    if objects is not None:
        o = np.asarray(objects, np.float64)
        obj = _as_points(o[None] if o.ndim == 1 else o, "objects", frames=False)
    tr = None
    if truth is not None:
        tr = _as_points(truth, "truth")
        if len(tr) != T:
            raise ValueError(f"truth has {len(tr)} frames but points have {T}.")
        tr = tr[:, None]
    return Demonstration(
        pos[:, None],
        lab,
        fps=fps,
        valid=ok[:, None],
        objects=obj,
        truth=tr,
        subject=subject,
    )


def _action_indices(labels, n: int, action_names):
    """(n,) int labels and the action names from int or string series labels."""
    lab = np.asarray(labels)
    if lab.ndim == 0:
        lab = np.full(n, lab)
    if lab.shape != (n,):
        raise ValueError(f"labels must hold one label per series ({n},), got shape {lab.shape}.")
    if np.issubdtype(lab.dtype, np.number):
        if not np.all(np.mod(lab, 1) == 0):
            raise ValueError(
                "labels must be int action indices or strings (class names), got "
                f"non-integer numbers such as {lab[np.mod(lab, 1) != 0][0]}."
            )
        return lab.astype(np.int64), (tuple(action_names) if action_names is not None else ())
    lab = lab.astype(str)
    names = tuple(str(a) for a in action_names) if action_names is not None else ()
    names = names or tuple(np.unique(lab).tolist())
    unknown = sorted(set(lab.tolist()) - set(names))
    if unknown:
        raise ValueError(
            f"labels {unknown[:5]} are not in action_names {names}; add them or leave "
            "action_names out to take the sorted distinct labels."
        )
    return np.array([names.index(v) for v in lab], np.int64), names


def points_database(
    series,
    labels,
    fps: float = 15.0,
    subjects=None,
    action_names=None,
    lengths=None,
) -> MotionDatabase:
    """A ``MotionDatabase`` on ``POINT_1``, one demonstration per series.

    This is how to load a set of recorded reaches, or a UCR/UEA set such as sktime's
    GunPoint (univariate hand x, 150 frames)::

        X, y = human.load_ts(".../GunPoint/GunPoint_TRAIN.ts")  # (50, 150, 1), (50,) str
        db = human.points_database(X, y, fps=30.0)  # actions ("1", "2")

    Args:
      series: a list of n arrays (T_i, d), (T_i,) or (T_i, 1, 3) (ragged lengths allowed),
        or an array (n, T, d) or (n, T) (univariate); m, padded to 3-D with zeros as in
        ``from_points``. Non-finite frames are untracked.
      labels: (n,) one action label per series (constant over its frames), or one label for
        all. Ints are action indices; strings (e.g. ``load_ts`` classes) are mapped to the
        index of ``action_names``, by default the sorted distinct labels.
      fps: frame rate, Hz.
      subjects: optional subject id per series (n,), or one for all (default ``""``).
      action_names: optional action names (default: the string labels, or ``action_<k>``).
      lengths: optional (n,) frames to keep of each series (the rest is padding), each in
        1..T_i.

    Returns:
      A ``MotionDatabase`` on ``POINT_1`` whose demonstrations have positions (T_i, 1, 3).
    """
    if isinstance(series, np.ndarray) or not isinstance(series, Sequence):
        arr = np.asarray(series, np.float64)
        if arr.ndim not in (2, 3, 4):
            raise ValueError(
                "series must be a list of (T_i, d) arrays or an array (n, T, d) or (n, T), "
                f"got an array of shape {arr.shape}."
            )
        items = list(arr[..., None] if arr.ndim == 2 else arr)
    else:
        items = [np.asarray(s, np.float64) for s in series]
        items = [s[:, None] if s.ndim == 1 else s for s in items]
    n = len(items)
    if n == 0:
        raise ValueError("series is empty; a MotionDatabase needs at least one demonstration.")
    if lengths is not None:
        lengths = np.asarray(lengths)
        if lengths.shape != (n,) or not np.issubdtype(lengths.dtype, np.integer):
            raise ValueError(f"lengths must be ({n},) ints, one per series, got {lengths.shape}.")
        for i, (s, L) in enumerate(zip(items, lengths)):
            if not 1 <= L <= len(s):
                raise ValueError(f"lengths[{i}] = {L} must lie in 1..{len(s)} (series {i}).")
        items = [s[:L] for s, L in zip(items, lengths)]
    lab, names = _action_indices(labels, n, action_names)
    if subjects is None or isinstance(subjects, str):
        subjects = [subjects or ""] * n
    subjects = [str(s) for s in subjects]
    if len(subjects) != n:
        raise ValueError(f"subjects must hold one id per series ({n}), got {len(subjects)}.")
    demos = []
    for i, (s, a, subj) in enumerate(zip(items, lab, subjects)):
        try:
            demos.append(from_points(s, int(a), fps=fps, subject=subj))
        except ValueError as e:
            raise ValueError(f"series {i}: {e}") from None
    meta = dict(source="iamp_jax.human.points_database", n_series=n)
    return MotionDatabase(tuple(demos), POINT_1, names, meta)


def _travel(d: Demonstration, j: int) -> float:
    """Path length (m) of joint j over consecutive tracked frames (the truth when known)."""
    if d.truth is not None:
        x, ok = d.truth[:, j], np.ones(d.n_frames, bool)
    else:
        x, ok = d.positions[:, j], d.valid[:, j]
    both = ok[1:] & ok[:-1]
    return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=-1)[both]))


def to_points(db: MotionDatabase, joint: int | str | None = None) -> MotionDatabase:
    """Keep one joint of another skeleton's database, as a database on ``POINT_1``.

    Args:
      db: a ``MotionDatabase`` on any skeleton.
      joint: the joint to keep, by name or index; default: per demonstration, the hand
        joint (``db.skeleton.hands``) with the longer path (in the truth when the
        demonstration has it, else over consecutive tracked frames).

    Returns:
      A ``MotionDatabase`` on ``POINT_1`` with the same labels, action names, fps,
      subjects and objects, and the kept joint's positions, truth, valid and inferred
      masks. ``meta`` extends ``db.meta`` with ``to_points`` (the source skeleton and the
      joint kept per demonstration).
    """
    sk = db.skeleton
    if joint is not None:
        if isinstance(joint, str):
            j0 = sk.index(joint)
        elif isinstance(joint, int | np.integer) and 0 <= int(joint) < sk.n_joints:
            j0 = int(joint)
        else:
            raise ValueError(
                f"joint must be a joint name or an index in [0, {sk.n_joints}) of {sk.name}, "
                f"got {joint!r}."
            )
    elif not sk.hands:
        raise ValueError(f"skeleton {sk.name} lists no hand joints; pass joint=<name or index>.")
    demos, kept = [], []
    for d in db:
        j = j0 if joint is not None else max(sk.hands, key=lambda h: _travel(d, h))
        kept.append(sk.joints[j])
        demos.append(
            Demonstration(
                d.positions[:, [j]],
                d.labels,
                fps=d.fps,
                valid=d.valid[:, [j]],
                inferred=d.inferred[:, [j]],
                objects=d.objects,
                truth=None if d.truth is None else d.truth[:, [j]],
                subject=d.subject,
            )
        )
    meta = dict(db.meta, to_points=dict(skeleton=sk.name, joints=kept))
    return MotionDatabase(tuple(demos), POINT_1, db.action_names, meta)
