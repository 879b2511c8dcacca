"""Shared dynamic programme for time-series alignment (DTW and the global alignment kernel).

Both DTW and Cuturi's global alignment kernel (GAK) fill the same lattice,

    V[i, j] = c[i, j] + smin(V[i-1, j], V[i, j-1], V[i-1, j-1]),   V[-1, -1] = 0,

with ``smin = min`` for DTW and the log-domain soft minimum
``smin(a, b, c) = -log(exp(-a) + exp(-b) + exp(-c))`` for GAK (there ``c = -log k`` and
``V = -log M``). This module solves that recursion for many pairs at once.

Layout. Cells on one anti-diagonal ``k = i + j`` do not depend on each other, so the
programme runs as a ``lax.scan`` over the ``n + m - 1`` anti-diagonals, each a vector
operation over the ``n`` rows and every pair in the batch. The pair axis is last so that
each step is a vectorised elementwise kernel. The frame costs stay in the natural layout of
one BLAS product and each step gathers its anti-diagonal from it. The scan is not unrolled:
on XLA:CPU unrolling made it up to 17x slower, and a fixed body keeps compile time
independent of the series length.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ._validate import check_lengths, check_series

__all__ = ["FrameCosts", "frame_costs", "pair_costs", "band_mask", "align"]


class FrameCosts(NamedTuple):
    """Squared frame distances for a batch of pairs, laid out for the anti-diagonal sweep.

    ``cross`` mode (all A * B pairs) keeps the BLAS product in its natural layout
    ``g[i, a, j, b] = <x_a,i, y_b,j>`` (no transpose of the big tensor); ``paired`` mode
    (pairs (X[a], Y[a])) holds ``g[i, j, a]``. ``diagonal(jrow)`` gathers the cells
    ``(i, jrow[i])`` of every pair as an (n, P) slab.
    """

    g: jax.Array
    """Cross products: (n, A, m, B) in cross mode, (n, m, P) in paired mode; with
    ``direct`` the local costs themselves, in the same layout."""
    xx: jax.Array
    """(n, A) or (n, P) squared norms of the (centred) frames of X."""
    yy: jax.Array
    """(m, B) or (m, P) squared norms of the (centred) frames of Y."""
    paired: bool
    direct: bool = False

    def full(self):
        """All squared distances in the layout of ``g``."""
        if self.paired:
            d2 = self.xx[:, None, :] + self.yy[None, :, :] - 2.0 * self.g
        else:
            d2 = self.xx[:, :, None, None] + self.yy[None, None, :, :] - 2.0 * self.g
        return jnp.maximum(d2, 0.0)

    def mapped(self, local) -> FrameCosts:
        """Apply an elementwise local cost to every cell once (before the sweep)."""
        return self._replace(g=local(self.full()), direct=True)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(n, m, P)."""
        if self.paired:
            n, m, P = self.g.shape
            return n, m, P
        n, A, m, B = self.g.shape
        return n, m, A * B

    def diagonal(self, jrow):
        """(n, P) squared distances of cells (i, jrow[i]); jrow is (n,) int."""
        n, _, P = self.shape
        rows = jnp.arange(n)
        if self.direct:
            if self.paired:
                return self.g[rows, jrow]
            return self.g[rows, :, jrow, :].reshape(n, P)
        if self.paired:
            cross = self.g[rows, jrow]  # (n, P)
            yy = self.yy[jrow]
            d2 = self.xx + yy - 2.0 * cross
        else:
            cross = self.g[rows, :, jrow, :]  # (n, A, B)
            yy = self.yy[jrow]  # (n, B)
            d2 = (self.xx[:, :, None] + yy[:, None, :] - 2.0 * cross).reshape(n, P)
        return jnp.maximum(d2, 0.0)


def frame_costs(X, Y, x_valid=None, y_valid=None, paired: bool = False) -> FrameCosts:
    """Squared Euclidean frame distances ``|x|^2 + |y|^2 - 2 x.y`` for pairs of series.

    One BLAS matrix product; the data are centred on their common mean first, which keeps
    float32 cancellation small for data far from the origin.

    Args:
      X: (A, n, d) series.
      Y: (B, m, d) series; with ``paired=True``, B == A.
      x_valid: optional (A, n) bool, frames to keep; others are zeroed (their cells are
        never read by a length-aware readout).
      y_valid: optional (B, m) bool.
      paired: False for all A * B pairs (a-major), True for the A pairs (X[a], Y[a]).
    """
    if x_valid is not None:
        X = jnp.where(x_valid[..., None], X, 0.0)
    if y_valid is not None:
        Y = jnp.where(y_valid[..., None], Y, 0.0)
    centre = 0.5 * (jnp.mean(X, axis=(0, 1)) + jnp.mean(Y, axis=(0, 1)))
    centre = lax.stop_gradient(centre)  # distances do not depend on it
    Xt = jnp.swapaxes(X - centre, 0, 1)  # (n, A, d), small transposes only
    Yt = jnp.swapaxes(Y - centre, 0, 1)  # (m, B, d)
    xx = jnp.sum(Xt * Xt, axis=-1)
    yy = jnp.sum(Yt * Yt, axis=-1)
    hi = lax.Precision.HIGHEST
    if paired:
        g = jnp.einsum("nad,mad->nma", Xt, Yt, precision=hi)
    else:
        g = jnp.einsum("nad,mbd->namb", Xt, Yt, precision=hi)
    return FrameCosts(g, xx, yy, paired)


def pair_costs(X, Y, x_lengths=None, y_lengths=None, paired: bool = False):
    """Validate two batches of series and return their frame costs and pair lengths.

    Args:
      X: (A, n, d) series.
      Y: (B, m, d) series.
      x_lengths: optional (A,) int true lengths (ragged series padded to n).
      y_lengths: optional (B,) int.
      paired: see ``frame_costs``.

    Returns:
      ``(FrameCosts, x_len (P,) or None, y_len (P,) or None)``.
    """
    X = check_series(X, "X", batched=True)
    Y = check_series(Y, "Y", batched=True)
    if X.shape[-1] != Y.shape[-1]:
        raise ValueError(
            f"X and Y must have the same number of dimensions d, got {X.shape[-1]} and "
            f"{Y.shape[-1]}."
        )
    (A, n, _), (B, m, _) = X.shape, Y.shape
    if paired and A != B:
        raise ValueError(f"paired series need equal batch sizes, got {A} and {B}.")
    x_lengths = check_lengths(x_lengths, A, n, "x_lengths")
    y_lengths = check_lengths(y_lengths, B, m, "y_lengths")
    dtype = jnp.result_type(X, Y)
    X, Y = X.astype(dtype), Y.astype(dtype)

    def valid(lengths, size):
        return None if lengths is None else jnp.arange(size)[None, :] < lengths[:, None]

    costs = frame_costs(X, Y, valid(x_lengths, n), valid(y_lengths, m), paired=paired)
    if paired:
        return costs, x_lengths, y_lengths
    xl = None if x_lengths is None else jnp.repeat(x_lengths, B)
    yl = None if y_lengths is None else jnp.tile(y_lengths, A)
    return costs, xl, yl


def band_mask(n: int, m: int, radius: int | None) -> np.ndarray | None:
    """Sakoe-Chiba band as a static (n, m) bool mask, or None for no band.

    A cell is allowed when ``-radius <= j - i <= radius + (m - n)`` for ``m >= n`` (and the
    mirror image for ``n > m``): the band is widened by the length difference so that the
    end cell stays reachable. This is the band of ``tslearn.metrics.sakoe_chiba_mask``.
    """
    if radius is None:
        return None
    radius = int(radius)
    if radius < 0:
        raise ValueError(f"sakoe_chiba_radius must be >= 0 or None, got {radius}.")
    i = np.arange(n)[:, None]
    j = np.arange(m)[None, :]
    diff = j - i
    if m >= n:
        return (diff >= -radius) & (diff <= radius + (m - n))
    return (diff <= radius) & (diff >= -radius - (n - m))


def _big(dtype) -> float:
    # A finite stand-in for +inf: keeps every gradient finite (no inf - inf).
    return float(jnp.finfo(dtype).max) / 16.0


def _smin3(a, b, c, soft: bool):
    lo = jnp.minimum(jnp.minimum(a, b), c)
    if not soft:
        return lo
    # -log(e^-a + e^-b + e^-c) with the smallest term factored out: two exps, one log1p.
    ab_lo, ab_hi = jnp.minimum(a, b), jnp.maximum(a, b)
    hi = jnp.maximum(ab_hi, c)
    mid = jnp.maximum(ab_lo, jnp.minimum(ab_hi, c))
    return lo - jnp.log1p(jnp.exp(lo - mid) + jnp.exp(lo - hi))


def align(costs: FrameCosts, local=None, soft: bool = False, mask=None, x_len=None, y_len=None):
    """Solve the alignment recursion for a batch of pairs.

    Args:
      costs: the pairs' squared frame distances (``frame_costs``).
      local: optional elementwise map from squared distance to local cost (default: the
        squared distance itself, i.e. DTW). It is applied once to the n * m cells before
        the sweep, not to the padded anti-diagonal slots.
      soft: False for the hard minimum (DTW), True for the log-domain soft minimum (GAK).
      mask: optional static (n, m) bool numpy array; False cells are forbidden.
      x_len: optional (P,) int lengths of the first series (default n).
      y_len: optional (P,) int lengths of the second series (default m).

    Returns:
      (P,) the value ``V[x_len - 1, y_len - 1]`` for every pair.
    """
    n, m, P = costs.shape
    dtype = costs.xx.dtype
    big = _big(dtype)
    K = n + m - 1

    # Anti-diagonal k holds the cells (i, k - i); rows outside the lattice are forbidden.
    kk = np.arange(K)[:, None]
    ii = np.arange(n)[None, :]
    jj = kk - ii
    jc = np.clip(jj, 0, m - 1)
    valid = (jj >= 0) & (jj < m)
    if mask is not None:
        valid &= np.asarray(mask)[np.broadcast_to(ii, (K, n)), jc]

    readout = x_len is not None or y_len is not None
    if readout:
        x_len = jnp.full((P,), n, jnp.int32) if x_len is None else jnp.asarray(x_len, jnp.int32)
        y_len = jnp.full((P,), m, jnp.int32) if y_len is None else jnp.asarray(y_len, jnp.int32)
        k_end = x_len + y_len - 2
        i_end = (x_len - 1)[None, :]

    fill_up = jnp.full((1, P), big, dtype)
    if local is not None:
        costs = costs.mapped(local)

    def step(carry, inp):
        prev1, prev2, out = carry  # V on diagonals k-1 and k-2, (n, P)
        k, jrow, ok = inp
        c_k = costs.diagonal(jrow)
        c_k = jnp.where(ok[:, None], c_k, big)
        up = jnp.concatenate([fill_up, prev1[:-1]], axis=0)  # V[i-1, j]
        corner = jnp.where(k == 0, 0.0, big).astype(dtype)  # V[-1, -1] = 0
        diag = jnp.concatenate([jnp.broadcast_to(corner, (1, P)), prev2[:-1]], axis=0)
        v = jnp.minimum(c_k + _smin3(up, prev1, diag, soft), big)
        if readout:
            here = jnp.take_along_axis(v, i_end, axis=0)[0]
            out = jnp.where(k == k_end, here, out)
        return (v, prev1, out), None

    init = (jnp.full((n, P), big, dtype), jnp.full((n, P), big, dtype), jnp.zeros((P,), dtype))
    xs = (jnp.arange(K, dtype=jnp.int32), jnp.asarray(jc, jnp.int32), jnp.asarray(valid))
    (v_last, _, out), _ = lax.scan(step, init, xs)
    if readout:
        return out
    return v_last[n - 1]
