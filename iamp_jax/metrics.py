"""Evaluation metrics: modified Hausdorff distance (paper VII) and smoothness (eq. 12)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["modified_hausdorff", "smoothness"]


def _finite(x, name):
    if not isinstance(x, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name} contains NaN or inf values.")
    return x


def modified_hausdorff(a, b):
    """Modified Hausdorff distance of Dubuisson & Jain (1994) between two point sets.

    ``MHD(A, B) = max(mean_a min_b ||a - b||, mean_b min_a ||a - b||)``. The paper applies
    it to the moving hand over 1 s: predicted mean trajectory against the ground truth.

    Args:
      a: (N, d) points (e.g. a predicted hand trajectory, m).
      b: (M, d) points.

    Returns:
      () distance in the units of the points.
    """
    a, b = _finite(jnp.asarray(a), "a"), _finite(jnp.asarray(b), "b")
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(
            f"a and b must be (N, d) and (M, d) point sets, got {a.shape} and {b.shape}."
        )
    if a.shape[0] == 0 or b.shape[0] == 0:
        raise ValueError("modified_hausdorff needs non-empty point sets.")
    return _mhd(a, b)


@jax.jit
def _mhd(a, b):
    """``modified_hausdorff`` on checked inputs, as one program per shape (op by op, a call
    dispatched its half a dozen primitives one at a time: 0.7-0.9 ms against 0.3 ms)."""
    d2 = jnp.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=-1)
    d = jnp.sqrt(jnp.maximum(d2, 0.0))
    return jnp.maximum(jnp.mean(jnp.min(d, axis=1)), jnp.mean(jnp.min(d, axis=0)))


def smoothness(q, dt):
    """Eq. 12: ``1/T int_0^T sum_i qdd_i(t)^2 dt`` with central second differences.

    Args:
      q: (n + 1, dof) joint trajectory at uniform waypoints, rad.
      dt: () waypoint spacing, s.

    Returns:
      () mean squared joint acceleration summed over joints, rad^2/s^4.
    """
    q = _finite(jnp.asarray(q), "q")
    if q.ndim != 2 or q.shape[0] < 3:
        raise ValueError(f"q must be (n + 1, dof) with at least 3 waypoints, got {q.shape}.")
    return _smoothness(q, dt)


@jax.jit
def _smoothness(q, dt):
    """``smoothness`` on checked inputs, as one program per shape."""
    qdd = (q[2:] - 2 * q[1:-1] + q[:-2]) / (dt * dt)
    return jnp.mean(jnp.sum(qdd * qdd, axis=1))
