"""The robot's committed joint trajectory: a quintic spline through the planner's waypoints.

Each replanning step replaces the part of the track from the new plan's first waypoint on
(ITOMP interleaving, paper V). The robot executes, per joint, the quintic spline through
the waypoints that

- starts with the track's own position, velocity and acceleration at the first waypoint
  (so the executed motion is C^2 across every replanning junction);
- is C^4 at the interior waypoints (position, velocity, acceleration, jerk and snap
  continuous);
- ends at rest (velocity and acceleration 0) at the last waypoint, and holds there.

That is 6 (T - 1) conditions for the 6 (T - 1) coefficients of T - 1 quintic pieces:
2 (T - 1) interpolation, 4 (T - 2) continuity and 4 boundary conditions, one dense solve
(about 0.1-0.2 ms for 16 waypoints and 7 joints). It is the minimum-jerk interpolant (it
minimises ``int sum_j qddd_j^2 dt`` through the waypoints with these end states).

Why not a clamped cubic, the minimiser of eq. 12's ``int qdd^2`` itself: it has one
boundary condition per end, so its acceleration jumps at every replanning junction and
where it comes to rest, the corners eq. 12 should not measure. On the 45 plans one
closed-loop episode committed (1x4 scene, delta 0.99, seed 0, 30 s) the two overshoot
alike: the quintic left each interval's waypoint range by 6.6 mrad at the 95th percentile
and 14 mrad at most (the cubic 4.1 and 16 mrad); its peak velocity was 0.84 of the limit
(the cubic's 0.71, the waypoints' finite differences 0.69), and its acceleration integral
1.3x the cubic's. Eq. 12 of the spline converges as the sampling shrinks (1.05, 1.35,
1.41 at 0.05, 0.02, 0.01 s; 1.43 exactly), where the linear interpolation of the same
waypoints grows like its corners, 1 / dt (0.94, 2.2, 4.4).

From rest, the spline's acceleration over the first interval is about 3x the planner's
finite-difference estimate (which takes the start as a velocity jump over one interval),
and likewise where it comes to rest, so an ok plan near the acceleration limits can fail
as executed. The spline is not what ``planner.verify`` certifies by default (the linear
interpolation of the waypoints): pass ``Track.spline(times, q).motion()`` as its
``executed`` argument to check the motion as executed (the closed loop does, before every
commit, and brakes when it fails).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import jax.numpy as jnp
import numpy as np

from .. import planner

__all__ = ["Spline", "Track"]

DEGREE = 5
"""Degree of the executed polynomial pieces (quintic)."""

_START_TOL = 1e-3
"""rad: the largest mismatch allowed between a commit's first waypoint and the track's own
position there (float32 round-off is about 1e-7 rad)."""


@dataclass(frozen=True)
class Spline:
    """A piecewise polynomial in time: ``q(times[i] + s) = sum_m coeffs[i, m] s^m`` for
    ``0 <= s <= times[i + 1] - times[i]``; it holds its end values outside ``times``."""

    times: np.ndarray
    """(K,) knot times, strictly increasing, s."""
    coeffs: np.ndarray
    """(K - 1, DEGREE + 1, dof) power-basis coefficients of each piece in the time since
    its first knot, rad / s^m."""

    def motion(self) -> planner.ExecutedMotion:
        """The pieces as ``planner.verify``'s ``executed`` argument (float32)."""
        return planner.ExecutedMotion(coeffs=jnp.asarray(self.coeffs, jnp.float32))

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """(dof,) or (N, dof): the ``order``-th time derivative at time(s) t (0, 1 or 2:
        rad, rad/s, rad/s^2); before the first knot and after the last the spline holds
        its position (derivatives 0)."""
        t = np.asarray(t, np.float64)
        flat = np.atleast_1d(t)
        i = np.clip(np.searchsorted(self.times, flat, side="right") - 1, 0, len(self.coeffs) - 1)
        h = self.times[i + 1] - self.times[i]
        s = np.clip(flat - self.times[i], 0.0, h)
        out = _eval(self.coeffs[i], s, order)
        if order:
            outside = (flat < self.times[0]) | (flat > self.times[-1])
            out[outside] = 0.0
        return out[0] if t.ndim == 0 else out


def _eval(c, s, order):
    """Derivative ``order`` of polynomials c (N, M + 1, dof) at s (N,), by Horner."""
    M = c.shape[1] - 1
    out = np.zeros((c.shape[0], c.shape[2]))
    for m in range(M, order - 1, -1):
        out = out * s[:, None] + math.perm(m, order) * c[:, m]
    return out


@lru_cache(maxsize=8)
def _structure(P: int):
    """The matrix of the quintic spline's linear system for P pieces without the entries
    that depend on the knot spacing; their (row, column, k, i) and k!.

    Unknowns: ``a[i, m]``, piece i's coefficients in its normalised time ``u = s / h_i``
    (column 6 i + m). Rows: ``a[i, 0] = q_i`` and ``sum_m a[i, m] = q_{i+1}`` (2 P); at each
    interior knot and derivative order k = 1..4, ``sum_m m!/(m-k)! a[i-1, m] - (h_{i-1} /
    h_i)^k k! a[i, k] = 0`` (4 (P - 1)); and the end conditions ``a[0, 1] = h_0 qd0``,
    ``2 a[0, 2] = h_0^2 qdd0``, and piece P - 1's first and second derivatives 0 at u = 1.
    """
    K = DEGREE + 1
    A = np.zeros((K * P, K * P))
    scaled = []  # (row, col, k, i): entry = -k! (h_{i-1} / h_i)^k
    r = 0
    for i in range(P):
        A[r, K * i] = 1.0
        A[r + 1, K * i : K * i + K] = 1.0
        r += 2
    for i in range(1, P):
        for k in range(1, 5):
            for m in range(k, K):
                A[r, K * (i - 1) + m] = math.perm(m, k)
            scaled.append((r, K * i + k, k, i))
            r += 1
    A[r, 1] = 1.0
    A[r + 1, 2] = 2.0
    for k in (1, 2):
        for m in range(k, K):
            A[r + 1 + k, K * (P - 1) + m] = math.perm(m, k)
    sc = np.array(scaled, np.int64).reshape(-1, 4)
    fact = np.array([math.factorial(k) for k in sc[:, 2]], np.float64)
    return A, sc, fact


def quintic_spline(times, q, qd0, qdd0) -> Spline:
    """The C^4 quintic through waypoints q (T, dof) at times (T,) that starts with
    velocity qd0 (dof,) and acceleration qdd0 (dof,) and ends at rest (module docstring).

    One dense solve of 6 (T - 1) unknowns for all joints at once, in each piece's
    normalised time (well conditioned for any spacing), converted to seconds."""
    times, q = np.asarray(times, np.float64), np.asarray(q, np.float64)
    P, K = len(times) - 1, DEGREE + 1
    h = np.diff(times)
    A, sc, fact = _structure(P)
    A = A.copy()
    if len(sc):
        A[sc[:, 0], sc[:, 1]] = -fact * (h[sc[:, 3] - 1] / h[sc[:, 3]]) ** sc[:, 2]
    b = np.zeros((K * P, q.shape[1]))
    b[0 : 2 * P : 2] = q[:-1]
    b[1 : 2 * P : 2] = q[1:]
    r = 2 * P + 4 * (P - 1)
    b[r] = h[0] * np.asarray(qd0, np.float64)
    b[r + 1] = h[0] ** 2 * np.asarray(qdd0, np.float64)
    a = np.linalg.solve(A, b).reshape(P, K, -1)
    coeffs = a / h[:, None, None] ** np.arange(K)[None, :, None]
    return Spline(times=times, coeffs=coeffs)


class Track:
    """The committed motion from time ``t0`` on, held at ``q0`` until the first commit and
    at the last waypoint after the last one (module docstring).

    Args:
      q0: (dof,) the starting configuration, rad.
      t0: the start time, s.
    """

    def __init__(self, q0, t0: float = 0.0):
        q0 = np.asarray(q0, np.float64)
        if q0.ndim != 1:
            raise ValueError(f"q0 must be one configuration (dof,), got shape {q0.shape}.")
        self._t = np.array([float(t0)])  # (M + 1,) breakpoints
        self._c = np.zeros((0, DEGREE + 1, q0.size))  # (M, DEGREE + 1, dof) pieces
        self._q_end = q0.copy()

    @property
    def start(self) -> float:
        """Time the track starts, s."""
        return float(self._t[0])

    @property
    def end(self) -> float:
        """Time of the last waypoint, s (the track holds after it)."""
        return float(self._t[-1])

    def _at(self, t, order: int) -> np.ndarray:
        t = np.asarray(t, np.float64)
        flat = np.atleast_1d(t)
        dof = self._q_end.size
        if not len(self._c):
            out = np.broadcast_to(self._q_end if order == 0 else np.zeros(dof), (flat.size, dof))
            out = out.copy()
        else:
            out = Spline(self._t, self._c)(flat, order)
            if order == 0:
                out[flat > self._t[-1]] = self._q_end
        return out[0] if t.ndim == 0 else out

    def __call__(self, t) -> np.ndarray:
        """(dof,) or (N, dof) joint angles at time(s) t, rad."""
        return self._at(t, 0)

    def velocity(self, t) -> np.ndarray:
        """(dof,) or (N, dof) joint velocities at time(s) t, rad/s (0 before the start and
        after the end)."""
        return self._at(t, 1)

    def acceleration(self, t) -> np.ndarray:
        """(dof,) or (N, dof) joint accelerations at time(s) t, rad/s^2 (0 before the start
        and after the end)."""
        return self._at(t, 2)

    def spline(self, times, q) -> Spline:
        """The piece ``commit(times, q)`` would execute, without committing it: the quintic
        through q from the track's own position, velocity and acceleration at
        ``times[0]`` (q[0] is replaced by the track's position there), to rest at q[-1].

        Args:
          times: (T,) strictly increasing waypoint times, s, from the track's start on.
          q: (T, dof) waypoints, rad; q[0] within 1e-3 rad of the track at ``times[0]``.

        Raises:
          ValueError: bad shapes, times not strictly increasing or before the track's
            start, non-finite values, or a first waypoint away from the track.
        """
        times, q = np.asarray(times, np.float64), np.asarray(q, np.float64)
        dof = self._q_end.size
        if times.ndim != 1 or times.size < 2 or q.shape != (times.size, dof):
            raise ValueError(
                f"need times (T,) with T >= 2 and q (T, {dof}), got {times.shape} and {q.shape}."
            )
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(q))):
            raise ValueError("times and q must be finite.")
        if np.any(np.diff(times) <= 0):
            raise ValueError("times must be strictly increasing.")
        if times[0] < self.start - 1e-9:
            raise ValueError(
                f"the commit starts at {times[0]} s, before the track does ({self.start} s): "
                "commit from the track's start on."
            )
        t0 = float(times[0])
        q0 = self(t0)
        gap = float(np.max(np.abs(q[0] - q0)))
        if gap > _START_TOL:
            raise ValueError(
                f"the first waypoint is {gap:.3g} rad from the track at {t0} s: start the "
                "waypoints where the track is (q[0] = track(times[0]))."
            )
        q = q.copy()
        q[0] = q0
        return quintic_spline(times, q, self.velocity(t0), self.acceleration(t0))

    def commit(self, times, q) -> Spline:
        """Replace everything from ``times[0]`` on by the spline through the waypoints
        (``spline`` documents the arguments and the errors) and return it."""
        piece = self.spline(times, q)
        t0 = float(piece.times[0])
        dof = self._q_end.size
        keep = int(np.searchsorted(self._t, t0 - 1e-9, side="left"))  # breakpoints < t0
        if keep <= len(self._c):  # t0 ends piece keep - 1 (truncated there); the rest goes
            c_old = self._c[:keep]
        else:  # t0 is past the end: hold the last waypoint until it
            hold = np.zeros((1, DEGREE + 1, dof))
            hold[0, 0] = self._q_end
            c_old = np.concatenate([self._c, hold])
        self._t = np.concatenate([self._t[:keep], piece.times])
        self._c = np.concatenate([c_old, piece.coeffs])
        self._q_end = np.asarray(q, np.float64)[-1].copy()
        return piece
