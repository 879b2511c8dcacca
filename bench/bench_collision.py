"""sphere_collision_bound vmapped over 2^18 random pairs vs a vectorised numpy bisection.

Target (issue 1/5): at least 20 million bounds per second on 2 cores.
Run: python bench/bench_collision.py [--log2n 18] [--json FILE]
"""

from __future__ import annotations

import jax
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import kernels


def random_pairs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    sig = rng.uniform(0.02, 0.15, (n, 3))
    S = (Q * sig[:, None, :] ** 2) @ np.transpose(Q, (0, 2, 1))
    mu = rng.normal(size=(n, 3)) * 0.3
    o = np.zeros((n, 3))
    r = rng.uniform(0.08, 0.2, n)
    return mu, S, o, r


def numpy_bisection_bound(mu, S, o, r, iters: int = 40):
    """Reference: eigendecomposition + bisection on lambda, vectorised numpy (float64)."""
    w, U = np.linalg.eigh(S)
    m = np.einsum("nji,nj->ni", U, mu - o)
    inside = np.linalg.norm(m, axis=1) <= r
    lo = np.zeros(len(r))
    hi = np.maximum(np.linalg.norm(m, axis=1) / r - 1, 0) / w[:, 0] + 1e-12
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        g = np.linalg.norm(m / (1 + mid[:, None] * w), axis=1)
        out = g > r
        lo = np.where(out, mid, lo)
        hi = np.where(out, hi, mid)
    lam = np.where(inside, 0.0, hi)
    v = m / (1 + lam[:, None] * w)
    d = v - m
    maha = np.sum(d * d / w, axis=1)
    logf = -1.5 * np.log(2 * np.pi) - 0.5 * np.sum(np.log(w), axis=1) - 0.5 * maha
    return np.minimum(1.0, 4 / 3 * np.pi * r**3 * np.exp(logf))


def run(log2n: int = 18, out: str | None = None):
    n = 2**log2n
    mu, S, o, r = random_pairs(n)
    args32 = [a.astype(np.float32) for a in (mu, S, o, r)]
    f = jax.jit(jax.vmap(kernels.sphere_collision_bound))
    compile_s, run_s = time_jax(f, *args32, repeats=20)
    ours = np.asarray(f(*args32))
    diag = [mu, np.diagonal(S, axis1=1, axis2=2).copy(), o, r]
    cd, rd = time_jax(f, *[a.astype(np.float32) for a in diag], repeats=20)  # retraces: (3,) cov
    t_np = time_py(lambda: numpy_bisection_bound(mu, S, o, r), repeats=2)
    ref = numpy_bisection_bound(mu, S, o, r)
    rel = np.abs(ours - ref) / np.maximum(ref, 1e-30)
    big = ref > 1e-6
    rows = [
        dict(
            impl="kernels.sphere_collision_bound (full cov, f32)",
            pairs=n,
            compile_s=compile_s,
            run_ms=run_s * 1e3,
            Mbounds_per_s=n / run_s / 1e6,
        ),
        dict(
            impl="kernels.sphere_collision_bound (diag cov, f32)",
            pairs=n,
            compile_s=cd,
            run_ms=rd * 1e3,
            Mbounds_per_s=n / rd / 1e6,
        ),
        dict(
            impl="numpy eigh + bisection (f64)",
            pairs=n,
            compile_s=0.0,
            run_ms=t_np * 1e3,
            Mbounds_per_s=n / t_np / 1e6,
        ),
    ]
    for row in rows:
        row["speedup_vs_numpy"] = t_np / (row["run_ms"] / 1e3)
    rows[0]["median_rel_err_vs_numpy(bound>1e-6)"] = float(np.median(rel[big]))
    rows[0]["p99_rel_err_vs_numpy(bound>1e-6)"] = float(np.percentile(rel[big], 99))
    return report("collision_bound", rows, out)


if __name__ == "__main__":
    main(run, "log2n", 18, "log2 of the number of pairs")
