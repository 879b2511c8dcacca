"""A calibrated DTW nearest-neighbour classifier behind eq. 3's interface (issue 8/12).

1-NN DTW is the classic baseline for series classification, and on held-out people it
beat the IVM (docs/benchmarks.md). This turns it into class probabilities p(c | x) that
eq. 4 can weight its hypotheses by:

    s_c(x) = mean of the k smallest DTW(x, r) over the references r of class c
    p(c | x) = (1 - eps) softmax_c(log pi_c - s_c(x) / tau) + eps / C

(a kernel-density likelihood of each class with the nearest references, a prior pi, and
a floor eps that keeps a confident mistake finite). With k = 1 and a flat prior, the
argmax is the 1-NN DTW label. k, tau and eps are chosen by the held-out negative
log-likelihood: each training window is scored against the references of the other
groups (subjects) only, the same distance matrix serving every candidate, so the choice
is made across people, like the IVM's. ``cv_nll_`` (mean held-out NLL per window) and
``cv_accuracy_`` are what ``PredictorConfig(intention="auto")`` compares with the IVM's.

Windows are standardised as the IVM's are (``_series.scaling``). Prediction is one DTW
row against the stored references (``knn_predict_proba``, jittable).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .. import kernels
from ._series import scaling

__all__ = ["DTWKNN", "DTWKNNParams", "knn_predict_proba"]

K_GRID = (1, 3, 5)
"""Neighbours per class tried."""
EPS_GRID = (0.0, 0.01, 0.03, 0.1, 0.2)
"""Uniform floors tried."""
TAU_GRID = tuple(float(t) for t in np.geomspace(0.02, 5.0, 25))
"""Temperatures tried, times the median gap between the two best class scores."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DTWKNNParams:
    """A fitted DTWKNN as a pytree (everything ``knn_predict_proba`` needs)."""

    refs: jax.Array
    """(R, T, d) standardised reference windows."""
    onehot: jax.Array
    """(R, C) class of each reference, one-hot."""
    log_prior: jax.Array
    """(C,) log pi_c."""
    tau: jax.Array
    """() temperature."""
    eps: jax.Array
    """() uniform floor."""
    mean: jax.Array
    """(d,) feature mean used for standardisation."""
    scale: jax.Array
    """(d,) feature scale used for standardisation."""
    k: int = field(metadata=dict(static=True), default=1)
    """Neighbours per class averaged into s_c."""


def _class_scores(D, onehot, k: int, xp=jnp):
    """(m, C) mean of the k smallest distances per class; inf where a class has none."""
    big = xp.where(onehot[None] > 0, D[:, :, None], xp.inf)  # (m, R, C)
    srt = xp.sort(big, axis=1)[:, :k]  # (m, k, C)
    finite = xp.isfinite(srt)
    n = finite.sum(1)
    total = xp.where(finite, srt, 0.0).sum(1)
    return xp.where(n > 0, total / xp.maximum(n, 1), xp.inf)


def _proba(S, log_prior, tau, eps, xp=jnp):
    """(m, C) eq. of the module docstring from class scores S (m, C)."""
    logits = xp.where(xp.isfinite(S), log_prior[None] - S / tau, -xp.inf)
    top = xp.max(logits, axis=1, keepdims=True)
    top = xp.where(xp.isfinite(top), top, 0.0)
    e = xp.exp(logits - top)
    tot = e.sum(1, keepdims=True)
    C = S.shape[1]
    p = xp.where(tot > 0, e / xp.where(tot > 0, tot, 1.0), 1.0 / C)
    return (1 - eps) * p + eps / C


def knn_predict_proba(params: DTWKNNParams, X):
    """(m, C) class probabilities of windows X (m, T, d) (raw, unscaled). Jittable."""
    Z = (jnp.asarray(X, jnp.float32) - params.mean) / params.scale
    D = kernels.dtw_matrix(Z, params.refs)
    S = _class_scores(D, params.onehot, params.k)
    return _proba(S, params.log_prior, params.tau, params.eps)


class DTWKNN:
    """Calibrated k-NN DTW classifier (module docstring), sklearn-like.

    Args:
      standardize: as ``IVM(standardize=)``: "global", "channel", "none" or (d,) group ids.
      k_grid: neighbours per class tried.
      eps_grid: uniform floors tried.
      tau_grid: temperatures tried, as multiples of the median gap between the two best
        class scores of the training windows.

    Attributes (after fit): ``classes_``, ``params_``, ``k_``, ``tau_``, ``eps_``,
    ``cv_nll_`` (mean held-out negative log-likelihood per window), ``cv_accuracy_``,
    ``fit_seconds_``.

    Example:
      >>> import numpy as np
      >>> from iamp_jax.predict import DTWKNN
      >>> rng = np.random.default_rng(0)
      >>> X = rng.normal(size=(20, 8, 2)) + np.repeat([0.0, 3.0], 10)[:, None, None]
      >>> clf = DTWKNN().fit(X, [0] * 10 + [1] * 10)
      >>> clf.predict(X[[0, 15]]).tolist()
      [0, 1]
    """

    def __init__(self, standardize="global", k_grid=K_GRID, eps_grid=EPS_GRID,
                 tau_grid=TAU_GRID):  # fmt: skip
        self.standardize = standardize
        self.k_grid = tuple(int(k) for k in k_grid)
        self.eps_grid = tuple(float(e) for e in eps_grid)
        self.tau_grid = tuple(float(t) for t in tau_grid)
        if not self.k_grid or min(self.k_grid) < 1:
            raise ValueError(f"k_grid must hold ints >= 1, got {k_grid!r}.")
        if not self.eps_grid or not all(0.0 <= e < 1.0 for e in self.eps_grid):
            raise ValueError(f"eps_grid must lie in [0, 1), got {eps_grid!r}.")
        if not self.tau_grid or min(self.tau_grid) <= 0:
            raise ValueError(f"tau_grid must be positive, got {tau_grid!r}.")

    def fit(self, X, y, groups=None, class_prior=None):
        """Fit on windows X (n, T, d) and labels y (n,).

        Args:
          groups: optional (n,) group ids (subjects): a window is scored, for the choice of
            k, tau and eps, against the references of the other groups only; without
            (or with one group), against every other window.
          class_prior: optional (C,) class frequencies of the population the model will
            see, in the order of ``np.unique(y)`` (default: the frequencies in y). k, tau
            and eps are chosen under the frequencies in y (the windows scored are those),
            and the prior is then replaced by this one.
        """
        import time

        t0 = time.perf_counter()
        X = np.asarray(X, np.float64)
        if X.ndim != 3:
            raise ValueError(f"X must have shape (n, T, d), got {X.shape}.")
        if not np.all(np.isfinite(X)):
            raise ValueError("X holds NaN or inf; fill untracked frames first.")
        y = np.asarray(y)
        n = len(X)
        if y.shape != (n,):
            raise ValueError(f"y must have shape ({n},), got {y.shape}.")
        self.classes_, yi = np.unique(y, return_inverse=True)
        C = len(self.classes_)
        if C < 2:
            raise ValueError("DTWKNN needs at least two classes in y.")
        freq = np.bincount(yi, minlength=C).astype(float)
        prior = freq if class_prior is None else np.asarray(class_prior, float)
        if prior.shape != (C,) or np.any(prior < 0) or prior.sum() <= 0:
            raise ValueError(f"class_prior must be ({C},) non-negative, got {prior!r}.")
        # chosen with the training frequencies (the rows scored are training rows), then
        # deployed with the population's prior (the prior-shift correction of the IVM)
        train_log_prior = np.log(freq / n)
        log_prior = np.log(np.maximum(prior / prior.sum(), 1e-12))
        mean, scale = scaling(X, None, self.standardize)
        Z = ((X - mean) / scale).astype(np.float32)
        D = np.asarray(kernels.dtw_matrix(Z), np.float64)
        if groups is not None and len(np.unique(groups)) >= 2:
            g = np.asarray(groups)
            if g.shape != (n,):
                raise ValueError(f"groups must have shape ({n},), got {g.shape}.")
            same = g[:, None] == g[None]
        else:
            same = np.eye(n, dtype=bool)
        onehot = np.eye(C)[yi]
        best = None
        masked = np.where(same, np.inf, D)  # a window never scores against its own group
        for k in self.k_grid:
            S = _class_scores(masked, onehot, k, np)
            srt = np.sort(S, 1)
            d = srt[:, 1] - srt[:, 0]
            d = d[np.isfinite(d)]
            gap = float(np.median(d)) if len(d) else 1.0
            gap = gap if gap > 0 else 1.0
            for t in self.tau_grid:
                for e in self.eps_grid:
                    P = _proba(S, train_log_prior, t * gap, e, np)
                    nll = -np.mean(np.log(np.maximum(P[np.arange(n), yi], 1e-300)))
                    if best is None or nll < best[0]:
                        acc = float(np.mean(np.argmax(P, 1) == yi))
                        best = (nll, k, t * gap, e, acc)
        self.cv_nll_, self.k_, self.tau_, self.eps_, self.cv_accuracy_ = best
        self.params_ = DTWKNNParams(
            refs=jnp.asarray(Z),
            onehot=jnp.asarray(onehot, jnp.float32),
            log_prior=jnp.asarray(log_prior, jnp.float32),
            tau=jnp.asarray(self.tau_, jnp.float32),
            eps=jnp.asarray(self.eps_, jnp.float32),
            mean=jnp.asarray(mean, jnp.float32),
            scale=jnp.asarray(scale, jnp.float32),
            k=int(self.k_),
        )
        self.fit_seconds_ = time.perf_counter() - t0
        return self

    def predict_proba(self, X):
        """(m, C) class probabilities of windows X (m, T, d)."""
        if not hasattr(self, "params_"):
            raise ValueError("this DTWKNN is not fitted yet; call fit(X, y) first.")
        X = np.asarray(X, np.float32)
        if X.ndim != 3 or X.shape[1:] != self.params_.refs.shape[1:]:
            raise ValueError(
                f"X must have shape (m, {', '.join(map(str, self.params_.refs.shape[1:]))}), "
                f"got {X.shape}."
            )
        return np.asarray(knn_predict_proba(self.params_, X))

    def predict(self, X):
        """(m,) most probable labels."""
        return self.classes_[np.argmax(self.predict_proba(X), 1)]
