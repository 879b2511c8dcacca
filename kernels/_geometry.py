"""Small geometric helpers shared by the planner's hot loops."""

from __future__ import annotations

__all__ = ["sq_dist"]


def sq_dist(a, b):
    """``||a - b||^2`` over the last axis (size 3) of broadcastable a (..., 3), b (..., 3).

    Computed coordinate by coordinate, so that the broadcast result never carries a minor
    axis of size 3: XLA:CPU vectorises along the minor axis, and ``sum((a - b)**2, -1)`` on
    a large broadcast took 2.6x longer (the verify screen: 15 ms against 5.7 ms, measured).
    """
    return sum((a[..., i] - b[..., i]) ** 2 for i in range(3))
