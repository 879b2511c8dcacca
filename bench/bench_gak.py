"""gak_matrix vs tslearn cdist_gak: the normalised self Gram of 200 windows of T=15, D=30,
and a cross Gram.

Target (issue 7/8): at least 20x faster than tslearn on the 200 x 200 self Gram. Both
sides compute its upper triangle and normalise by the diagonal. The cross row (200 x 200
distinct series, normalisers included) has no tslearn row: tslearn's cross Gram is the
same loop over all pairs.
Run: python bench/bench_gak.py [--n 200] [--json FILE]
"""

from __future__ import annotations

import jax
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import kernels


def run(n: int = 200, T: int = 15, D: int = 30, out: str | None = None, peers: bool = True):
    X = np.random.default_rng(0).normal(size=(n, T, D)).astype(np.float32)
    Y = np.random.default_rng(1).normal(size=(n, T, D)).astype(np.float32)
    sigma = 8.0
    f = jax.jit(lambda X, s: kernels.gak_matrix(X, None, s))
    compile_s, run_s = time_jax(f, X, sigma)
    rows = [dict(impl="iamp_jax gak_matrix(X), self", n=n, compile_s=compile_s, run_ms=run_s * 1e3)]
    g = jax.jit(lambda X, Y, s: kernels.gak_matrix(X, Y, s))
    compile_x, run_x = time_jax(g, X, Y, sigma)
    rows.append(
        dict(impl="iamp_jax gak_matrix(X, Y), cross", n=n, compile_s=compile_x, run_ms=run_x * 1e3)
    )
    if peers:
        import tslearn.metrics as tm

        Xd = X.astype(np.float64)
        tm.cdist_gak(Xd[:2], sigma=sigma)  # numba warm-up, not counted
        t = time_py(lambda: tm.cdist_gak(Xd, sigma=sigma), repeats=2)
        ref = tm.cdist_gak(Xd, sigma=sigma)
        rows.append(dict(impl="tslearn cdist_gak, self", n=n, compile_s=0.0, run_ms=t * 1e3))
        rows[0]["max_abs_err_vs_tslearn"] = float(np.max(np.abs(np.asarray(f(X, sigma)) - ref)))
        for r in rows:
            r["speedup_vs_tslearn_self"] = rows[2]["run_ms"] / r["run_ms"]
    return report("gak_matrix", rows, out)


if __name__ == "__main__":
    main(run, "n", 200, "number of windows")
