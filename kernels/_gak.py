"""Normalised global alignment kernel (Cuturi 2007/2011), equal to tslearn's ``gak``.

The local kernel is ``k(x, y) = e^{-||x-y||^2 / (2 sigma^2)} / (2 - e^{-||x-y||^2 / (2 sigma^2)})``
(Cuturi's "triangular-free" variant used by tslearn), the unnormalised kernel sums the
product of local kernels over every alignment path, and the normalised kernel is

    gak(x, y) = K(x, y) / sqrt(K(x, x) K(y, y)).

Series of up to ``_rows.GAK_ROW_MAX`` frames run on the tiled row engine in the linear
domain, row-normalised, with an exact fallback to the log domain for any tile whose values
would leave float32's normal range (``_rows``). Longer series run in the log domain over
anti-diagonals (``align(..., soft=True)``). Neither underflows nor overflows. The kernel is
positive definite for this local kernel (Cuturi, "Fast global alignment kernels", ICML
2011), which the IVM relies on (docs/design.md §5.3).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._alignment import align, pair_costs
from ._rows import GAK_ROW_MAX, local_gak_cost, paired_align, row_align
from ._validate import check_lengths, check_pair, check_series, is_concrete

__all__ = ["gak", "gak_matrix", "log_gak_matrix", "log_gak_self", "gak_sigma"]


def gak_sigma(X, n_samples: int = 100, seed: int = 0) -> float:
    """Bandwidth heuristic of Cuturi (2011), as ``tslearn.metrics.sigma_gak``.

    The median Euclidean distance between ``n_samples`` randomly drawn frames, times
    ``sqrt(n)``. Host-side (numpy); call it once before training.

    Args:
      X: (A, n, d) series.
      n_samples: frames drawn (with replacement when fewer exist).
      seed: random seed for the draw.

    Returns:
      sigma (float, > 0).
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3:
        raise ValueError(f"X must have shape (A, n, d), got {X.shape}.")
    frames = X.reshape(-1, X.shape[-1])
    frames = frames[np.all(np.isfinite(frames), axis=1)]
    if len(frames) < 2:
        raise ValueError("gak_sigma needs at least two finite frames.")
    rng = np.random.default_rng(seed)
    pick = frames[rng.choice(len(frames), n_samples, replace=len(frames) < n_samples)]
    dist = np.sqrt(np.sum((pick[:, None] - pick[None, :]) ** 2, axis=-1))
    med = float(np.median(dist[np.triu_indices(len(pick), 1)]))
    return max(med, np.finfo(np.float32).tiny) * float(np.sqrt(X.shape[1]))


def _check_sigma(sigma):
    sigma = jnp.asarray(sigma)
    if sigma.ndim != 0:
        raise ValueError(f"sigma must be a scalar, got shape {sigma.shape}.")
    if is_concrete(sigma) and not float(sigma) > 0:
        raise ValueError(f"sigma must be > 0, got {float(sigma)}.")
    return sigma


def _log_unnormalised(X, Y, sigma, x_lengths, y_lengths, paired, symmetric=False):
    """(A, B) log K for all pairs, or (A,) for the pairs (X[a], Y[a]) when ``paired``."""
    (A, n, d), (B, m, e) = X.shape, Y.shape
    if max(n, m) > GAK_ROW_MAX or d != e or (paired and A != B):  # anti-diagonal engine
        costs, xl, yl = pair_costs(X, Y, x_lengths, y_lengths, paired=paired)
        sigma = sigma.astype(costs.xx.dtype)
        local = lambda d2: local_gak_cost(d2, sigma)  # noqa: E731
        out = -align(costs, local=local, soft=True, x_len=xl, y_len=yl)
        return out if paired else out.reshape(A, B)
    dtype = jnp.result_type(X, Y)
    X, Y, sigma = X.astype(dtype), Y.astype(dtype), sigma.astype(dtype)
    xl = check_lengths(x_lengths, A, n, "x_lengths")
    yl = check_lengths(y_lengths, B, m, "y_lengths")
    if paired:
        return paired_align(X, Y, soft=True, sigma=sigma, x_lengths=xl, y_lengths=yl)
    return row_align(X, Y, soft=True, sigma=sigma, x_lengths=xl, y_lengths=yl, symmetric=symmetric)


def log_gak_self(X, sigma=1.0, *, lengths=None):
    """Unnormalised ``log K(x, x)`` of every series: the normalisers of ``gak_matrix``.

    A model that compares new series with a fixed set (an IVM's import windows) computes
    these once and passes them as ``y_log_self``.

    Args:
      X: (A, n, d) series.
      sigma: () bandwidth.
      lengths: optional (A,) int true lengths of ragged series padded to n.

    Returns:
      (A,) log kernel values.
    """
    X = check_series(X, "X", batched=True)
    return _log_unnormalised(X, X, _check_sigma(sigma), lengths, lengths, paired=True)


def log_gak_matrix(
    X, Y=None, sigma=1.0, *, normalize=True, x_lengths=None, y_lengths=None, y_log_self=None
):
    """Log of the (normalised) global alignment kernel for all pairs.

    Args:
      X: (A, n, d) series.
      Y: (B, m, d) series; None (or X itself) for the symmetric self Gram of X, which
        computes only the pairs on and above the diagonal and normalises by its own
        diagonal.
      sigma: () bandwidth of the Gaussian local kernel (same units as the series).
      normalize: divide by ``sqrt(K(x, x) K(y, y))`` (the default, as tslearn).
      x_lengths: optional (A,) int true lengths of ragged series padded to n.
      y_lengths: optional (B,) int.
      y_log_self: optional (B,) ``log_gak_self(Y, sigma, lengths=y_lengths)``, computed
        once for a fixed Y (same sigma and lengths; not checked).

    Returns:
      (A, B) log kernel values (<= 0 when normalised).
    """
    X, Y, x_lengths, y_lengths, symmetric = check_pair(X, Y, x_lengths, y_lengths, "self Gram")
    sigma = _check_sigma(sigma)
    cross = _log_unnormalised(X, Y, sigma, x_lengths, y_lengths, False, symmetric)
    if not normalize:
        return cross
    if symmetric:
        diag = jnp.diagonal(cross)
        norm = cross - 0.5 * (diag[:, None] + diag[None, :])
        upper = np.triu(np.ones(norm.shape, bool), 1)
        return jnp.where(upper, norm, norm.T).at[np.diag_indices(len(diag))].set(0.0)
    kxx = _log_unnormalised(X, X, sigma, x_lengths, x_lengths, paired=True)
    if y_log_self is None:
        kyy = _log_unnormalised(Y, Y, sigma, y_lengths, y_lengths, paired=True)
    else:
        kyy = jnp.asarray(y_log_self, cross.dtype)
        if kyy.shape != (Y.shape[0],):
            raise ValueError(f"y_log_self must have shape ({Y.shape[0]},), got {kyy.shape}.")
    return cross - 0.5 * (kxx[:, None] + kyy[None, :])


def gak_matrix(X, Y=None, sigma=1.0, *, x_lengths=None, y_lengths=None, y_log_self=None):
    """Normalised GAK Gram matrix, equal to ``tslearn.metrics.cdist_gak(X, Y, sigma=sigma)``.

    Args:
      X: (A, n, d) series.
      Y: (B, m, d) series; None (or X itself) for the self Gram of X (upper triangle only,
        unit diagonal).
      sigma: () bandwidth.
      x_lengths: optional (A,) int true lengths of ragged series padded to n.
      y_lengths: optional (B,) int.
      y_log_self: optional (B,) precomputed normalisers of Y (``log_gak_self``).

    Returns:
      (A, B) kernel values in [0, 1]; ``gak_matrix(X, X)`` is positive semi-definite.

    Example:
      >>> import numpy as np
      >>> from iamp_jax import kernels
      >>> X = np.random.default_rng(0).normal(size=(4, 15, 30))
      >>> G = kernels.gak_matrix(X, sigma=8.0)
      >>> bool(np.allclose(np.diag(G), 1.0, atol=1e-5))
      True
    """
    return jnp.exp(
        log_gak_matrix(X, Y, sigma, x_lengths=x_lengths, y_lengths=y_lengths, y_log_self=y_log_self)
    )


def gak(x, y, sigma=1.0):
    """Normalised global alignment kernel between two series, == ``tslearn.metrics.gak``.

    Args:
      x: (n, d) series.
      y: (m, d) series.
      sigma: () bandwidth.

    Returns:
      () kernel value in [0, 1].
    """
    x = check_series(x, "x", batched=False)
    y = check_series(y, "y", batched=False)
    return gak_matrix(x[None], y[None], sigma)[0, 0]
