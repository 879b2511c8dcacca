"""FITC sparse Gaussian process (SPGP; Snelson & Ghahramani 2006) on given kernel matrices.

With pseudo-inputs u, ``Q_ff = K_fu K_uu^-1 K_uf`` and the FITC prior covariance
``K_fitc = Q_ff + diag(nu)``, ``nu = diag(K_ff) - diag(Q_ff) + noise_var``. Everything is
computed from two Cholesky factors (no explicit inverses), following the equations of
GPflow's ``GPRFITC``:

    L_uu L_uu^T = K_uu + jitter I,        V = L_uu^-1 K_uf                (M, N)
    B = I + V diag(1/nu) V^T = L L^T,     gamma = L^-1 V (y / nu)          (M, P)

    log p(y) = -1/2 sum(y^2 / nu) + 1/2 |gamma|^2 - 1/2 sum log nu - sum log diag L
               - N/2 log 2 pi            (per output column, summed over columns)

    W = L_uu^-1 K_us,   mean = W^T L^-T gamma,
    var = diag(K_ss) - |W|^2 + |L^-1 W|^2                              (latent, no noise)

Multi-output ``y (N, P)`` shares one factorisation (the channels of xi_next in eq. 2).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.scipy.linalg import solve_triangular

from ._validate import as_float, is_concrete

__all__ = ["fitc_predict", "fitc_log_marginal_likelihood", "default_jitter"]


def default_jitter(dtype) -> float:
    """Relative jitter added to ``K_uu`` (times its mean diagonal): 1e-6 (f64), 1e-5 (f32)."""
    return 1e-6 if jnp.dtype(dtype) == jnp.float64 else 1e-5


def _check(K_uu, K_uf, kdiag_ff, y, noise_var):
    K_uu = as_float(K_uu, "K_uu")
    K_uf = as_float(K_uf, "K_uf")
    kdiag_ff = as_float(kdiag_ff, "kdiag_ff")
    y = as_float(y, "y")
    noise_var = as_float(noise_var, "noise_var")
    if K_uu.ndim != 2 or K_uu.shape[0] != K_uu.shape[1]:
        raise ValueError(f"K_uu must be square (M, M), got {K_uu.shape}.")
    M = K_uu.shape[0]
    if K_uf.ndim != 2 or K_uf.shape[0] != M:
        raise ValueError(f"K_uf must have shape ({M}, N) to match K_uu, got {K_uf.shape}.")
    N = K_uf.shape[1]
    if kdiag_ff.shape != (N,):
        raise ValueError(f"kdiag_ff must have shape ({N},) to match K_uf, got {kdiag_ff.shape}.")
    if y.ndim not in (1, 2) or y.shape[0] != N:
        raise ValueError(f"y must have shape ({N},) or ({N}, P) to match K_uf, got {y.shape}.")
    if noise_var.ndim != 0:
        raise ValueError(f"noise_var must be a scalar, got shape {noise_var.shape}.")
    if is_concrete(noise_var) and not float(noise_var) > 0:
        raise ValueError(f"noise_var must be > 0, got {float(noise_var)}.")
    dtype = jnp.result_type(K_uu, K_uf, kdiag_ff, y, noise_var)
    return tuple(a.astype(dtype) for a in (K_uu, K_uf, kdiag_ff, y, noise_var))


def _common(K_uu, K_uf, kdiag_ff, y2, noise_var, jitter):
    M = K_uu.shape[0]
    if jitter is None:
        jitter = default_jitter(K_uu.dtype)
    scale = jnp.mean(jnp.diagonal(K_uu))
    L_uu = jnp.linalg.cholesky(K_uu + jitter * scale * jnp.eye(M, dtype=K_uu.dtype))
    V = solve_triangular(L_uu, K_uf, lower=True)  # (M, N)
    nu = kdiag_ff - jnp.sum(V * V, axis=0) + noise_var  # (N,)
    B = jnp.eye(M, dtype=K_uu.dtype) + (V / nu) @ V.T
    L = jnp.linalg.cholesky(B)
    beta = y2 / nu[:, None]  # (N, P)
    gamma = solve_triangular(L, V @ beta, lower=True)  # (M, P)
    return L_uu, L, nu, gamma


def fitc_log_marginal_likelihood(K_uu, K_uf, kdiag_ff, y, noise_var, *, jitter=None):
    """FITC log marginal likelihood ``log N(y | 0, Q_ff + diag(nu))``, summed over outputs.

    Args:
      K_uu: (M, M) pseudo-input covariance.
      K_uf: (M, N) pseudo-input / training covariance.
      kdiag_ff: (N,) prior variances at the training inputs.
      y: (N,) or (N, P) targets (zero prior mean; subtract a mean first if needed).
      noise_var: () Gaussian noise variance (> 0).
      jitter: relative jitter on ``K_uu`` (default ``default_jitter(dtype)``).

    Returns:
      () log marginal likelihood in nats. Differentiable with respect to every input.
    """
    K_uu, K_uf, kdiag_ff, y, noise_var = _check(K_uu, K_uf, kdiag_ff, y, noise_var)
    y2 = y[:, None] if y.ndim == 1 else y
    N, P = y2.shape
    _, L, nu, gamma = _common(K_uu, K_uf, kdiag_ff, y2, noise_var, jitter)
    quad = -0.5 * jnp.sum(y2 * y2 / nu[:, None]) + 0.5 * jnp.sum(gamma * gamma)
    logdet = -0.5 * jnp.sum(jnp.log(nu)) - jnp.sum(jnp.log(jnp.diagonal(L)))
    return quad + P * (logdet - 0.5 * N * jnp.log(2.0 * jnp.pi))


def fitc_predict(K_uu, K_uf, kdiag_ff, y, noise_var, K_us, kdiag_ss, *, jitter=None):
    """FITC predictive mean and latent variance at test inputs.

    Args:
      K_uu: (M, M) pseudo-input covariance.
      K_uf: (M, N) pseudo-input / training covariance.
      kdiag_ff: (N,) prior variances at the training inputs.
      y: (N,) or (N, P) targets (zero prior mean).
      noise_var: () Gaussian noise variance (> 0).
      K_us: (M, S) pseudo-input / test covariance.
      kdiag_ss: (S,) prior variances at the test inputs.
      jitter: relative jitter on ``K_uu`` (default ``default_jitter(dtype)``).

    Returns:
      ``(mean, var)``: mean (S,) or (S, P) matching ``y``; var (S,) of the latent function
      (add ``noise_var`` for noisy observations). All outputs share the variance.
    """
    K_uu, K_uf, kdiag_ff, y, noise_var = _check(K_uu, K_uf, kdiag_ff, y, noise_var)
    K_us = as_float(K_us, "K_us").astype(K_uu.dtype)
    kdiag_ss = as_float(kdiag_ss, "kdiag_ss").astype(K_uu.dtype)
    M = K_uu.shape[0]
    if K_us.ndim != 2 or K_us.shape[0] != M:
        raise ValueError(f"K_us must have shape ({M}, S) to match K_uu, got {K_us.shape}.")
    if kdiag_ss.shape != (K_us.shape[1],):
        raise ValueError(
            f"kdiag_ss must have shape ({K_us.shape[1]},) to match K_us, got {kdiag_ss.shape}."
        )
    y2 = y[:, None] if y.ndim == 1 else y
    L_uu, L, _, gamma = _common(K_uu, K_uf, kdiag_ff, y2, noise_var, jitter)
    W = solve_triangular(L_uu, K_us, lower=True)  # (M, S)
    mean = W.T @ solve_triangular(L.T, gamma, lower=False)  # (S, P)
    LW = solve_triangular(L, W, lower=True)
    var = kdiag_ss - jnp.sum(W * W, axis=0) + jnp.sum(LW * LW, axis=0)
    if y.ndim == 1:
        mean = mean[:, 0]
    return mean, var
