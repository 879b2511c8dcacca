"""Timing of the loop's moves and the detour measure: a move's nominal duration, its
waypoint grid (the dynamic window dense, the tail sparse), the acceleration integral a
plan is judged by against the straight line, and a path run slower."""

from __future__ import annotations

import numpy as np

from .. import metrics
from ._track import Track
from ._workspace import Workspace

__all__ = ["J_FLOOR", "accel_integral", "nominal_duration", "retimed", "waypoint_grid"]


def nominal_duration(ws: Workspace, q0, q1, floor):
    dq = np.abs(np.asarray(q1) - np.asarray(q0))
    v = 0.5 * np.asarray(ws.robot.v_limits)
    a = 0.5 * np.asarray(ws.robot.a_limits)
    return float(max(floor, np.max(1.875 * dq / v), np.max(np.sqrt(5.77 * dq / a))))


J_FLOOR = 0.5
"""rad^2/s^3: the least acceleration integral a detour is measured against (a move of a
few cm over a second has less, and any correction would look like a detour)."""


def accel_integral(q, times, qd0) -> float:
    """``metrics.acceleration_integral`` (eq. 12 times the duration, rad^2/s^3) of waypoints
    q (T, dof) at times (T,), with the junction to the motion that arrives at ``q[0]`` at
    velocity ``qd0`` (dof,). A trajectory with NaN or inf in it (a diverged plan) measures
    NaN, so that every comparison with it is False."""
    if not np.all(np.isfinite(np.asarray(q))):
        return float("nan")
    return metrics.acceleration_integral(q, times, qd0)


def retimed(times, q, k):
    """``t -> (len(t), dof)``: the path through waypoints q (T, dof) at times (T,), run k
    times slower from ``times[0]`` (a ``Track`` of it from rest, the spline through every
    waypoint, read at the slowed clock: a warm start, not an executed motion)."""
    path = Track(q[0], times[0])
    path.commit(times, q)
    return lambda t: path(times[0] + (np.asarray(t) - times[0]) / k)


def waypoint_grid(duration: float, pcfg, horizon: float) -> np.ndarray:
    """(T,) waypoint times from 0 to ``duration``: the dynamic window's W waypoints spread
    evenly over the first ``horizon`` seconds (where the prediction is fresh and the next
    step executes, docs/design.md §5.12), the rest evenly over the remainder. A move too short
    for a tail at least as sparse as the head gets an even grid."""
    T = pcfg.n_waypoints
    a, W = pcfg.window or (0, T)
    if a != 0 or W >= T:
        return np.linspace(0.0, duration, T)
    step = horizon / (W - 1)
    if duration < horizon + (T - W) * step:  # the tail would be denser than the head
        return np.linspace(0.0, duration, T)
    head = np.linspace(0.0, horizon, W)
    tail = np.linspace(horizon, duration, T - W + 1)[1:]
    return np.concatenate([head, tail])
