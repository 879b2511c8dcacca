"""Tightness and speed of the rigorous Gaussian-vs-ball bounds (docs/design.md §5.13, 8).

Tightness: on close encounters (r 8-20 cm, sigma 2-15 cm, random rotations, centre 0-10 cm
outside the ball) each bound's ratio to a Monte Carlo truth (median, p10, p90, min; min must
stay >= ~1) for the volume bound (eq. 11), the box bound, their minimum and the staircase
with k = 4 and 8. Speed: log_bound_pairs vs log_box_bound_pairs on 2^16 pairs, diagonal and
full covariances, factors precomputed (their cost reported separately), compile time split.

Run: python bench/bench_bound.py [--cases 300] [--json FILE]
"""

from __future__ import annotations

import functools

import jax
import numpy as np
from _common import main, report, time_jax

from iamp_jax import kernels

MC_SAMPLES = 400_000
LOG2_PAIRS = 16


def close_encounters(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    sig = rng.uniform(0.02, 0.15, (n, 3))
    S = (Q * sig[:, None, :] ** 2) @ np.transpose(Q, (0, 2, 1))
    r = rng.uniform(0.08, 0.20, n)
    u = rng.normal(size=(n, 3))
    mu = u / np.linalg.norm(u, axis=1, keepdims=True) * (r + rng.uniform(0.0, 0.10, n))[:, None]
    return mu, S, np.zeros((n, 3)), r


def monte_carlo(mu, S, r, n=MC_SAMPLES, seed=1):
    rng = np.random.default_rng(seed)
    out = np.empty(len(r))
    for i in range(len(r)):
        L = np.linalg.cholesky(S[i])
        z = rng.standard_normal((n, 3)) @ L.T + mu[i]
        out[i] = np.mean(np.einsum("ij,ij->i", z, z) <= r[i] ** 2)
    return out


def tightness_rows(cases: int):
    mu, S, o, r = close_encounters(cases)
    truth = monte_carlo(mu, S, r)
    args = [a.astype(np.float32) for a in (mu, S, o, r)]
    bounds = {
        "volume (eq. 11)": kernels.sphere_collision_bound,
        "box": kernels.sphere_box_bound,
        "min(volume, box)": kernels.sphere_min_bound,
        "staircase k=4 (16 boxes)": functools.partial(kernels.sphere_staircase_bound, k=4),
        "staircase k=8 (64 boxes)": functools.partial(kernels.sphere_staircase_bound, k=8),
    }
    rows = []
    for name, fn in bounds.items():
        b = np.asarray(jax.jit(jax.vmap(fn))(*args), dtype=float)
        q = b / truth
        rows.append(
            dict(
                bound=name,
                cases=cases,
                median_ratio=float(np.median(q)),
                p10=float(np.percentile(q, 10)),
                p90=float(np.percentile(q, 90)),
                min_ratio=float(np.min(q)),
            )
        )
    return rows


def throughput_rows():
    n = 2**LOG2_PAIRS
    rng = np.random.default_rng(2)
    mu, S, o, r = close_encounters(n, seed=3)
    mu = mu + rng.normal(size=mu.shape) * 0.05
    rows = []
    for kind, cov in (("diag", np.diagonal(S, axis1=1, axis2=2).copy()), ("full", S)):
        a32 = [x.astype(np.float32) for x in (mu, cov, o, r)]
        base = None
        for name, factors, kernel in (
            ("log_bound_pairs (volume)", kernels.cov_factors, kernels.log_bound_pairs),
            ("log_box_bound_pairs (box)", kernels.box_factors, kernels.log_box_bound_pairs),
        ):
            fac = jax.jit(factors)
            fc, fr = time_jax(fac, a32[1], repeats=10)
            f = fac(a32[1])
            run = jax.jit(kernel)
            c, t = time_jax(run, a32[0], f, a32[2], a32[3], repeats=20)
            base = base or t
            rows.append(
                dict(
                    kernel=name,
                    cov=kind,
                    pairs=n,
                    compile_s=c,
                    run_ms=t * 1e3,
                    Mpairs_per_s=n / t / 1e6,
                    time_vs_volume=t / base,
                    factors_compile_s=fc,
                    factors_ms=fr * 1e3,
                )
            )
    return rows


def run(cases: int = 300, out: str | None = None):
    doc = report("bound_tightness", tightness_rows(cases), out)
    speed = report(
        "bound_throughput", throughput_rows(), out and out.replace(".json", "_speed.json")
    )
    return {"tightness": doc, "throughput": speed}


if __name__ == "__main__":
    main(run, "cases", 300, "number of close encounters for the tightness table")
