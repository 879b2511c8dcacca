"""gak_matrix vs tslearn cdist_gak: 100 windows of T=15, D=30.

Target (issue 1/5): at least 20x faster than tslearn.
Run: python bench/bench_gak.py [--n 100] [--json FILE]
"""

from __future__ import annotations

import jax
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import kernels


def run(n: int = 100, T: int = 15, D: int = 30, out: str | None = None, peers: bool = True):
    X = np.random.default_rng(0).normal(size=(n, T, D)).astype(np.float32)
    sigma = 8.0
    f = jax.jit(kernels.gak_matrix)
    compile_s, run_s = time_jax(f, X, X, sigma)
    rows = [dict(impl="iamp_jax.kernels.gak_matrix", n=n, compile_s=compile_s, run_ms=run_s * 1e3)]
    if peers:
        import tslearn.metrics as tm

        Xd = X.astype(np.float64)
        tm.cdist_gak(Xd[:2], sigma=sigma)  # numba warm-up, not counted
        t = time_py(lambda: tm.cdist_gak(Xd, sigma=sigma), repeats=2)
        ref = tm.cdist_gak(Xd, sigma=sigma)
        rows.append(dict(impl="tslearn cdist_gak", n=n, compile_s=0.0, run_ms=t * 1e3))
        rows[0]["max_abs_err_vs_tslearn"] = float(np.max(np.abs(np.asarray(f(X, X, sigma)) - ref)))
        for r in rows:
            r["speedup_vs_tslearn"] = rows[1]["run_ms"] / r["run_ms"]
    return report("gak_matrix", rows, out)


if __name__ == "__main__":
    main(run, "n", 100, "number of windows")
