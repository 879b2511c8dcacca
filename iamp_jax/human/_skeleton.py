"""Skeleton: joint names, body segments and the spheres that cover them.

Every body segment ``(a, b)`` is a capsule: the points within ``r`` (its radius) of the
segment between joints a and b. It is covered by the chain rule that the robot capsules
use (``iamp_jax.robot.chain_cover``): k spheres centred at ``(1 - u) z_a + u z_b`` for
evenly spaced ``u`` in [0, 1] (both joints included, so both end caps are covered), with
spacing ``s = L / (k - 1)`` and radius ``sqrt(r^2 + (s / 2)^2)``. The point of the capsule
farthest from every centre lies midway between two of them, at ``sqrt(r^2 + (s/2)^2)``.

The sphere count must be static (the planner compiles once per shape), while the segment
length L depends on the subject and on the tracking noise. The rule: each segment has a
worst-case length ``L_max`` (``Skeleton.segment_max_lengths``); the count is
``k = ceil(L_max / r) + 1`` (spacing at most r) and the radius is computed for L_max,
``sqrt(r^2 + (L_max / (2 (k - 1)))^2)``, at most ``1.118 r``. Any pose whose segments are
no longer than L_max is then covered, whatever the subject. The presets take L_max from
the body fractions of docs/design.md §6 (upper arm 0.186 H, forearm 0.146 H, hand 0.108
H of which the wrist-to-hand-joint half 0.054 H, half shoulder width 0.1295 H, head
0.130 H plus 5 cm of neck) at ``MAX_SUBJECT_HEIGHT`` = 2.1 m, plus ``TRACKING_MARGIN`` =
5 cm for the stretch of a tracked segment by the per-joint Kinect bias (1.5 cm per axis
per joint, 2.4 sigma of the length change). The static worst case is preferred to radii
that follow the current segment length: it needs no per-time-step radii in the planner,
and it costs at most 12 % of radius over the exact chain for the actual length.

A degenerate segment ``(j, j)`` is one sphere of the segment radius at joint j (cover
count 1 for length 0, ``u = 0``, so the sphere's covariance is joint j's). It lets a
tracker that reports one point per frame (``POINT_1``) use the same machinery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Skeleton",
    "KINECT_UPPER_10",
    "FULL_BODY_21",
    "POINT_1",
    "POINT_RADIUS",
    "MAX_SUBJECT_HEIGHT",
    "TRACKING_MARGIN",
    "cover_count",
]

MAX_SUBJECT_HEIGHT = 2.1
"""Tallest subject (m) whose segments the preset sphere sets cover."""

TRACKING_MARGIN = 0.05
"""Extra segment length (m) for the stretch of a tracked segment by sensing bias."""


def cover_count(radius: float, max_length: float) -> int:
    """Spheres k of the chain that covers a capsule of radius r up to length L_max.

    ``k = ceil(L_max / r) + 1``, so that the spacing ``L_max / (k - 1)`` is at most r; a
    length of 0 (a degenerate segment, one point) needs 1 sphere.
    """
    if not radius > 0 or not max_length >= 0:
        raise ValueError("cover_count needs radius > 0 and max_length >= 0.")
    if max_length == 0:
        return 1
    return int(math.ceil(max_length / radius - 1e-9)) + 1


@dataclass(frozen=True)
class Skeleton:
    """A tracked skeleton: joints, and body segments covered by spheres (eqs. 8-9).

    Each segment ``(a, b)`` is a capsule of radius ``segment_radii[k]``, covered by
    ``segment_spheres[k]`` spheres whose centres are ``(1 - u) z_a + u z_b`` at evenly
    spaced u in [0, 1]. With ``segment_max_lengths`` (the presets) the sphere radius is
    the chain-cover radius for that worst-case length (see the module docstring), and
    every capsule no longer than it is covered; ``segment_spheres`` must then be at least
    ``cover_count(r, L_max)``. Without it (None) the spheres have the segment radius and
    nothing is guaranteed. A degenerate segment ``(j, j)`` is one sphere of the segment
    radius at joint j: it takes 1 sphere and a max length of 0.
    """

    name: str
    joints: tuple[str, ...]
    """Joint names, in the order of the joint axis of positions (J,)."""
    segments: tuple[tuple[int, int], ...]
    """Body segments as (joint a, joint b) index pairs; (j, j) is one sphere at joint j."""
    segment_radii: tuple[float, ...]
    """Sphere radius per segment, m."""
    segment_spheres: tuple[int, ...]
    """Number of spheres per segment (u evenly spaced in [0, 1])."""
    hands: tuple[int, ...]
    """Indices of the hand joints (used for hand-to-object features and MHD)."""
    segment_max_lengths: tuple[float, ...] | None = None
    """Worst-case length per segment, m, that the sphere chain covers (None: no cover)."""

    def __post_init__(self):
        J = len(self.joints)
        if len(set(self.joints)) != J:
            raise ValueError(f"skeleton {self.name!r} has duplicate joint names.")
        n = len(self.segments)
        if not (len(self.segment_radii) == len(self.segment_spheres) == n):
            raise ValueError("segments, segment_radii and segment_spheres must have equal lengths.")
        for k, (a, b) in enumerate(self.segments):
            if not (0 <= a < J and 0 <= b < J):
                raise ValueError(f"segment ({a}, {b}) is not a pair of joints of {J}.")
            if a == b and self.segment_spheres[k] != 1:
                raise ValueError(
                    f"segment {k} ({a}, {a}) is one point (a sphere at joint {a}); give it "
                    f"segment_spheres 1, got {self.segment_spheres[k]}."
                )
        if any(h < 0 or h >= J for h in self.hands):
            raise ValueError("hand indices out of range.")
        if self.segment_max_lengths is not None:
            if len(self.segment_max_lengths) != n:
                raise ValueError("segment_max_lengths must have one length per segment.")
            for k, (r, L, m) in enumerate(
                zip(self.segment_radii, self.segment_max_lengths, self.segment_spheres)
            ):
                a, b = self.segments[k]
                if (a == b) != (L == 0):
                    raise ValueError(
                        f"segment {k} {self.segments[k]} has max length {L} m: a degenerate "
                        "segment (j, j) takes max length 0, a segment of two joints one > 0."
                    )
                need = cover_count(r, L)
                if m < need:
                    raise ValueError(
                        f"segment {k} {self.segments[k]} needs at least {need} spheres to "
                        f"cover length {L} m at radius {r} m (spacing <= radius); got {m}."
                    )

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
          ``(joint_a (H,), joint_b (H,), u (H,), radius (H,))`` for the H body spheres,
          ``H = sum(segment_spheres)``; radii in m. With ``segment_max_lengths`` the
          radius is ``sqrt(r^2 + (L_max / (2 (k - 1)))^2)``: the spheres cover every
          point within r of the segment (end caps included) when the segment is no longer
          than L_max. A degenerate segment ``(j, j)`` gives one sphere at joint j with
          ``u = 0`` and the segment radius (its covariance is then joint j's alone).
        """
        lmax = self.segment_max_lengths or (None,) * len(self.segments)
        ja, jb, us, rs = [], [], [], []
        for (a, b), r, k, L in zip(self.segments, self.segment_radii, self.segment_spheres, lmax):
            if a == b:
                u, rad = np.array([0.0]), r
            else:
                u = np.linspace(0.0, 1.0, k) if k > 1 else np.array([0.5])
                rad = r if L is None else math.sqrt(r * r + (L / (2 * (k - 1))) ** 2)
            ja += [a] * len(u)
            jb += [b] * len(u)
            us += list(u)
            rs += [rad] * len(u)
        return np.array(ja), np.array(jb), np.array(us), np.array(rs)


def _preset(name, joints, segments, radii, fractions, extra, hands) -> Skeleton:
    """A covering preset: L_max = f H_max + extra + margin per segment."""
    lmax = tuple(
        round(f * MAX_SUBJECT_HEIGHT + e + TRACKING_MARGIN, 4) for f, e in zip(fractions, extra)
    )
    counts = tuple(cover_count(r, L) for r, L in zip(radii, lmax))
    return Skeleton(name, joints, segments, radii, counts, hands, lmax)


KINECT_UPPER_10 = _preset(
    "KINECT_UPPER_10",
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
    radii=(0.11, 0.09, 0.09, 0.06, 0.06, 0.05, 0.05, 0.05, 0.05),
    # head + neck, half shoulder width (+2 cm drop), upper arm, forearm, wrist to hand joint
    fractions=(0.130, 0.1295, 0.1295, 0.186, 0.186, 0.146, 0.146, 0.054, 0.054),
    extra=(0.05, 0.02, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    hands=(8, 9),
)
"""The paper's upper-body skeleton (10 joints, xi is 30-dimensional); 61 covering spheres."""

FULL_BODY_21 = _preset(
    "FULL_BODY_21",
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
    radii=(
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
    # Winter's tables: head 0.130, neck 0.05, shoulder (0.818) to hip (0.530) split in
    # halves, half shoulder width 0.1295, arm as above, half hip width 0.1, thigh 0.245
    # (hip 0.530 to knee 0.285), shank 0.246 (to ankle 0.039), foot length 0.152
    fractions=(
        0.130,
        0.05,
        0.15,
        0.15,
        0.1295,
        0.1295,
        0.186,
        0.186,
        0.146,
        0.146,
        0.054,
        0.054,
        0.1,
        0.1,
        0.245,
        0.245,
        0.246,
        0.246,
        0.152,
        0.152,
    ),
    extra=(0.0,) * 4 + (0.02, 0.02) + (0.0,) * 14,
    hands=(11, 12),
)
"""The paper's full-body skeleton (21 joints, xi is 63-dimensional)."""

POINT_RADIUS = 0.05 + TRACKING_MARGIN
"""Radius (m) of the one sphere of ``POINT_1``: 10 cm."""
# Why 10 cm: the hand capsules of the presets have radius 0.05 m, and a single tracked
# point (a wrist marker, a hand centroid) says neither how the hand extends from it nor
# exactly where on the hand it sits, so the sphere adds TRACKING_MARGIN (5 cm, the stretch
# the presets allow for sensing bias) to that hand radius. This is no guaranteed cover in
# the sense of the presets: the presets' wrist-to-hand capsule reaches 0.054 H (8-11 cm)
# plus 5 cm from the hand joint, and a point tracker reports no forearm at all. Users who
# need the arm covered track a skeleton.

POINT_1 = Skeleton(
    "POINT_1",
    joints=("hand",),
    segments=((0, 0),),
    segment_radii=(POINT_RADIUS,),
    segment_spheres=(1,),
    hands=(0,),
    segment_max_lengths=(0.0,),
)
"""One tracked point per frame (a wrist marker, a hand position): joint ``"hand"``, the
hand joint, covered by one sphere of radius ``POINT_RADIUS`` = 0.10 m at the point (xi is
3-dimensional). See ``from_points``, ``points_database`` and ``to_points``."""
