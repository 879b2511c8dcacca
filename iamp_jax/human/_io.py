"""Loaders and writers for demonstrations.

Formats
-------
NPZ (``save_npz`` / ``load_npz``): arrays ``positions`` (T, J, 3) m, ``labels`` (T,) int,
optional ``valid`` (T, J) bool, ``inferred`` (T, J) bool, ``objects`` (O, 3) m, ``truth``
(T, J, 3) m, and scalars ``fps`` (Hz) and ``subject`` (str).

CSV (``save_csv`` / ``load_csv``): a header line, then one row per frame::

    label,head_x,head_y,head_z,shoulder_center_x,...,hand_right_z
    0,0.61,0.02,0.41,...

in the skeleton's joint order; an empty or ``nan`` field marks an untracked joint.

Kinect text (``load_kinect_text``): whitespace-separated, one joint per line as
``x y z [confidence]``, ``n_joints`` consecutive lines per frame (the layout written by
common Kinect dataset tools, e.g. MSR Action3D's ``*_skeleton.txt``). A confidence of 0,
or a line of zeros, marks the joint untracked. Coordinates are converted to the robot's
world frame with an optional 4x4 ``camera_to_world`` transform.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._data import Demonstration
from ._skeleton import Skeleton

__all__ = ["save_npz", "load_npz", "save_csv", "load_csv", "load_kinect_text", "load_ts"]


def _file(path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no such file: {path}")
    return path


def save_npz(demo: Demonstration, path) -> Path:
    """Write one demonstration in the NPZ format (see module docstring)."""
    arrays = {
        k: getattr(demo, k)
        for k in ("positions", "labels", "valid", "inferred", "objects", "truth")
    }
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez_compressed(path, fps=demo.fps, subject=demo.subject, **arrays)
    return Path(path)


def load_npz(path) -> Demonstration:
    """Read one demonstration from the NPZ format (see module docstring)."""
    path = _file(path)
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:
        raise ValueError(f"{path} is not a readable .npz file ({e}).") from None
    with z:
        missing = {"positions", "labels"} - set(z.files)
        if missing:
            raise ValueError(f"{path} lacks the arrays {sorted(missing)}.")
        kw = {
            k: z[k]
            for k in ("positions", "labels", "valid", "inferred", "objects", "truth")
            if k in z.files
        }
        fps = float(z["fps"]) if "fps" in z.files else 15.0
        subject = str(z["subject"]) if "subject" in z.files else path.stem
    return Demonstration(fps=fps, subject=subject, **kw)


def save_csv(demo: Demonstration, skeleton: Skeleton, path) -> Path:
    """Write one demonstration in the CSV format (untracked joints as ``nan``)."""
    cols = ["label"] + [f"{j}_{a}" for j in skeleton.joints for a in "xyz"]
    pos = np.where(demo.valid[..., None], demo.positions, np.nan).reshape(demo.n_frames, -1)
    data = np.concatenate([demo.labels[:, None].astype(np.float64), pos], axis=1)
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.6g")
    return Path(path)


def load_csv(
    path, skeleton: Skeleton, fps: float = 15.0, subject: str | None = None
) -> Demonstration:
    """Read one demonstration from the CSV format; columns are matched by name."""
    path = _file(path)
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    if not header or header[0] != "label":
        raise ValueError(f"{path}: the first column must be 'label', got {header[:1]}.")
    want = [f"{j}_{a}" for j in skeleton.joints for a in "xyz"]
    missing = [c for c in want if c not in header]
    if missing:
        raise ValueError(
            f"{path} lacks columns {missing[:6]}{'...' if len(missing) > 6 else ''} of "
            f"skeleton {skeleton.name}."
        )
    data = np.genfromtxt(path, delimiter=",", skip_header=1, ndmin=2)
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: rows have {data.shape[1]} fields, the header {len(header)}.")
    labels = data[:, 0]
    if np.any(~np.isfinite(labels)):
        raise ValueError(f"{path}: every row needs a label.")
    idx = [header.index(c) for c in want]
    pos = data[:, idx].reshape(len(data), skeleton.n_joints, 3)
    valid = np.all(np.isfinite(pos), axis=-1)
    return Demonstration(
        pos,
        labels.astype(np.int64),
        fps=fps,
        valid=valid,
        subject=subject if subject is not None else path.stem,
    )


def load_kinect_text(
    path,
    n_joints: int,
    fps: float = 15.0,
    labels=0,
    camera_to_world=None,
    joint_order=None,
    subject: str | None = None,
) -> Demonstration:
    """Read a Kinect skeleton text file (one ``x y z [confidence]`` line per joint).

    Args:
      path: the file.
      n_joints: joints per frame in the file (e.g. 20 for MSR Action3D).
      fps: frame rate, Hz.
      labels: one int label for the whole file, or a (T,) array.
      camera_to_world: optional (4, 4) transform applied to the positions.
      joint_order: optional list of file joint indices to keep, in skeleton order (to map a
        20-joint file onto ``KINECT_UPPER_10``, say).
      subject: subject id (default: the file name).
    """
    path = _file(path)
    try:
        rows = np.loadtxt(path, ndmin=2)
    except ValueError as e:
        raise ValueError(f"{path} is not whitespace-separated numbers ({e}).") from None
    if rows.shape[1] not in (3, 4):
        raise ValueError(f"{path}: expected 3 or 4 numbers per line, got {rows.shape[1]}.")
    if len(rows) % n_joints:
        raise ValueError(
            f"{path} has {len(rows)} lines, not a multiple of n_joints={n_joints}; check the "
            "joint count of the tracker that wrote it."
        )
    T = len(rows) // n_joints
    frames = rows.reshape(T, n_joints, rows.shape[1])
    pos = frames[..., :3].copy()
    valid = ~np.all(pos == 0.0, axis=-1)
    if rows.shape[1] == 4:
        valid &= frames[..., 3] > 0
    if camera_to_world is not None:
        M = np.asarray(camera_to_world, np.float64)
        if M.shape != (4, 4):
            raise ValueError(f"camera_to_world must be (4, 4), got {M.shape}.")
        pos = pos @ M[:3, :3].T + M[:3, 3]
    if joint_order is not None:
        joint_order = list(joint_order)
        if max(joint_order) >= n_joints or min(joint_order) < 0:
            raise ValueError(f"joint_order indices must lie in [0, {n_joints}).")
        pos, valid = pos[:, joint_order], valid[:, joint_order]
    lab = np.broadcast_to(np.asarray(labels, np.int64), (T,)).copy()
    return Demonstration(pos, lab, fps=fps, valid=valid, subject=subject or path.stem)


def load_ts(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a UCR/UEA ``.ts`` file (e.g. the GunPoint set bundled with sktime).

    Equal-length series only; ``:`` separates dimensions and the last field is the class.

    Returns:
      ``(X (n, T, d) float64, y (n,) str)``.
    """
    path = _file(path)
    X, y, in_data = [], [], False
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.lower().startswith("@data"):
            in_data = True
            continue
        if not in_data or line.startswith("@"):
            continue
        *dims, label = line.split(":")
        X.append([[float(v) if v != "?" else np.nan for v in d.split(",")] for d in dims])
        y.append(label)
    if not X:
        raise ValueError(f"{path} has no @data section with series.")
    lengths = {len(d) for s in X for d in s}
    if len(lengths) != 1:
        raise ValueError(f"{path} holds series of unequal lengths {sorted(lengths)[:5]}.")
    return np.transpose(np.asarray(X, np.float64), (0, 2, 1)), np.asarray(y)
