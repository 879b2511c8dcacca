"""Dynamic time warping distance (values identical to tslearn / dtaidistance)."""

from __future__ import annotations

import jax.numpy as jnp

from ._alignment import align, band_mask, pair_costs
from ._rows import ROW_MAX, row_align
from ._validate import check_lengths, check_pair, check_series

__all__ = ["dtw", "dtw_matrix"]


def _safe_sqrt(s):
    # Double-where: d sqrt(s)/ds is infinite at 0; there the subgradient 0 is used.
    pos = s > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


def dtw_matrix(X, Y=None, *, sakoe_chiba_radius=None, x_lengths=None, y_lengths=None):
    """DTW distances between every series of ``X`` and every series of ``Y``.

    ``DTW(x, y) = sqrt(min over warping paths pi of sum_{(i,j) in pi} ||x_i - y_j||^2)``,
    the definition of ``tslearn.metrics.cdist_dtw`` and ``dtaidistance.dtw_ndim``.

    Series of up to ``ROW_MAX`` frames run on the tiled row engine (``_rows``): one BLAS
    product per tile of up to 40 x 40 pairs, then the lattice row by row with the pairs
    as the vector axis. Longer ones run over anti-diagonals (``_alignment``). With
    ``Y=None`` (or ``Y is X``) the matrix is symmetric: only the tiles on and above the
    diagonal are computed, and the diagonal is exactly 0.

    Differentiability: DTW is a minimum of smooth functions, so it is differentiable almost
    everywhere. The gradient returned is that of the cost of an optimal warping path (ties
    between predecessors share the gradient, per ``jnp.minimum``), and 0 where the distance
    is 0. It is a valid (Clarke) subgradient everywhere.

    Args:
      X: (A, n, d) series.
      Y: (B, m, d) series; None (or X itself) for the self matrix of X.
      sakoe_chiba_radius: optional int band radius (tslearn's ``sakoe_chiba`` constraint).
      x_lengths: optional (A,) int, true lengths of ragged series padded to ``n`` (the padding
        must be finite; it is ignored).
      y_lengths: optional (B,) int, likewise for ``Y``.

    Returns:
      (A, B) distances.

    Example:
      >>> import numpy as np
      >>> from iamp_jax import kernels
      >>> X = np.random.default_rng(0).normal(size=(3, 15, 30))
      >>> kernels.dtw_matrix(X).shape
      (3, 3)
    """
    if sakoe_chiba_radius is not None and (x_lengths is not None or y_lengths is not None):
        raise ValueError("sakoe_chiba_radius cannot be combined with ragged lengths.")
    X, Y, x_lengths, y_lengths, symmetric = check_pair(X, Y, x_lengths, y_lengths, "self matrix")
    (A, n, _), (B, m, _) = X.shape, Y.shape
    if m > ROW_MAX or X.shape[-1] != Y.shape[-1]:  # the anti-diagonal engine (it validates)
        costs, xl, yl = pair_costs(X, Y, x_lengths, y_lengths)
        mask = band_mask(n, m, sakoe_chiba_radius)
        total = align(costs, soft=False, mask=mask, x_len=xl, y_len=yl).reshape(A, B)
    else:
        dtype = jnp.result_type(X, Y)
        total = row_align(
            X.astype(dtype),
            Y.astype(dtype),
            soft=False,
            mask=band_mask(n, m, sakoe_chiba_radius),
            x_lengths=check_lengths(x_lengths, A, n, "x_lengths"),
            y_lengths=check_lengths(y_lengths, B, m, "y_lengths"),
            symmetric=symmetric,
        )
    D = _safe_sqrt(total)
    return jnp.where(jnp.eye(A, dtype=bool), 0.0, D) if symmetric else D


def dtw(x, y, *, sakoe_chiba_radius=None):
    """DTW distance between two multivariate series of possibly different lengths.

    Args:
      x: (n, d) series.
      y: (m, d) series.
      sakoe_chiba_radius: optional int band radius.

    Returns:
      () distance, equal to ``tslearn.metrics.dtw(x, y)``.
    """
    x = check_series(x, "x", batched=False)
    y = check_series(y, "y", batched=False)
    return dtw_matrix(x[None], y[None], sakoe_chiba_radius=sakoe_chiba_radius)[0, 0]
