"""dtw_matrix vs dtaidistance (parallel C) and tslearn: 200 windows of T=15, D=30.

Target (issue 1/5): at least 4x faster per pair than dtaidistance's parallel C.
Run: python bench/bench_dtw.py [--n 200] [--json FILE]
"""

from __future__ import annotations

import jax
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import kernels


def run(n: int = 200, T: int = 15, D: int = 30, out: str | None = None, peers: bool = True):
    X = np.random.default_rng(0).normal(size=(n, T, D)).astype(np.float32)
    f = jax.jit(kernels.dtw_matrix)
    compile_s, run_s = time_jax(f, X, X)
    ours = np.asarray(f(X, X))
    pairs = n * n  # we compute the full matrix
    rows = [
        dict(
            impl="iamp_jax.kernels.dtw_matrix",
            pairs=pairs,
            compile_s=compile_s,
            run_ms=run_s * 1e3,
            us_per_pair=run_s / pairs * 1e6,
        )
    ]
    if peers:
        import tslearn.metrics as tm
        from dtaidistance import dtw_ndim

        Xd = X.astype(np.float64)
        t = time_py(lambda: dtw_ndim.distance_matrix_fast(Xd, parallel=True), repeats=5)
        upper = n * (n - 1) // 2  # dtaidistance computes the upper triangle only
        rows.append(
            dict(
                impl="dtaidistance dtw_ndim (C, parallel)",
                pairs=upper,
                compile_s=0.0,
                run_ms=t * 1e3,
                us_per_pair=t / upper * 1e6,
            )
        )
        ref = dtw_ndim.distance_matrix_fast(Xd, parallel=True)
        iu = np.triu_indices(n, 1)
        err = float(np.max(np.abs(ours[iu] - ref[iu]) / ref[iu]))
        t2 = time_py(lambda: tm.cdist_dtw(Xd, n_jobs=-1), repeats=1)
        rows.append(
            dict(
                impl="tslearn cdist_dtw",
                pairs=upper,
                compile_s=0.0,
                run_ms=t2 * 1e3,
                us_per_pair=t2 / upper * 1e6,
            )
        )
        for r in rows:
            r["speedup_vs_dtaidistance"] = rows[1]["us_per_pair"] / r["us_per_pair"]
        rows[0]["max_rel_err_vs_dtaidistance"] = err
    return report("dtw_matrix", rows, out)


if __name__ == "__main__":
    main(run, "n", 200, "number of windows")
