"""Demonstrations and the motion database L = {(xi, F, a^h)} (paper III.A)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._archive import read_archive, write_archive
from ._skeleton import FULL_BODY_21, KINECT_UPPER_10, Skeleton

__all__ = ["Demonstration", "MotionDatabase", "FORMAT_VERSION"]

FORMAT_VERSION = 1
"""Version of the ``MotionDatabase.save`` file format."""

PRESETS = {s.name: s for s in (KINECT_UPPER_10, FULL_BODY_21)}


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded demonstration.

    Positions are metres in the robot's world frame. Frames where a joint was not tracked
    have ``valid[t, j] = False``; their positions may hold anything (NaN included).
    """

    positions: np.ndarray
    """(T, J, 3) joint positions, m."""
    labels: np.ndarray
    """(T,) int current action label per frame (index into the database's action names)."""
    fps: float = 15.0
    """Frame rate, Hz."""
    valid: np.ndarray | None = None
    """(T, J) bool tracking-valid mask (default: finite positions)."""
    inferred: np.ndarray | None = None
    """(T, J) bool low-confidence ("inferred") joints; they count as valid."""
    objects: np.ndarray | None = None
    """(O, 3) task object positions, m (for hand-to-object features)."""
    truth: np.ndarray | None = None
    """(T, J, 3) noise-free positions when known (synthetic data), m."""
    subject: str = ""
    """Subject identifier (for held-out-subject splits)."""

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[-1] != 3:
            raise ValueError(f"positions must have shape (T, J, 3), got {pos.shape}.")
        T, J, _ = pos.shape
        if T < 1:
            raise ValueError("a demonstration needs at least one frame.")
        labels = np.asarray(self.labels)
        if labels.shape != (T,):
            raise ValueError(
                f"labels must have shape ({T},) to match positions, got {labels.shape}."
            )
        if not np.issubdtype(labels.dtype, np.integer):
            if not np.all(np.equal(np.mod(labels, 1), 0)):
                raise ValueError("labels must be integer action indices.")
            labels = labels.astype(np.int64)
        if np.any(labels < 0):
            raise ValueError("labels must be >= 0.")
        if not float(self.fps) > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}.")
        valid = (
            np.all(np.isfinite(pos), axis=-1)
            if self.valid is None
            else np.asarray(self.valid, bool)
        )
        if valid.shape != (T, J):
            raise ValueError(f"valid must have shape ({T}, {J}), got {valid.shape}.")
        if not np.all(np.isfinite(pos[valid])):
            raise ValueError(
                "positions contain NaN or inf at frames marked valid; mark them invalid "
                "(valid[t, j] = False) or fix the data."
            )
        inferred = (
            np.zeros((T, J), bool) if self.inferred is None else np.asarray(self.inferred, bool)
        )
        if inferred.shape != (T, J):
            raise ValueError(f"inferred must have shape ({T}, {J}), got {inferred.shape}.")
        objects = (
            None if self.objects is None else np.asarray(self.objects, np.float64).reshape(-1, 3)
        )
        truth = None if self.truth is None else np.asarray(self.truth, np.float64)
        if truth is not None and truth.shape != pos.shape:
            raise ValueError(f"truth must have shape {pos.shape}, got {truth.shape}.")
        for k, v in dict(
            positions=pos,
            labels=labels,
            valid=valid,
            inferred=inferred,
            objects=objects,
            truth=truth,
            fps=float(self.fps),
        ).items():
            object.__setattr__(self, k, v)

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_joints(self) -> int:
        return self.positions.shape[1]

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.n_frames / self.fps


@dataclass(frozen=True, eq=False)
class MotionDatabase:
    """The training set: demonstrations, their skeleton and the action names."""

    demonstrations: tuple[Demonstration, ...]
    skeleton: Skeleton = KINECT_UPPER_10
    action_names: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)
    """Free-form provenance (generator parameters, source files)."""

    def __post_init__(self):
        demos = tuple(self.demonstrations)
        if not demos:
            raise ValueError("a MotionDatabase needs at least one demonstration.")
        J = self.skeleton.n_joints
        for i, d in enumerate(demos):
            if d.n_joints != J:
                raise ValueError(
                    f"demonstration {i} has {d.n_joints} joints but skeleton "
                    f"{self.skeleton.name} has {J}; pick the matching Skeleton preset."
                )
        n_labels = max(int(d.labels.max()) for d in demos) + 1
        names = tuple(self.action_names) or tuple(f"action_{k}" for k in range(n_labels))
        if len(names) < n_labels:
            raise ValueError(
                f"labels go up to {n_labels - 1} but only {len(names)} action names were given."
            )
        object.__setattr__(self, "demonstrations", demos)
        object.__setattr__(self, "action_names", names)

    def __len__(self) -> int:
        return len(self.demonstrations)

    def __iter__(self):
        return iter(self.demonstrations)

    def __getitem__(self, i):
        return self.demonstrations[i]

    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    @property
    def subjects(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(d.subject for d in self.demonstrations))

    def split_by_subject(self, test_subjects) -> tuple[MotionDatabase, MotionDatabase]:
        """(train, test) databases; ``test_subjects`` is an iterable of subject ids."""
        test_subjects = set(test_subjects)
        unknown = test_subjects - set(self.subjects)
        if unknown:
            raise ValueError(f"unknown subjects {sorted(unknown)}; known: {self.subjects}.")
        train = [d for d in self if d.subject not in test_subjects]
        test = [d for d in self if d.subject in test_subjects]
        return (
            dataclasses.replace(self, demonstrations=tuple(train)),
            dataclasses.replace(self, demonstrations=tuple(test)),
        )

    # ---- persistence ---------------------------------------------------------------

    def save(self, path) -> Path:
        """Write an ``.npz`` file: versioned, with a SHA-256 checksum of the arrays."""
        arrays: dict[str, np.ndarray] = {}
        for i, d in enumerate(self.demonstrations):
            for k in ("positions", "labels", "valid", "inferred", "objects", "truth"):
                v = getattr(d, k)
                if v is not None:
                    arrays[f"d{i}_{k}"] = v
        header = dict(
            skeleton=dataclasses.asdict(self.skeleton),
            action_names=list(self.action_names),
            demos=[dict(fps=d.fps, subject=d.subject) for d in self.demonstrations],
            meta=self.meta,
        )
        return write_archive(path, "iamp_jax.MotionDatabase", FORMAT_VERSION, header, arrays)

    @classmethod
    def load(cls, path) -> MotionDatabase:
        """Read a file written by ``save``; ValueError on a corrupt or mismatched file."""
        header, arrays = read_archive(path, "iamp_jax.MotionDatabase", FORMAT_VERSION)
        sk = header["skeleton"]
        skeleton = Skeleton.from_dict(sk)
        demos = []
        for i, info in enumerate(header["demos"]):
            kw = {
                k: arrays.get(f"d{i}_{k}")
                for k in ("positions", "labels", "valid", "inferred", "objects", "truth")
            }
            demos.append(Demonstration(fps=info["fps"], subject=info["subject"], **kw))
        return cls(tuple(demos), skeleton, tuple(header["action_names"]), header.get("meta", {}))
