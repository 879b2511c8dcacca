"""Closed-form eigendecomposition of batches of symmetric 3x3 matrices (no LAPACK).

Batched LAPACK ``eigh`` runs one matrix per call on CPU (docs/design.md §8), so the box bound uses
this elementwise kernel instead. Inputs and outputs are struct-of-arrays: six (...,) entry
arrays in, three eigenvalues and nine eigenvector entries out.

Method (the robust variant of the trigonometric solution):

1. Scale by the largest entry, centre ``B = (A - q I) / p`` with ``q = tr A / 3`` and
   ``p = sqrt(tr((A - q I)^2) / 6)``, so ``B`` has eigenvalues ``2 cos(phi + 2 pi j / 3)``
   with ``cos(3 phi) = det(B) / 2``.
2. Of the largest and smallest root, take the one farther from the middle one (the largest
   when ``det B >= 0``). It is isolated by at least 3 (in units of ``p``) and insensitive to
   rounding of ``det B`` near +-1, so its eigenvector, the largest cross product of two rows
   of ``B - beta I`` (rank 2), is well conditioned.
3. Complete it to an orthonormal basis ``{w, u, v}`` and diagonalise the 2x2 matrix
   ``[u v]^T A [u v]`` by one Jacobi rotation (``atan2``), which is stable even when the
   remaining two eigenvalues coincide or nearly do.

The result is backward stable: ``U`` is orthonormal and ``U^T A U`` is diagonal up to a few
ulps of ``||A||`` for every input, repeated eigenvalues included (where any orthonormal basis
of the eigenspace is a valid answer; an exactly scalar matrix returns ``U = I``). Small
eigenvalues of ill-conditioned matrices are accurate to ``eps ||A||`` absolutely, not
relatively. Not differentiable at repeated eigenvalues; callers stop gradients.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["eigh3"]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _matvec(e, x):
    e00, e01, e02, e11, e12, e22 = e
    return (
        e00 * x[0] + e01 * x[1] + e02 * x[2],
        e01 * x[0] + e11 * x[1] + e12 * x[2],
        e02 * x[0] + e12 * x[1] + e22 * x[2],
    )


def _pick(cond, a, b):
    return tuple(jnp.where(cond, x, y) for x, y in zip(a, b))


def _sort2(a, b):
    """(eigenvalue, vector) pairs a, b -> ascending by eigenvalue."""
    swap = b[0] < a[0]
    lo = (jnp.where(swap, b[0], a[0]), _pick(swap, b[1], a[1]))
    hi = (jnp.where(swap, a[0], b[0]), _pick(swap, a[1], b[1]))
    return lo, hi


def eigh3(entries):
    """Eigenvalues (ascending) and orthonormal eigenvectors of symmetric 3x3 matrices.

    Args:
      entries: 6 arrays (...,): A00, A01, A02, A11, A12, A22.

    Returns:
      ``(w, u)``: ``w`` 3 arrays (...,) of ascending eigenvalues; ``u`` 9 arrays (...,), the
      row-major entries of ``U`` whose column ``j`` is the eigenvector of ``w[j]``, so that
      ``A = U diag(w) U^T``.
    """
    a = tuple(jnp.asarray(x) for x in entries)
    scale = jnp.max(jnp.stack([jnp.abs(x) for x in a]), axis=0)
    scale = jnp.where(scale > 0, scale, 1.0)
    a = tuple(x / scale for x in a)
    a00, a01, a02, a11, a12, a22 = a
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    # A = q I (any basis is an eigenbasis: take I); tested on the entries, as rounding of q
    # can leave a nonzero p2 for an exactly scalar matrix.
    scalar = ((a01 == 0) & (a02 == 0) & (a12 == 0) & (a00 == a11) & (a11 == a22)) | (
        p2 <= jnp.finfo(p2.dtype).tiny
    )
    inv_p = 1.0 / jnp.sqrt(jnp.where(scalar, 1.0, p2))
    c00, c01, c02, c11, c12, c22 = (x * inv_p for x in (b00, a01, a02, b11, a12, b22))
    minors = (c11 * c22 - c12 * c12, c01 * c22 - c12 * c02, c01 * c12 - c11 * c02)
    half_det = 0.5 * (c00 * minors[0] - c01 * minors[1] + c02 * minors[2])
    half_det = jnp.clip(half_det, -1.0, 1.0)
    phi = jnp.arccos(half_det) / 3.0
    top = half_det >= 0  # the largest root is the isolated one
    beta = jnp.where(top, 2.0 * jnp.cos(phi), 2.0 * jnp.cos(phi + 2.0 * jnp.pi / 3.0))

    r0, r1, r2 = (c00 - beta, c01, c02), (c01, c11 - beta, c12), (c02, c12, c22 - beta)
    x01, x02, x12 = _cross(r0, r1), _cross(r0, r2), _cross(r1, r2)
    n01, n02, n12 = _dot(x01, x01), _dot(x02, x02), _dot(x12, x12)
    best = _pick(n01 >= n02, x01, x02)
    nbest = jnp.maximum(n01, n02)
    best = _pick(nbest >= n12, best, x12)
    nbest = jnp.maximum(nbest, n12)
    one, zero = jnp.ones_like(q), jnp.zeros_like(q)
    w = tuple(x / jnp.sqrt(jnp.where(scalar, 1.0, nbest)) for x in best)
    w = _pick(scalar, (one, zero, zero), w)

    # Orthonormal complement {u, v} of w: zero the smaller of w0, w1 (norm^2 >= 1/2).
    big0 = jnp.abs(w[0]) > jnp.abs(w[1])
    u = _pick(big0, (-w[2], zero, w[0]), (zero, w[2], -w[1]))
    u = tuple(x / jnp.sqrt(_dot(u, u)) for x in u)
    v = _cross(w, u)
    Au, Av = _matvec(a, u), _matvec(a, v)
    j00, j01, j11 = _dot(u, Au), _dot(u, Av), _dot(v, Av)
    theta = 0.5 * jnp.arctan2(2.0 * j01, j00 - j11)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    e1 = tuple(ct * x + st * y for x, y in zip(u, v))
    e2 = tuple(ct * y - st * x for x, y in zip(u, v))
    l1 = ct * ct * j00 + 2.0 * ct * st * j01 + st * st * j11
    l2 = st * st * j00 - 2.0 * ct * st * j01 + ct * ct * j11
    lw = _dot(w, _matvec(a, w))
    # Exactly scalar matrices: U = I, eigenvalues the diagonal.
    e1 = _pick(scalar, (zero, one, zero), e1)
    e2 = _pick(scalar, (zero, zero, one), e2)
    lw, l1, l2 = (jnp.where(scalar, d, x) for d, x in ((a00, lw), (a11, l1), (a22, l2)))

    p0, p1 = _sort2((lw, w), (l1, e1))
    p1, p2_ = _sort2(p1, (l2, e2))
    p0, p1 = _sort2(p0, p1)
    cols = (p0, p1, p2_)
    vals = tuple(c[0] * scale for c in cols)
    u_rows = tuple(cols[j][1][i] for i in range(3) for j in range(3))
    return vals, u_rows
