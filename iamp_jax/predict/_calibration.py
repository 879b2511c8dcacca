"""Calibration of the predicted mixture: highest-density-region coverage (docs/design.md §5.15).

Per joint and lead time the prediction is the 3-D Gaussian mixture of eq. 4,
``p(x) = sum_a w_a N(x; mu_a, diag(v_a))`` (independent channels, eqs. 8-9). Its q
highest-density region (HDR) is ``R_q = {x : p(x) >= c_q}`` with ``P_p(R_q) = q``: the
smallest region of mass q. A true position x lies in ``R_q`` iff its HDR level

    u(x) = P_{X ~ p}( p(X) > p(x) )

is at most q. When x is drawn from p, u(x) is uniform on [0, 1] (a probability integral
transform), so a calibrated predictor has ``mean(u <= q) = q`` for every q. u is computed
by Monte Carlo with ``n_samples`` common random numbers (stratified component choice,
standard normal draws): its error is about ``sqrt(u (1 - u) / n_samples)``, 0.3 points at
u = 0.99 and 1000 samples. For one Gaussian, u is exactly the chi-square(3) CDF of the
Mahalanobis distance; for a mixture the definition stays exact, unlike the weighted
chi-square CDF ``sum_a w_a F(d_a^2)``, which is not uniform when the components differ.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["hdr_level", "coverage", "expected_calibration_error", "LEVELS"]

LEVELS = (0.5, 0.9, 0.95, 0.99)
"""Nominal levels that ``evaluate`` reports."""


def _log_mix(x, logw, mean, var):
    """log p(x) of a diagonal Gaussian mixture: x (..., 3), logw (A,), mean/var (A, 3)."""
    d = x[..., None, :] - mean
    lp = -0.5 * jnp.sum(d * d / var + jnp.log(2 * jnp.pi * var), axis=-1)
    return jax.scipy.special.logsumexp(lp + logw, axis=-1)


@partial(jax.jit, static_argnames="n_samples")
def _levels(w, mean, var, x, key, n_samples: int):
    A = w.shape[-1]
    ku, kz = jax.random.split(key)
    # stratified uniforms for the component choice, the same for every case
    uc = (jnp.arange(n_samples) + jax.random.uniform(ku, (n_samples,))) / n_samples
    z = jax.random.normal(kz, (n_samples, 3), mean.dtype)

    def one(w, mean, var, x):
        w = jnp.maximum(w, 0.0)
        w = w / jnp.sum(w)
        c = jnp.clip(jnp.searchsorted(jnp.cumsum(w), uc, side="right"), 0, A - 1)
        X = mean[c] + jnp.sqrt(var[c]) * z
        logw = jnp.where(w > 0, jnp.log(jnp.where(w > 0, w, 1.0)), -jnp.inf)
        lx = _log_mix(x, logw, mean, var)
        lX = _log_mix(X, logw, mean, var)
        return jnp.mean(lX > lx)

    return jax.vmap(one)(w, mean, var, x)


def hdr_level(weights, mean, var, x, n_samples: int = 1000, seed: int = 0, chunk: int = 4096):
    """HDR level u of true positions under per-case diagonal Gaussian mixtures.

    Args:
      weights: (N, A) mixture weights (normalised here; zeros allowed).
      mean: (N, A, 3) component means, m.
      var: (N, A, 3) per-channel component variances, m^2.
      x: (N, 3) true positions, m.
      n_samples: Monte Carlo samples per case.
      seed: seed of the common random numbers.
      chunk: cases per jitted call (bounds memory).

    Returns:
      (N,) numpy array u in [0, 1]; x lies in the q HDR iff ``u <= q``.
    """
    weights = np.asarray(weights, np.float32)
    mean, var, x = (np.asarray(a, np.float32) for a in (mean, var, x))
    N = len(x)
    if not (weights.shape[0] == mean.shape[0] == var.shape[0] == N) or mean.shape != var.shape:
        raise ValueError("weights (N, A), mean/var (N, A, 3) and x (N, 3) must agree.")
    key = jax.random.PRNGKey(seed)
    out = []
    for s in range(0, N, chunk):
        sl = slice(s, s + chunk)
        pad = chunk - len(x[sl])
        args = [np.concatenate([a[sl], np.repeat(a[:1], pad, 0)]) for a in (weights, mean, var, x)]
        out.append(np.asarray(_levels(*args, key, n_samples))[: chunk - pad])
    return np.concatenate(out) if out else np.zeros(0)


def coverage(u, levels=LEVELS) -> dict[float, float]:
    """``{q: fraction of u <= q}``: the empirical coverage of the q HDRs."""
    u = np.asarray(u)
    return {float(q): float(np.mean(u <= q)) if u.size else float("nan") for q in levels}


def expected_calibration_error(proba, labels, bins: int = 10) -> float:
    """Top-label expected calibration error of class probabilities.

    ``ECE = sum_b (n_b / N) |acc_b - conf_b|`` over ``bins`` equal-width bins of the top
    probability (conf), acc_b being how often the top class is the label in bin b.

    Args:
      proba: (N, C) class probabilities.
      labels: (N,) int true classes.
    """
    p = np.asarray(proba, np.float64)
    y = np.asarray(labels)
    if p.ndim != 2 or y.shape != (len(p),) or len(p) == 0:
        raise ValueError(f"proba must be (N, C) and labels (N,), got {p.shape} and {y.shape}.")
    conf, guess = p.max(1), p.argmax(1)
    b = np.minimum((conf * bins).astype(int), bins - 1)
    hit = (guess == y).astype(float)
    gap = np.abs(np.bincount(b, hit, bins) - np.bincount(b, conf, bins))
    return float(gap.sum() / len(p))
