"""Evaluation metrics: modified Hausdorff distance (paper VII), smoothness (eq. 12) and the
acceleration integral it is the mean of, and a bootstrap confidence interval.

Eq. 12 has one implementation, ``acceleration_profile``: joint accelerations by
second differences on a (possibly non-uniform) time grid, each standing for the cell
between its neighbours' midpoints. ``acceleration_integral`` is their integral,
``smoothness`` their mean (the integral over the span the cells cover), and
``AccelerationProfile.top_share`` the share a few samples hold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "AccelerationProfile",
    "acceleration_integral",
    "acceleration_profile",
    "bootstrap_ci",
    "modified_hausdorff",
    "smoothness",
]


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


# ---- eq. 12 --------------------------------------------------------------------------


@dataclass(frozen=True)
class AccelerationProfile:
    """Joint accelerations of a sampled motion, each with the time cell it stands for."""

    times: np.ndarray
    """(M,) times of the accelerations (the samples that have both neighbours), s."""
    qdd: np.ndarray
    """(M, dof) joint accelerations by second differences, rad/s^2."""
    weights: np.ndarray
    """(M,) each sample's cell: half the spacing to either neighbour, s."""

    def terms(self) -> np.ndarray:
        """(M,) each sample's share of the integral, ``sum_j qdd_j^2 x cell``, rad^2/s^3."""
        return np.sum(self.qdd * self.qdd, axis=1) * self.weights

    def integral(self) -> float:
        """``int sum_j qdd_j(t)^2 dt`` over the cells, rad^2/s^3."""
        return float(np.sum(self.terms()))

    def mean(self) -> float:
        """Eq. 12, ``1/T int sum_j qdd_j(t)^2 dt`` (T: the span the cells cover), rad^2/s^4."""
        return self.integral() / float(np.sum(self.weights))

    def top_share(self, fraction: float = 0.01) -> float:
        """Share (0-1) of ``integral`` held by the largest ``fraction`` of the samples
        (rounded up, at least one); NaN when the motion has no acceleration at all."""
        if not 0 < fraction <= 1:
            raise ValueError(f"fraction must lie in (0, 1], got {fraction}.")
        c = self.terms()
        total = float(np.sum(c))
        if total <= 0:
            return float("nan")
        k = max(1, int(np.ceil(fraction * c.size - 1e-9)))
        return float(np.sum(np.sort(c)[-k:]) / total)


def _motion(q, times, qd0):
    """q (T, dof), times (T,) and qd0 (dof,) or None as float64, checked."""
    q = np.asarray(q, np.float64)
    if q.ndim != 2:
        raise ValueError(f"q must be (T, dof) joint angles, got shape {q.shape}.")
    need = 3 if qd0 is None else 2
    if q.shape[0] < need:
        raise ValueError(
            f"q must hold at least {need} waypoints for a second difference"
            f"{'' if qd0 is None else ' with qd0'}, got {q.shape[0]}."
        )
    times = np.asarray(times, np.float64)
    if times.shape != q.shape[:1]:
        raise ValueError(
            f"times must be ({q.shape[0]},), one sample time per row of q (s), got "
            f"shape {times.shape}."
        )
    _finite(q, "q")
    _finite(times, "times")
    h = np.diff(times)
    if np.any(h <= 0):
        i = int(np.argmin(h))
        raise ValueError(
            f"times must be strictly increasing, but times[{i + 1}] - times[{i}] = {h[i]:g} s: "
            "sort the samples and drop repeated times."
        )
    if qd0 is not None:
        qd0 = np.asarray(qd0, np.float64)
        if qd0.shape != q.shape[1:]:
            raise ValueError(
                f"qd0 must be ({q.shape[1]},) joint velocities in rad/s, got shape {qd0.shape}."
            )
        _finite(qd0, "qd0")
    return q, times, qd0


def acceleration_profile(q, times, qd0=None) -> AccelerationProfile:
    """Joint accelerations of waypoints at (possibly non-uniform) times: eq. 12's integrand.

    ``qdd_i = 2 (v_i - v_{i-1}) / (h_{i-1} + h_i)`` at every sample with two neighbours
    (``v``: the segments' velocities, ``h``: their durations), each standing for the cell
    ``(h_{i-1} + h_i) / 2``; exact for a parabola. With ``qd0``, the motion arrives at
    ``q[0]`` at that velocity, one spacing before ``times[0]``, so the junction to the
    motion before adds ``q[0]``'s acceleration.

    Args:
      q: (T, dof) joint angles, rad (T >= 3; T >= 2 with ``qd0``).
      times: (T,) strictly increasing sample times, s.
      qd0: (dof,) velocity arriving at ``q[0]``, rad/s; None: no junction term.

    Returns:
      ``AccelerationProfile`` of the T - 2 interior samples (T - 1 with ``qd0``).
    """
    q, t, qd0 = _motion(q, times, qd0)
    if qd0 is not None:
        h0 = t[1] - t[0]
        q = np.concatenate([(q[0] - h0 * qd0)[None], q])
        t = np.concatenate([[t[0] - h0], t])
    h = np.diff(t)
    v = np.diff(q, axis=0) / h[:, None]
    cell = 0.5 * (h[1:] + h[:-1])
    return AccelerationProfile(times=t[1:-1], qdd=np.diff(v, axis=0) / cell[:, None], weights=cell)


def acceleration_integral(q, times, qd0=None) -> float:
    """``int sum_j qdd_j(t)^2 dt``: eq. 12 times the span, on a non-uniform grid.

    Args:
      q: (T, dof) joint angles, rad.
      times: (T,) strictly increasing sample times, s.
      qd0: (dof,) velocity arriving at ``q[0]``, rad/s; None: no junction term
        (``acceleration_profile``).

    Returns:
      the integral, rad^2/s^3.
    """
    return acceleration_profile(q, times, qd0).integral()


def smoothness(q, dt) -> float:
    """Eq. 12: ``1/T int_0^T sum_i qdd_i(t)^2 dt`` with central second differences.

    ``acceleration_profile`` on the uniform grid: the mean squared acceleration over the
    T - 2 interior waypoints (T, the integral's span, is (T - 2) dt).

    Args:
      q: (T, dof) joint trajectory at uniform waypoints, rad (T >= 3).
      dt: () waypoint spacing, s.

    Returns:
      mean squared joint acceleration summed over joints, rad^2/s^4.
    """
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive, finite waypoint spacing in s, got {dt}.")
    q = np.asarray(q)
    n = q.shape[0] if q.ndim else 0
    return acceleration_profile(q, dt * np.arange(n)).mean()


# ---- confidence intervals -------------------------------------------------------------


def bootstrap_ci(
    x,
    stat: Callable = np.median,
    n: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``stat`` of a sample.

    Draws ``n`` resamples of x with replacement (a generator seeded with ``seed``, so the
    interval is deterministic) and returns the ``(1 - level) / 2`` and ``(1 + level) / 2``
    quantiles of the statistic over them. With one value the interval is ``(x, x)``:
    every resample is that value.

    Args:
      x: (N,) finite values (e.g. one paired ratio per seed), N >= 1.
      stat: ``stat(samples, axis=1) -> (n,)``, e.g. ``np.median`` (default) or ``np.mean``.
      n: number of resamples.
      level: coverage in (0, 1).
      seed: seed of the resampling.

    Returns:
      (low, high) bounds, in the units of x.
    """
    x = np.asarray(x, np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"x must be a non-empty 1-D sample, got shape {x.shape}.")
    if not np.all(np.isfinite(x)):
        raise ValueError(
            "x contains NaN or inf: leave out the values that are undefined first "
            "(x[np.isfinite(x)])."
        )
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive int (resamples), got {n!r}.")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), e.g. 0.95, got {level}.")
    rng = np.random.default_rng(seed)
    draws = x[rng.integers(0, x.size, size=(int(n), x.size))]
    stats = np.asarray(stat(draws, axis=1), np.float64)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)
