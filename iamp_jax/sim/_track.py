"""The robot's committed joint trajectory: piecewise linear in time, as ``verify`` checks it.

Each replanning step replaces the part of the track from the new plan's first waypoint on
(ITOMP interleaving, DESIGN.md 5.12): the robot executes linear interpolation between
waypoints, which is exactly the motion ``planner.verify`` certifies.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Track"]


class Track:
    """Waypoints ``(t_i, q_i)`` with strictly increasing times; holds past the last one."""

    def __init__(self, q0, t0: float = 0.0):
        self.t = np.array([float(t0)])
        self.q = np.asarray(q0, np.float64)[None].copy()

    def commit(self, times, q) -> None:
        """Replace everything from ``times[0]`` on by the waypoints (times (T,), q (T, dof))."""
        times, q = np.asarray(times, np.float64), np.asarray(q, np.float64)
        keep = self.t < times[0] - 1e-9
        self.t = np.concatenate([self.t[keep], times])
        self.q = np.concatenate([self.q[keep], q])

    def __call__(self, t):
        """(dof,) or (N, dof) joint angles at time(s) t."""
        t = np.asarray(t, np.float64)
        out = np.stack([np.interp(t, self.t, self.q[:, j]) for j in range(self.q.shape[1])], -1)
        return out

    def velocity(self, t: float) -> np.ndarray:
        """(dof,) the slope of the segment that starts at or before t (0 past the end)."""
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        if i < 0 or i >= len(self.t) - 1:
            return np.zeros(self.q.shape[1])
        return (self.q[i + 1] - self.q[i]) / (self.t[i + 1] - self.t[i])

    @property
    def end(self) -> float:
        """Time of the last waypoint, s."""
        return float(self.t[-1])
