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


# ---- eq. 12 and the acceleration integral ---------------------------------------------


def _quintic(rng, dof=3, T=2.0):
    """q(t) (per joint a quintic on [0, T]), its velocity and the exact int sum qdd^2 dt."""
    polys = [np.polynomial.Polynomial(rng.normal(size=6) / T ** np.arange(6)) for _ in range(dof)]
    exact = sum(float((p.deriv(2) ** 2).integ()(T) - (p.deriv(2) ** 2).integ()(0)) for p in polys)

    def q(t):
        return np.stack([p(t) for p in polys], 1)

    def qd(t):
        return np.stack([p.deriv()(t) for p in polys], 1)

    return q, qd, exact


def test_acceleration_integral_and_smoothness_of_a_quintic(rng):
    """The oracle: a quintic sampled finely, on a uniform and a jittered grid, against the
    analytic ``int sum qdd^2 dt`` (and its mean over the span for eq. 12), within 1 %."""
    T = 2.0
    q, qd, exact = _quintic(rng, T=T)
    dt = T / 2000
    t = dt * np.arange(2001)
    np.testing.assert_allclose(metrics.acceleration_integral(q(t), t), exact, rtol=0.01)
    np.testing.assert_allclose(metrics.smoothness(q(t), dt), exact / T, rtol=0.01)
    jitter = np.sort(np.concatenate([[0.0, T], rng.uniform(0, T, 3000)]))
    np.testing.assert_allclose(metrics.acceleration_integral(q(jitter), jitter), exact, rtol=0.01)
    # arriving at q(0) at the motion's own velocity: the junction adds q(0)'s own share
    with_qd0 = metrics.acceleration_integral(q(t), t, qd(t[:1])[0])
    np.testing.assert_allclose(with_qd0, exact, rtol=0.01)
    # smoothness is the same code path: the profile's mean on the uniform grid
    prof = metrics.acceleration_profile(q(t), t)
    assert prof.qdd.shape == (1999, 3) and prof.times.shape == prof.weights.shape == (1999,)
    assert metrics.smoothness(q(t), dt) == prof.mean()
    np.testing.assert_allclose(prof.integral(), prof.mean() * (t[-2] - t[1] + dt))


def test_top_share_of_the_acceleration_integral():
    dt = 0.05
    t = dt * np.arange(201)
    parabola = np.stack([t**2, -(t**2)], 1)  # the same acceleration at every sample
    prof = metrics.acceleration_profile(parabola, t)
    np.testing.assert_allclose(prof.top_share(0.01), 2 / 199)  # ceil(1.99) samples of 199
    np.testing.assert_allclose(prof.top_share(1.0), 1.0)
    kink = np.minimum(t, 5.0)[:, None]  # a corner: one sample holds all of it
    np.testing.assert_allclose(metrics.acceleration_profile(kink, t).top_share(), 1.0)
    assert np.isnan(metrics.acceleration_profile(np.zeros((5, 2)), t[:5]).top_share())
    with pytest.raises(ValueError, match=r"fraction must lie in \(0, 1\]"):
        prof.top_share(0.0)


def test_acceleration_integral_refuses_bad_input():
    t = 0.1 * np.arange(5)
    q = np.zeros((5, 2))
    with pytest.raises(ValueError, match=r"q must be \(T, dof\) joint angles"):
        metrics.acceleration_integral(np.zeros(5), t)
    with pytest.raises(ValueError, match=r"times must be \(5,\), one sample time per row"):
        metrics.acceleration_integral(q, t[:4])
    with pytest.raises(ValueError, match="q contains NaN"):
        metrics.acceleration_integral(np.where(t[:, None] > 0.2, np.nan, q), t)
    with pytest.raises(ValueError, match="times contains NaN"):
        metrics.acceleration_integral(q, np.where(t > 0.2, np.nan, t))
    with pytest.raises(ValueError, match=r"strictly increasing, but times\[3\] - times\[2\]"):
        metrics.acceleration_integral(q, t[[0, 1, 2, 2, 4]])
    with pytest.raises(ValueError, match="strictly increasing"):
        metrics.acceleration_integral(q, t[::-1])
    with pytest.raises(ValueError, match="at least 3 waypoints"):
        metrics.acceleration_integral(q[:2], t[:2])
    assert metrics.acceleration_integral(q[:2], t[:2], np.ones(2)) > 0  # 2 with qd0
    with pytest.raises(ValueError, match=r"qd0 must be \(2,\) joint velocities"):
        metrics.acceleration_integral(q, t, np.zeros(3))
    with pytest.raises(ValueError, match="qd0 contains NaN"):
        metrics.acceleration_integral(q, t, np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="dt must be a positive, finite"):
        metrics.smoothness(q, 0.0)


# ---- bootstrap --------------------------------------------------------------------------


def test_bootstrap_ci_of_the_median_of_a_normal_sample():
    """The percentile bootstrap of the median of N(0, 1) samples covers 0, is as wide as
    the median's asymptotic sd says (sqrt(pi / 2) / sqrt(N)), and narrows as 1 / sqrt(N)."""
    rng = np.random.default_rng(1)
    widths = []
    for n in (400, 6400):
        x = rng.normal(size=n)
        lo, hi = metrics.bootstrap_ci(x)
        assert lo < 0 < hi and lo < np.median(x) < hi
        np.testing.assert_allclose(hi - lo, 2 * 1.96 * np.sqrt(np.pi / 2 / n), rtol=0.25)
        widths.append(hi - lo)
    np.testing.assert_allclose(widths[0] / widths[1], 4.0, rtol=0.25)
    # the mean's interval against the normal theory; deterministic for a seed
    x = rng.normal(size=1000)
    lo, hi = metrics.bootstrap_ci(x, stat=np.mean, n=4000, level=0.9)
    half = 1.645 * x.std() / np.sqrt(x.size)
    np.testing.assert_allclose([lo, hi], [x.mean() - half, x.mean() + half], atol=0.01)
    assert metrics.bootstrap_ci(x, seed=3) == metrics.bootstrap_ci(x, seed=3)
    assert metrics.bootstrap_ci([2.5]) == (2.5, 2.5)  # one value: a degenerate interval


def test_bootstrap_ci_refuses_bad_input():
    with pytest.raises(ValueError, match="non-empty 1-D sample"):
        metrics.bootstrap_ci([])
    with pytest.raises(ValueError, match="non-empty 1-D sample"):
        metrics.bootstrap_ci(np.ones((2, 2)))
    with pytest.raises(ValueError, match=r"x contains NaN or inf: leave out"):
        metrics.bootstrap_ci([1.0, np.nan])
    with pytest.raises(ValueError, match="n must be a positive int"):
        metrics.bootstrap_ci([1.0, 2.0], n=0)
    with pytest.raises(ValueError, match=r"level must lie in \(0, 1\)"):
        metrics.bootstrap_ci([1.0, 2.0], level=95)
