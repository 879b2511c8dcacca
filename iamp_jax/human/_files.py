"""A ``MotionDatabase`` from demonstration files, as ``iamp train`` reads them.

One call takes a list of files of one format family and returns the training set:

- ``.npz`` (``load_npz``), ``.csv`` (``load_csv``: the skeleton's joint columns, matched
  by name, so a one-point tracker writes ``label,hand_x,hand_y,hand_z``) and Kinect
  ``.txt`` (``load_kinect_text`` with the skeleton's joint count): one demonstration per
  file;
- ``.ts`` (UCR/UEA, ``load_ts``, e.g. sktime's GunPoint): a whole set of one-point
  series per file, one demonstration per series on ``POINT_1`` (``points_database``),
  the class strings as action names. ``.ts`` files cannot be mixed with the others;
- a rosbag2 folder (``ros.read_skeleton``, extra ``[ros]``): the skeleton frames on one
  ``geometry_msgs/msg/PoseArray`` topic (``topic``, joint order ``joint_order``), one
  demonstration per bag.

Subjects decide the predictor's cross-subject validation (``IntentionPredictor.fit``
holds out whole subjects), so say who is who: ``subjects="folder"`` names each
demonstration's subject after the folder its file is in (one folder per person),
``"file"`` (default) after the file name (the loaders' default; an ``.npz`` keeps the
subject it stores). A ``.ts`` file's series all get the subject of the file.

A folder in ``paths`` stands for every demonstration file under it (recursively, in
sorted order, hidden names skipped), so ``load_database(["recordings"],
subjects="folder")`` reads a tree of one folder per person.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ._data import MotionDatabase
from ._io import load_csv, load_kinect_text, load_npz, load_ts
from ._points import points_database
from ._skeleton import FULL_BODY_21, KINECT_UPPER_10, POINT_1, Skeleton

__all__ = ["load_database", "skeleton_named", "DEMONSTRATION_SUFFIXES"]

DEMONSTRATION_SUFFIXES = (".npz", ".csv", ".txt", ".ts")
"""The file formats ``load_database`` reads."""

SUBJECT_RULES = ("file", "folder")
"""What names each demonstration's subject (``load_database(subjects=)``)."""

_PRESETS = {s.name: s for s in (KINECT_UPPER_10, FULL_BODY_21, POINT_1)}
SKELETON_NAMES = tuple(_PRESETS)
"""The skeleton presets ``skeleton_named`` knows."""


def _subject(path: Path, rule: str) -> str:
    return path.parent.resolve().name if rule == "folder" else path.stem


def _is_bag(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _expand(paths) -> list[Path]:
    """The files ``paths`` name: a folder gives the demonstration files under it (a
    rosbag2 folder stands for itself)."""
    files = []
    for p in map(Path, paths):
        if not p.is_dir() or _is_bag(p):
            files.append(p)
            continue
        visible = [f for f in p.rglob("*")
                   if not any(part.startswith(".") for part in f.relative_to(p).parts)]  # fmt: skip
        bags = [f for f in visible if _is_bag(f)]
        found = sorted(
            [f for f in visible
             if f.is_file() and f.suffix.lower() in DEMONSTRATION_SUFFIXES
             and not any(b in f.parents for b in bags)] + bags
        )  # fmt: skip
        if not found:
            raise ValueError(
                f"folder {p} holds no demonstration files "
                f"({', '.join(DEMONSTRATION_SUFFIXES)}, rosbag2 folders)."
            )
        files += found
    return files


def load_database(
    paths,
    skeleton: Skeleton | None = None,
    fps: float = 15.0,
    subjects: str = "file",
    action_names=None,
    topic: str = "/skeleton",
    joint_order=None,
) -> MotionDatabase:
    """Read demonstration files into one ``MotionDatabase``.

    Args:
      paths: file or folder paths (str or Path); the files all ``.ts`` or none (module
        docstring). A folder stands for the demonstration files under it.
      skeleton: the joints the files hold (default ``KINECT_UPPER_10``; ``POINT_1`` for a
        tracker that gives one point per frame). ``.ts`` files are always ``POINT_1``.
      fps: frame rate, Hz (``.npz`` files and rosbag2 folders carry their own).
      subjects: "file" or "folder": what names each demonstration's subject.
      action_names: optional action names, index by index (a fitted predictor's
        ``action_names_``, to read test files the way it was trained): a ``.ts`` file's
        class strings are looked up in them, and the other formats' int labels must lie
        below their count. Default: a ``.ts`` set's sorted classes, else ``action_<k>``.
      topic: a rosbag2's skeleton topic (``geometry_msgs/msg/PoseArray``).
      joint_order: a rosbag2's joint names, pose by pose (default: the skeleton's).

    Returns:
      The database; ``meta["files"]`` lists the files read.

    Raises:
      ValueError: an unknown format or subject rule, a missing or unreadable file, a
        folder without demonstration files, ``.ts``
        mixed with other formats or given a skeleton other than ``POINT_1``, or a file whose
        joints do not match the skeleton (the message names the file).
    """
    if subjects not in SUBJECT_RULES:
        raise ValueError(f"subjects must be one of {SUBJECT_RULES}, got {subjects!r}.")
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a positive frame rate in Hz, got {fps}.")
    files = _expand(paths)
    if not files:
        raise ValueError("no demonstration files given.")
    for f in files:
        if _is_bag(f):
            continue
        if f.suffix.lower() not in DEMONSTRATION_SUFFIXES:
            raise ValueError(
                f"{f}: unknown demonstration format {f.suffix!r}; use one of "
                f"{', '.join(DEMONSTRATION_SUFFIXES)}."
            )
        if not f.is_file():
            raise ValueError(f"no such file: {f}")
    meta = {"files": [str(f) for f in files]}
    n_ts = sum(f.suffix.lower() == ".ts" for f in files)
    if n_ts:
        if n_ts < len(files):
            raise ValueError(
                "a .ts file holds a whole set of series; pass .ts files alone, not mixed "
                "with .npz, .csv or .txt demonstrations."
            )
        if skeleton is not None and skeleton.n_joints != 1:
            raise ValueError(
                f".ts series are one point per frame (POINT_1), not {skeleton.name}; "
                "drop the skeleton or pass POINT_1."
            )
        series, labels, who = [], [], []
        for f in files:
            X, y = load_ts(f)
            series += list(X)
            labels += list(y)
            who += [_subject(f, subjects)] * len(X)
        db = points_database(
            series, np.asarray(labels), fps=fps, subjects=who, action_names=action_names
        )
        return dataclasses.replace(db, meta=meta)
    skeleton = KINECT_UPPER_10 if skeleton is None else skeleton
    demos = []
    for f in files:
        suffix, who = f.suffix.lower(), _subject(f, subjects)
        if _is_bag(f):
            from ..ros import read_skeleton

            d = read_skeleton(f, skeleton, topic=topic, joint_order=joint_order, subject=who)
        elif suffix == ".npz":
            d = load_npz(f)
            d = dataclasses.replace(d, subject=who) if subjects == "folder" else d
        elif suffix == ".csv":
            d = load_csv(f, skeleton, fps=fps, subject=who)
        else:
            d = load_kinect_text(f, skeleton.n_joints, fps=fps, subject=who)
        if d.n_joints != skeleton.n_joints:
            raise ValueError(
                f"{f} holds {d.n_joints} joints per frame but skeleton {skeleton.name} has "
                f"{skeleton.n_joints}; pass the matching skeleton"
                f"{' (POINT_1 for one point per frame)' if d.n_joints == 1 else ''}."
            )
        demos.append(d)
    return MotionDatabase(tuple(demos), skeleton, tuple(action_names or ()), meta=meta)


def skeleton_named(name: str) -> Skeleton:
    """The skeleton preset called ``name`` (``KINECT_UPPER_10``, ``FULL_BODY_21``, ``POINT_1``)."""
    if name not in _PRESETS:
        raise ValueError(f"unknown skeleton {name!r}; choose from {sorted(_PRESETS)}.")
    return _PRESETS[name]
