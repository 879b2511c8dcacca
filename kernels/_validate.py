"""Host-side input validation shared by the kernels (skipped for traced values)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "is_concrete",
    "check_finite",
    "as_float",
    "check_series",
    "check_lengths",
    "check_pair",
]


def as_float(x, name: str):
    """A finite JAX floating array (float32 by default, float64 kept under x64).

    NaN/inf raise a ValueError naming ``name`` when the values are concrete.
    """
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    return check_finite(x, name)


def is_concrete(x) -> bool:
    """True when ``x`` holds values on the host side (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def check_finite(x, name: str):
    """Raise a clear error for NaN/inf in a concrete array (skipped under tracing)."""
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(
            f"{name} contains NaN or inf values. Fill or drop missing values first (for "
            "ragged series, pass per-series lengths instead of NaN padding)."
        )
    return x


def check_series(x, name: str, batched: bool):
    """Validate a series (n, d) or a batch (A, n, d); returns it as a float array."""
    x = as_float(x, name)
    want = 3 if batched else 2
    shape = "(A, n, d)" if batched else "(n, d)"
    if x.ndim != want:
        raise ValueError(
            f"{name} must have shape {shape}, got {x.shape}. Reshape univariate series to (n, 1)."
        )
    if x.shape[-2] < 1:
        raise ValueError(f"{name} has no frames (shape {x.shape}).")
    return x


def check_lengths(lengths, count: int, n: int, name: str):
    """Validate optional per-series lengths; concrete values are range-checked."""
    if lengths is None:
        return None
    lengths = jnp.asarray(lengths)
    if lengths.shape != (count,):
        raise ValueError(f"{name} must have shape ({count},), got {lengths.shape}.")
    if is_concrete(lengths):
        lo, hi = int(np.min(np.asarray(lengths))), int(np.max(np.asarray(lengths)))
        if lo < 1 or hi > n:
            raise ValueError(f"{name} must lie in [1, {n}], got values in [{lo}, {hi}].")
    return lengths.astype(jnp.int32)


def check_pair(X, Y, x_lengths, y_lengths, what: str):
    """Validate the two batches of a pairwise matrix; ``Y=None`` (or ``Y is X`` with the
    same lengths) is the symmetric self matrix of X.

    Returns:
      ``(X, Y, x_lengths, y_lengths, symmetric)``, the series as float arrays.
    """
    if Y is None and y_lengths is not None:
        raise ValueError(f"y_lengths needs Y: with Y=None the {what} of X uses x_lengths.")
    symmetric = Y is None or (Y is X and y_lengths is x_lengths)
    if symmetric:
        Y, y_lengths = X, x_lengths
    X = check_series(X, "X", batched=True)
    Y = X if symmetric else check_series(Y, "Y", batched=True)
    return X, Y, x_lengths, y_lengths, symmetric
