"""Metrics against brute-force and analytic oracles."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax import metrics


def brute_mhd(a, b):
    d = [[np.linalg.norm(x - y) for y in b] for x in a]
    d = np.array(d)
    return max(d.min(1).mean(), d.min(0).mean())


def test_modified_hausdorff_matches_brute_force(rng):
    a, b = rng.normal(size=(15, 3)), rng.normal(size=(11, 3))
    np.testing.assert_allclose(float(metrics.modified_hausdorff(a, b)), brute_mhd(a, b), rtol=1e-5)
    np.testing.assert_allclose(
        float(metrics.modified_hausdorff(a, b)), float(metrics.modified_hausdorff(b, a))
    )
    assert float(metrics.modified_hausdorff(a, a)) == 0.0
    # a rigid shift of a straight-line trajectory along itself is no change for MHD's ends only
    line = np.stack([np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)], 1)
    np.testing.assert_allclose(
        float(metrics.modified_hausdorff(line, line + [0, 0.05, 0])), 0.05, rtol=1e-5
    )
    with pytest.raises(ValueError, match="point sets"):
        metrics.modified_hausdorff(np.zeros(3), np.zeros((2, 3)))


def test_smoothness_of_a_parabola():
    dt = 0.05
    t = np.arange(21) * dt
    q = np.stack([1.5 * t**2, -0.5 * t**2], 1)  # qdd = (3, -1)
    np.testing.assert_allclose(float(metrics.smoothness(q, dt)), 9 + 1, rtol=1e-4)
    with pytest.raises(ValueError, match="at least 3 waypoints"):
        metrics.smoothness(q[:2], dt)


def test_nan_inputs_rejected():
    with pytest.raises(ValueError, match="a contains NaN"):
        metrics.modified_hausdorff(np.array([[np.nan, 0.0]]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="q contains NaN"):
        metrics.smoothness(np.full((4, 2), np.nan), 0.1)
