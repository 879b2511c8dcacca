"""dtw_matrix vs dtaidistance (parallel C) and tslearn: the self matrix of 200 windows of
T=15, D=30, and a cross matrix.

Target (issue 7/8): at least 4x faster than dtaidistance per pair, on the same pairs. Both
sides compute a self matrix's upper triangle only: dtaidistance its 19,900 distinct pairs,
ours the tiles on and above the diagonal (the diagonal tiles in full, so it evaluates more
pairs than it returns). Speedups compare the time to the same 19,900 distances. Our
per-pair time is also given against the issue's limit of about 0.1-0.2 us per pair.
Run: python bench/bench_dtw.py [--n 200] [--json FILE]
"""

from __future__ import annotations

import jax
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import kernels
from iamp_jax.kernels._rows import _split


def _tile_pairs(n: int) -> int:
    tiles, size = _split(n)
    return tiles * (tiles + 1) // 2 * size * size


def run(n: int = 200, T: int = 15, D: int = 30, out: str | None = None, peers: bool = True):
    X = np.random.default_rng(0).normal(size=(n, T, D)).astype(np.float32)
    Y = np.random.default_rng(1).normal(size=(n, T, D)).astype(np.float32)
    distinct = n * (n - 1) // 2
    f = jax.jit(lambda X: kernels.dtw_matrix(X))
    compile_s, run_s = time_jax(f, X)
    ours = np.asarray(f(X))
    rows = [
        dict(
            impl="iamp_jax dtw_matrix(X), self",
            pairs_returned=distinct,
            pairs_evaluated=_tile_pairs(n),
            compile_s=compile_s,
            run_ms=run_s * 1e3,
            us_per_pair=run_s / distinct * 1e6,
        )
    ]
    g = jax.jit(lambda X, Y: kernels.dtw_matrix(X, Y))
    compile_x, run_x = time_jax(g, X, Y)
    rows.append(
        dict(
            impl="iamp_jax dtw_matrix(X, Y), cross",
            pairs_returned=n * n,
            pairs_evaluated=n * n,
            compile_s=compile_x,
            run_ms=run_x * 1e3,
            us_per_pair=run_x / (n * n) * 1e6,
        )
    )
    if peers:
        import tslearn.metrics as tm
        from dtaidistance import dtw_ndim

        Xd = X.astype(np.float64)
        t = time_py(lambda: dtw_ndim.distance_matrix_fast(Xd, parallel=True), repeats=5)
        rows.append(
            dict(
                impl="dtaidistance dtw_ndim (C, parallel), self",
                pairs_returned=distinct,
                pairs_evaluated=distinct,
                compile_s=0.0,
                run_ms=t * 1e3,
                us_per_pair=t / distinct * 1e6,
            )
        )
        ref = dtw_ndim.distance_matrix_fast(Xd, parallel=True)
        iu = np.triu_indices(n, 1)
        err = float(np.max(np.abs(ours[iu] - ref[iu]) / ref[iu]))
        t2 = time_py(lambda: tm.cdist_dtw(Xd, n_jobs=-1), repeats=1)
        rows.append(
            dict(
                impl="tslearn cdist_dtw, self",
                pairs_returned=distinct,
                pairs_evaluated=distinct,
                compile_s=0.0,
                run_ms=t2 * 1e3,
                us_per_pair=t2 / distinct * 1e6,
            )
        )
        peer = rows[2]["us_per_pair"]
        for r in rows:
            r["speedup_per_pair_vs_dtaidistance"] = peer / r["us_per_pair"]
        rows[0]["max_rel_err_vs_dtaidistance"] = err
    return report("dtw_matrix", rows, out)


if __name__ == "__main__":
    main(run, "n", 200, "number of windows")
