"""Row-by-row alignment of short series, in cache-sized tiles of pairs (DTW and GAK).

The alignment lattice of one pair,

    V[i, j] = c[i, j] (x) (V[i-1, j] (+) V[i-1, j-1] (+) V[i, j-1]),

is solved one row ``i`` at a time, every pair of a tile at once, with the semiring
``((+), (x)) = (min, +)`` for DTW and ``(+, *)`` for the global alignment kernel in the
linear domain (``M = exp(-V)``, the product of local kernels summed over paths). The two
predecessors on the previous row are combined for the whole row at once; the third, on the
same row, is a sequential chain of ``m`` elementwise operations that XLA fuses into one loop
over the tile's pairs, so every cell is a handful of register operations. The pairs of a
tile are the minor, contiguous axis.

Tiles. ``X`` and ``Y`` are cut into blocks of at most ``TILE`` series (``Y`` into wider
blocks of up to ``TILE**2 / ta`` series when ``X``'s blocks hold only ``ta < TILE``). A
block pair is one BLAS product of its frames (``(n ta, d) x (d, m tb)``), laid out as
``(n, ta, m, tb)``, so row ``i`` of every pair is one contiguous slab and no transpose is
needed. The product and
the sweep of a tile stay in cache; tiles run one after another (``lax.map``). For a self
matrix only the block pairs on and above the diagonal are computed.

GAK in the linear domain is exact as long as no value leaves float32's normal range. Each
row is divided by its maximum (per pair; the logs of the divisors are summed), and the
sweep records the smallest normalised value of any valid cell. A tile whose smallest value
fell below ``_GAK_FLOOR`` (far frames under a small bandwidth) is recomputed in the log
domain by the anti-diagonal engine (``_alignment.align``), so the result keeps float32's
relative precision in every case.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

from ._alignment import FrameCosts, _big, align

__all__ = ["ROW_MAX", "GAK_ROW_MAX", "TILE", "row_align", "paired_align", "local_gak_cost"]

ROW_MAX = 64
"""Longest series (frames) that DTW runs on the row engine. Its body holds one operation
per column, so longer series use the anti-diagonal engine, whose body does not grow."""

GAK_ROW_MAX = 32
"""The same for GAK. Past about 32 frames the far corners of the lattice underflow the
linear domain often enough that the log-domain fallback costs more than it saves
(measured on random walks: 120 x 120 pairs of 32 frames took 126 ms on the row engine
against 216 ms on the anti-diagonal one, and 513 against 431 ms at 48 frames)."""

TILE = 40
"""Most series per tile side: a tile's product is ``n * m * TILE**2`` floats (1.4 MB at
n = m = 15), which fits in the L2 cache."""

_GAK_FLOOR = 1e-30  # smallest trusted normalised value (float32's normal range ends at 1.2e-38)


def local_gak_cost(sqdist, sigma):
    """``-log k`` of GAK's local kernel ``k = e^-a / (2 - e^-a)``, ``a = d^2 / (2 sigma^2)``."""
    a = sqdist / (2.0 * sigma * sigma)
    return a + jnp.log1p(-0.5 * jnp.exp(-a)) + jnp.log(2.0)


def _sweep(g, xx, yy, *, soft, sigma, mask, x_valid, y_valid, x_end=None, y_end=None):
    """Solve the lattice of every pair of one block, row by row.

    Args:
      g: (n, Pa, m, Pb) frame cross products <x_i, y_j>.
      xx: (n, Pa or 1, 1, Pb or 1) squared norms of the x frames, row by row.
      yy: (Pa or 1, m, Pb) squared norms of the y frames.
      soft: False for DTW, True for GAK (linear domain).
      sigma: () GAK bandwidth (unused for DTW).
      mask: optional static (n, m) bool band (DTW only).
      x_valid: optional (n, Pa or 1, 1, Pb or 1) bool, valid x frames (GAK).
      y_valid: optional (Pa or 1, m, Pb) bool, valid y frames (GAK).
      x_end: optional int array broadcastable to (Pa, Pb), the last row to read.
      y_end: optional (Pb,) int, the last column to read.

    Returns:
      DTW: (Pa, Pb) squared DTW cost. GAK: ``((Pa, Pb) log M at the end, () bool: every
      valid normalised value stayed above _GAK_FLOOR)``.
    """
    n, Pa, m, Pb = g.shape
    dtype = g.dtype
    big = _big(dtype)
    readout = x_end is not None
    pick = None if not readout else jnp.arange(m)[:, None] == y_end[None, :]  # (m, Pb)
    rows = jnp.arange(n, dtype=jnp.int32)
    band = None if mask is None else jnp.asarray(np.asarray(mask)[:, None, :, None])

    def local(g_i, xx_i, i):
        d2 = jnp.maximum(xx_i + yy - 2.0 * g_i, 0.0)  # (Pa, m, Pb)
        if not soft:
            return d2 if band is None else jnp.where(band[i], d2, big)
        e = jnp.exp(-d2 / (2.0 * sigma * sigma))
        return e / (2.0 - e)

    def combine(prev, corner):
        # (+) of the two predecessors on the previous row, for the whole row at once.
        head = jnp.full((Pa, 1, Pb), corner, dtype)
        shifted = jnp.concatenate([head, prev[:, :-1]], axis=1)  # V[i-1, j-1]
        return jnp.minimum(prev, shifted) if not soft else prev + shifted

    def chain(c, u):
        # The same-row predecessor: a sequential chain over j, elementwise over pairs.
        if not soft:
            out = [c[:, 0] + u[:, 0]]
            for j in range(1, m):
                out.append(c[:, j] + jnp.minimum(u[:, j], out[-1]))
            return jnp.minimum(jnp.stack(out, axis=1), big)
        out = [c[:, 0] * u[:, 0]]
        for j in range(1, m):
            out.append(c[:, j] * (u[:, j] + out[-1]))
        return jnp.stack(out, axis=1)

    def at_end(v):
        if pick is None:
            return v[:, m - 1]
        return jnp.sum(jnp.where(pick[None], v, 0.0), axis=1)

    if not soft:

        def step(carry, inp):
            prev, out = carry
            g_i, xx_i, i = inp
            v = chain(local(g_i, xx_i, i), combine(prev, jnp.where(i == 0, 0.0, big)))
            if readout:
                out = jnp.where(i == x_end, at_end(v), out)
            return (v, out), None

        init = (jnp.full((Pa, m, Pb), big, dtype), jnp.zeros((Pa, Pb), dtype))
        (v, out), _ = lax.scan(step, init, (g, xx, rows))
        return out if readout else at_end(v)

    def step(carry, inp):
        prev, logs, low, out = carry
        g_i, xx_i, ok_i, i = inp
        k = local(g_i, xx_i, i)
        valid = True if y_valid is None else y_valid
        if ok_i is not None:
            valid = jnp.logical_and(valid, ok_i)
        if x_valid is not None or y_valid is not None:
            k = jnp.where(valid, k, 0.0)
        v = chain(k, combine(prev, jnp.where(i == 0, 1.0, 0.0)))
        top = lax.stop_gradient(jnp.max(v, axis=1))  # (Pa, Pb); the scale cancels exactly
        top = jnp.where(top > 0.0, top, 1.0)
        v = v * (1.0 / top)[:, None, :]
        logs = logs + jnp.log(top)
        low = jnp.minimum(low, jnp.min(jnp.where(valid, lax.stop_gradient(v), 1.0)))
        if readout:
            end = at_end(v)
            here = jnp.log(jnp.where(end > 0.0, end, 1.0)) + logs
            out = jnp.where(i == x_end, here, out)
        return (v, logs, low, out), None

    zeros = jnp.zeros((Pa, Pb), dtype)
    init = (jnp.zeros((Pa, m, Pb), dtype), zeros, jnp.asarray(1.0, dtype), zeros)
    (v, logs, low, out), _ = lax.scan(step, init, (g, xx, x_valid, rows))
    if not readout:
        end = at_end(v)
        out = jnp.log(jnp.where(end > 0.0, end, 1.0)) + logs
    return out, low >= _GAK_FLOOR


def _split(count: int, most: int = TILE) -> tuple[int, int]:
    """(number of tiles, tile size <= most) covering ``count`` series, least padding."""
    tiles = -(-count // most)
    return tiles, -(-count // tiles)


def _blocks(Z, valid, tiles, size):
    """(tiles, n, size, d) centred frames, (tiles, n, size) squared norms, padded with zeros."""
    A, n, d = Z.shape
    pad = tiles * size - A
    if valid is not None:
        Z = jnp.where(valid[..., None], Z, 0.0)
    Z = jnp.concatenate([Z, jnp.zeros((pad, n, d), Z.dtype)]) if pad else Z
    Zt = jnp.swapaxes(Z.reshape(tiles, size, n, d), 1, 2)
    return Zt, jnp.sum(Zt * Zt, axis=-1)


def _pad_lengths(lengths, count, n, tiles, size):
    if lengths is None:
        lengths = jnp.full((count,), n, jnp.int32)
    pad = tiles * size - count
    full = jnp.concatenate([lengths, jnp.full((pad,), n, jnp.int32)]) if pad else lengths
    return full.reshape(tiles, size)


def row_align(X, Y, *, soft, sigma=None, mask=None, x_lengths=None, y_lengths=None,
              symmetric=False):  # fmt: skip
    """Alignment values of every pair ``(X[a], Y[b])`` by the tiled row engine.

    Args:
      X: (A, n, d) validated float series.
      Y: (B, m, d) series (ignored when ``symmetric``: Y is X).
      soft: False for DTW, True for GAK.
      sigma: () GAK bandwidth.
      mask: optional static (n, m) bool band (DTW).
      x_lengths: optional (A,) int true lengths.
      y_lengths: optional (B,) int.
      symmetric: Y is X; only the block pairs on and above the diagonal are computed.

    Returns:
      (A, B): DTW, the squared cost of the best path; GAK, ``log`` of the unnormalised
      kernel.
    """
    if symmetric:
        Y, y_lengths = X, x_lengths
    (A, n, d), (B, m, _) = X.shape, Y.shape
    dtype = X.dtype
    centre = lax.stop_gradient(0.5 * (jnp.mean(X, axis=(0, 1)) + jnp.mean(Y, axis=(0, 1))))
    ragged = x_lengths is not None or y_lengths is not None

    def valid(lengths, size):
        return None if lengths is None else jnp.arange(size)[None, :] < lengths[:, None]

    na, ta = _split(A)
    # A thin tile (few rows, as one window against a model's import set) is widened to
    # the same number of pairs, so that a small query runs as one tile, one loop.
    nb, tb = (na, ta) if symmetric else _split(B, max(TILE, TILE * TILE // ta))
    Xt, xn = _blocks(X - centre, valid(x_lengths, n), na, ta)
    Yt, yn = (Xt, xn) if symmetric else _blocks(Y - centre, valid(y_lengths, m), nb, tb)
    xl = _pad_lengths(x_lengths, A, n, na, ta)
    yl = _pad_lengths(y_lengths, B, m, nb, tb)
    pairs = [(a, b) for a in range(na) for b in range(a if symmetric else 0, nb)]
    ia = jnp.asarray([p[0] for p in pairs], jnp.int32)
    ib = jnp.asarray([p[1] for p in pairs], jnp.int32)
    if sigma is not None:
        sigma = jnp.asarray(sigma, dtype)

    def tile(ab):
        a, b = ab
        x, y, xx, yy = Xt[a], Yt[b], xn[a], yn[b]  # (n, ta, d), (m, tb, d), (n, ta), (m, tb)
        g = (x.reshape(n * ta, d) @ y.reshape(m * tb, d).T).reshape(n, ta, m, tb)
        ends = {}
        if ragged:
            ends = dict(x_end=(xl[a] - 1)[:, None], y_end=yl[b] - 1)
        common = dict(
            xx=xx[:, :, None, None], yy=yy[None], soft=soft, sigma=sigma, mask=mask, **ends
        )
        if not soft:
            return _sweep(g, x_valid=None, y_valid=None, **common)
        xv = None if not ragged else (jnp.arange(n)[:, None] < xl[a][None, :])[:, :, None, None]
        yv = None if not ragged else (jnp.arange(m)[:, None] < yl[b][None, :])[None]
        out, ok = _sweep(g, x_valid=xv, y_valid=yv, **common)

        def in_log_domain(_):
            costs = FrameCosts(g, xx, yy, paired=False)
            lens = {}
            if ragged:
                lens = dict(x_len=jnp.repeat(xl[a], tb), y_len=jnp.tile(yl[b], ta))
            local = lambda d2: local_gak_cost(d2, sigma)  # noqa: E731
            return -align(costs, local=local, soft=True, **lens).reshape(ta, tb)

        return lax.cond(ok, lambda _: out, in_log_domain, None)

    blocks = lax.map(tile, (ia, ib))  # (tiles, ta, tb)
    full = jnp.zeros((na, nb, ta, tb), dtype).at[ia, ib].set(blocks)
    full = jnp.swapaxes(full, 1, 2).reshape(na * ta, nb * tb)
    if symmetric:
        upper = np.arange(na * ta)[:, None] // ta <= np.arange(nb * tb)[None, :] // tb
        full = jnp.where(upper, full, full.T)
    return full[:A, :B]


def paired_align(X, Y, *, soft, sigma=None, x_lengths=None, y_lengths=None):
    """Alignment values of the pairs ``(X[a], Y[a])`` by the row engine (one block).

    Args:
      X: (A, n, d) validated float series.
      Y: (A, m, d).
      soft, sigma, x_lengths, y_lengths: as ``row_align``.

    Returns:
      (A,) values, as ``row_align``'s diagonal.
    """
    (A, n, _), (_, m, _) = X.shape, Y.shape
    centre = lax.stop_gradient(0.5 * (jnp.mean(X, axis=(0, 1)) + jnp.mean(Y, axis=(0, 1))))
    xv = None if x_lengths is None else jnp.arange(n)[None, :] < x_lengths[:, None]
    yv = None if y_lengths is None else jnp.arange(m)[None, :] < y_lengths[:, None]
    X = X - centre if xv is None else jnp.where(xv[..., None], X - centre, 0.0)
    Y = Y - centre if yv is None else jnp.where(yv[..., None], Y - centre, 0.0)
    g = jnp.einsum("and,amd->nma", X, Y)[:, None]  # (n, 1, m, A)
    xx = jnp.sum(X * X, axis=-1).T[:, None, None, :]  # (n, 1, 1, A)
    yy = jnp.sum(Y * Y, axis=-1).T[None]  # (1, m, A)
    ragged = x_lengths is not None or y_lengths is not None
    ends = {}
    if ragged:
        xl = jnp.full((A,), n, jnp.int32) if x_lengths is None else x_lengths
        yl = jnp.full((A,), m, jnp.int32) if y_lengths is None else y_lengths
        ends = dict(x_end=(xl - 1)[None, :], y_end=yl - 1)
    common = dict(xx=xx, yy=yy, soft=soft, sigma=sigma, mask=None, **ends)
    if not soft:
        return _sweep(g, x_valid=None, y_valid=None, **common)[0]
    xvr = None if xv is None else xv.T[:, None, None, :]
    yvr = None if yv is None else yv.T[None]
    if ragged and xvr is None:
        xvr = jnp.ones((n, 1, 1, A), bool)
    if ragged and yvr is None:
        yvr = jnp.ones((1, m, A), bool)
    out, ok = _sweep(g, x_valid=xvr, y_valid=yvr, **common)

    def in_log_domain(_):
        costs = FrameCosts(g[:, 0], xx[:, 0, 0], yy[0], paired=True)
        lens = {} if not ragged else dict(x_len=ends["x_end"][0] + 1, y_len=ends["y_end"] + 1)
        local = lambda d2: local_gak_cost(d2, sigma)  # noqa: E731
        return -align(costs, local=local, soft=True, **lens)

    return lax.cond(ok, lambda _: out[0], in_log_domain, None)
