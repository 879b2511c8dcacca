"""Skeleton: joint names, body segments and their collision spheres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Skeleton", "KINECT_UPPER_10", "FULL_BODY_21"]


@dataclass(frozen=True)
class Skeleton:
    """A tracked skeleton: joints, and body segments covered by spheres (eqs. 8-9).

    Each segment ``(a, b)`` carries ``segment_spheres[k]`` spheres of radius
    ``segment_radii[k]`` whose centres are ``(1 - u) z_a + u z_b`` at evenly spaced u.
    """

    name: str
    joints: tuple[str, ...]
    """Joint names, in the order of the joint axis of positions (J,)."""
    segments: tuple[tuple[int, int], ...]
    """Body segments as (joint a, joint b) index pairs."""
    segment_radii: tuple[float, ...]
    """Sphere radius per segment, m."""
    segment_spheres: tuple[int, ...]
    """Number of spheres per segment (u evenly spaced in [0, 1])."""
    hands: tuple[int, ...]
    """Indices of the hand joints (used for hand-to-object features and MHD)."""

    def __post_init__(self):
        J = len(self.joints)
        if len(set(self.joints)) != J:
            raise ValueError(f"skeleton {self.name!r} has duplicate joint names.")
        n = len(self.segments)
        if not (len(self.segment_radii) == len(self.segment_spheres) == n):
            raise ValueError("segments, segment_radii and segment_spheres must have equal lengths.")
        for a, b in self.segments:
            if not (0 <= a < J and 0 <= b < J) or a == b:
                raise ValueError(f"segment ({a}, {b}) is not a pair of distinct joints of {J}.")
        if any(h < 0 or h >= J for h in self.hands):
            raise ValueError("hand indices out of range.")

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        """Rebuild from ``dataclasses.asdict`` output (lists back to tuples)."""

        def tup(v):
            return tuple(tup(x) for x in v) if isinstance(v, list | tuple) else v

        return cls(**{k: tup(v) for k, v in d.items()})

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def index(self, joint: str) -> int:
        """Index of a joint by name (ValueError listing the names if unknown)."""
        try:
            return self.joints.index(joint)
        except ValueError:
            raise ValueError(f"unknown joint {joint!r}; {self.name} has {self.joints}.") from None

    def sphere_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Interpolation of every body sphere between its two joints (eqs. 8-9).

        Returns:
          ``(joint_a (H,), joint_b (H,), u (H,), radius (H,))`` for the H body spheres.
        """
        ja, jb, us, rs = [], [], [], []
        for (a, b), r, k in zip(self.segments, self.segment_radii, self.segment_spheres):
            u = np.linspace(0.0, 1.0, k) if k > 1 else np.array([0.5])
            ja += [a] * len(u)
            jb += [b] * len(u)
            us += list(u)
            rs += [r] * len(u)
        return np.array(ja), np.array(jb), np.array(us), np.array(rs)


KINECT_UPPER_10 = Skeleton(
    name="KINECT_UPPER_10",
    joints=(
        "head",
        "shoulder_center",
        "shoulder_left",
        "shoulder_right",
        "elbow_left",
        "elbow_right",
        "wrist_left",
        "wrist_right",
        "hand_left",
        "hand_right",
    ),
    segments=((0, 1), (1, 2), (1, 3), (2, 4), (3, 5), (4, 6), (5, 7), (6, 8), (7, 9)),
    segment_radii=(0.11, 0.09, 0.09, 0.06, 0.06, 0.05, 0.05, 0.05, 0.05),
    segment_spheres=(2, 2, 2, 3, 3, 3, 3, 2, 2),
    hands=(8, 9),
)
"""The paper's upper-body skeleton (10 joints, xi is 30-dimensional)."""

FULL_BODY_21 = Skeleton(
    name="FULL_BODY_21",
    joints=(
        "head",
        "neck",
        "spine_shoulder",
        "spine_mid",
        "spine_base",
        "shoulder_left",
        "shoulder_right",
        "elbow_left",
        "elbow_right",
        "wrist_left",
        "wrist_right",
        "hand_left",
        "hand_right",
        "hip_left",
        "hip_right",
        "knee_left",
        "knee_right",
        "ankle_left",
        "ankle_right",
        "foot_left",
        "foot_right",
    ),
    segments=(
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 4),
        (2, 5),
        (2, 6),
        (5, 7),
        (6, 8),
        (7, 9),
        (8, 10),
        (9, 11),
        (10, 12),
        (4, 13),
        (4, 14),
        (13, 15),
        (14, 16),
        (15, 17),
        (16, 18),
        (17, 19),
        (18, 20),
    ),
    segment_radii=(
        0.11,
        0.08,
        0.14,
        0.14,
        0.09,
        0.09,
        0.06,
        0.06,
        0.05,
        0.05,
        0.05,
        0.05,
        0.08,
        0.08,
        0.08,
        0.08,
        0.06,
        0.06,
        0.05,
        0.05,
    ),
    segment_spheres=(2, 1, 2, 2, 2, 2, 3, 3, 3, 3, 2, 2, 1, 1, 4, 4, 4, 4, 2, 2),
    hands=(11, 12),
)
"""The paper's full-body skeleton (21 joints, xi is 63-dimensional)."""
