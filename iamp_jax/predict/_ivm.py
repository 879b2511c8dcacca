"""Import vector machine (Zhu & Hastie 2005), paper eq. 3; DESIGN.md 5.3-5.4.

Kernel logistic regression on a greedily grown import set S. With class 0 as reference
(``f_0 = 0``; otherwise the model is not identifiable):

    f_c(x) = sum_{s in S} a_{s,c} K(x, x_s),     p(c | x) = softmax_c(f(x))     (eq. 3)

    H(a) = -(1/N) sum_i log p(y_i | x_i) + (lam / 2) sum_c a_c^T K_SS a_c.

Each greedy round scores every candidate l outside S. Its score is H after one
Newton/IRLS step on S + {l}, started from the current fit (block-diagonal across
classes). The round then adds the best candidate and refits the coefficients with a few
Newton steps. The candidates share one Cholesky factor of the current system: adding l
borders it by one row, so its step is a Schur-complement update. The scoring is one
vmapped function over all candidates. Growth stops when the relative decrease of H falls
below ``tol`` (1e-3) or the import set reaches ``max_import``.

The default kernel is the normalised global alignment kernel (PSD). The plain DTW kernel
``exp(-(DTW / s)^2)`` is available but is not PSD in general: its training Gram gets the
negative eigenvalues clipped, with a warning.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .. import kernels

__all__ = ["IVM", "IVMParams", "ivm_predict_proba"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class IVMParams:
    """A fitted IVM as a pytree (everything ``ivm_predict_proba`` needs)."""

    import_X: jax.Array
    """(M, T, d) standardised import windows."""
    alpha: jax.Array
    """(M, C - 1) coefficients of the non-reference classes."""
    sigma: jax.Array
    """() kernel bandwidth (GAK sigma, or the DTW kernel scale)."""
    mean: jax.Array
    """(d,) feature mean used for standardisation."""
    scale: jax.Array
    """(d,) feature scale used for standardisation."""
    kernel: str = field(metadata=dict(static=True), default="gak")
    """"gak" or "dtw" (static)."""


@partial(jax.jit, static_argnames="kernel")
def _gram(X, Y, sigma, kernel: str):
    if kernel == "gak":
        return kernels.gak_matrix(X, Y, sigma)
    D = kernels.dtw_matrix(X, Y)
    return jnp.exp(-((D / sigma) ** 2))


def ivm_predict_proba(params: IVMParams, X):
    """p(c | x) for windows X (n, T, d) -> (n, C). Pure and jittable (eq. 3)."""
    Z = (jnp.asarray(X) - params.mean) / params.scale
    K = _gram(Z, params.import_X, params.sigma, params.kernel)  # (n, M)
    f = K @ params.alpha
    f = jnp.concatenate([jnp.zeros((f.shape[0], 1), f.dtype), f], axis=1)
    return jax.nn.softmax(f, axis=1)


def _objective(F, Y, lam, quad):
    """H for latent values F (N, C-1), one-hot Y (N, C), penalty quad = sum_c a^T K a."""
    logits = jnp.concatenate([jnp.zeros((F.shape[0], 1), F.dtype), F], axis=1)
    nll = -jnp.mean(jnp.sum(Y * jax.nn.log_softmax(logits, axis=1), axis=1))
    return nll + 0.5 * lam * quad


def _irls_terms(F, Y):
    """Per-class IRLS weights W (N, C-1) and residuals R = y - p (N, C-1)."""
    logits = jnp.concatenate([jnp.zeros((F.shape[0], 1), F.dtype), F], axis=1)
    P = jax.nn.softmax(logits, axis=1)[:, 1:]
    W = jnp.maximum(P * (1 - P), 1e-6)
    return W, Y[:, 1:] - P


def _systems(K, idx, mask, alpha, Y, lam):
    """The per-class Newton systems on the active import set.

    K (N, N) training Gram; idx (Mmax,) import indices (padded); mask (Mmax,) active;
    alpha (Mmax, C-1). Inactive slots decouple (identity rows) and stay 0. Newton on H is
    ``(KNS^T W KNS / N + lam KSS) a_new = KNS^T z / N`` with ``z = W f + (y - p)``.

    Returns:
      KNS (N, M), KSS (M, M), W (N, C-1), A (C-1, M, M), b (C-1, M), z (N, C-1).
    """
    N, M = K.shape[0], idx.shape[0]
    KNS = K[:, idx] * mask[None, :]
    KSS = K[idx][:, idx] * (mask[:, None] * mask[None, :])
    W, R = _irls_terms(KNS @ alpha, Y)
    z = W * (KNS @ alpha) + R

    def per_class(w, zc):
        A = (KNS * w[:, None]).T @ KNS / N + lam * KSS + jnp.diag(1.0 - mask)
        A = A + 1e-8 * jnp.trace(A) / M * jnp.eye(M)
        return A, KNS.T @ zc / N

    A, b = jax.vmap(per_class, in_axes=(1, 1))(W, z)
    return KNS, KSS, W, A, b, z


@jax.jit
def _newton(K, idx, mask, alpha, Y, lam):
    """One block-diagonal Newton step of the coefficients; returns (alpha, H)."""
    KNS, KSS, _, A, b, _ = _systems(K, idx, mask, alpha, Y, lam)
    new = jax.vmap(lambda a, r: jax.scipy.linalg.solve(a, r, assume_a="pos"))(A, b).T
    quad = jnp.sum(new * (KSS @ new))
    return new, _objective(KNS @ new, Y, lam, quad)


@jax.jit
def _score_candidates(K, idx, mask, alpha, Y, lam, cand_ok):
    """H after one Newton step on S + {l}, for every training point l (inf if not allowed)."""
    N = K.shape[0]
    KNS, KSS, W, A, bs, z = _systems(K, idx, mask, alpha, Y, lam)
    Ls = jnp.linalg.cholesky(A)
    zs = z.T

    def one(l):
        kNl = K[:, l]
        kSl = K[idx, l] * mask

        def per_class(L, b, z, w):
            u = (KNS * w[:, None]).T @ kNl / N + lam * kSl  # (M,)
            d = jnp.sum(w * kNl * kNl) / N + lam * K[l, l]
            e = kNl @ z / N
            solve = lambda v: jax.scipy.linalg.cho_solve((L, True), v)  # noqa: E731
            Minv_b, Minv_u = solve(b), solve(u)
            s = jnp.maximum(d - u @ Minv_u, 1e-12)
            beta = (e - u @ Minv_b) / s
            a_new = Minv_b - Minv_u * beta
            f_new = KNS @ a_new + kNl * beta
            quad = a_new @ (KSS @ a_new) + 2 * beta * (kSl @ a_new) + beta * beta * K[l, l]
            return f_new, quad

        f_new, quad = jax.vmap(per_class, in_axes=(0, 0, 0, 1), out_axes=(1, 0))(Ls, bs, zs, W)
        return _objective(f_new, Y, lam, jnp.sum(quad))

    H = jax.vmap(one)(jnp.arange(N))
    return jnp.where(cand_ok, H, jnp.inf)


class IVM:
    """Multi-class import vector machine with a sklearn-like interface.

    Args:
      kernel: "gak" (default, PSD) or "dtw" (``exp(-(DTW/s)^2)``, PSD-repaired).
      sigma: kernel bandwidth; ``None`` picks it by cross-validation around
        ``kernels.gak_sigma`` (GAK) or the median DTW distance (DTW).
      lam: regularisation; ``None`` picks it by cross-validation.
      max_import: largest import set (default min(N, 100)).
      tol: relative decrease of H that stops the growth (Zhu & Hastie: 1e-3).
      refit_steps: Newton steps after each addition.
      standardize: z-score each input dimension with the training statistics.
      cv_folds: folds for the hyperparameter search.
      progress: show a progress bar while fitting.

    Attributes (after fit): ``classes_``, ``import_indices_`` (into the training set),
    ``params_`` (IVMParams), ``objective_`` (H per round), ``sigma_``, ``lam_``.
    """

    def __init__(
        self,
        kernel="gak",
        sigma=None,
        lam=None,
        max_import=100,
        tol=1e-3,
        refit_steps=3,
        standardize=True,
        cv_folds=5,
        progress=False,
        seed=0,
    ):
        if kernel not in ("gak", "dtw"):
            raise ValueError(f"kernel must be 'gak' or 'dtw', got {kernel!r}.")
        self.kernel, self.sigma, self.lam = kernel, sigma, lam
        self.max_import, self.tol, self.refit_steps = max_import, tol, refit_steps
        self.standardize, self.cv_folds, self.progress, self.seed = (
            standardize,
            cv_folds,
            progress,
            seed,
        )

    # ---- input handling ---------------------------------------------------------

    @staticmethod
    def _check_X(X, name="X"):
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 2:
            X = X[:, :, None]
        if X.ndim != 3:
            raise ValueError(
                f"{name} must have shape (n, T, d) (or (n, T) univariate), got {X.shape}."
            )
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name} contains NaN or inf; fill missing frames first.")
        return X

    def _standardize_stats(self, X):
        if not self.standardize:
            return np.zeros(X.shape[-1]), np.ones(X.shape[-1])
        mean = X.reshape(-1, X.shape[-1]).mean(0)
        scale = X.reshape(-1, X.shape[-1]).std(0)
        return mean, np.where(scale > 1e-12, scale, 1.0)

    # ---- fitting ------------------------------------------------------------------

    def fit(self, X, y):
        """Fit on windows X (n, T, d) with labels y (n,)."""
        X = self._check_X(X)
        y = np.asarray(y)
        if y.shape != (X.shape[0],):
            raise ValueError(f"y must have shape ({X.shape[0]},), got {y.shape}.")
        self.classes_, yi = np.unique(y, return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError("IVM needs at least two classes in y.")
        mean, scale = self._standardize_stats(X)
        Z = (X - mean) / scale
        with jax.enable_x64(True):
            sigma, lam = self._select(Z, yi)
            K = np.asarray(self._train_gram(Z, sigma))
            idx, alpha, hist = self._grow(K, yi, lam)
        self.sigma_, self.lam_ = sigma, lam
        self.import_indices_ = idx
        self.objective_ = np.asarray(hist)
        self.params_ = IVMParams(
            import_X=jnp.asarray(Z[idx], jnp.float32),
            alpha=jnp.asarray(alpha, jnp.float32),
            sigma=jnp.asarray(sigma, jnp.float32),
            mean=jnp.asarray(mean, jnp.float32),
            scale=jnp.asarray(scale, jnp.float32),
            kernel=self.kernel,
        )
        return self

    def _train_gram(self, Z, sigma):
        K = np.asarray(_gram(jnp.asarray(Z), jnp.asarray(Z), sigma, self.kernel), np.float64)
        K = 0.5 * (K + K.T)
        if self.kernel == "dtw":
            w, V = np.linalg.eigh(K)
            if w.min() < -1e-8 * abs(w).max():
                warnings.warn(
                    f"the DTW kernel Gram has {int((w < 0).sum())} negative eigenvalues "
                    f"(min {w.min():.3g}); clipping them to 0 (PSD repair). Prefer "
                    "kernel='gak', which is positive definite.",
                    stacklevel=3,
                )
                K = (V * np.maximum(w, 0.0)) @ V.T
        return K

    def _grow(self, K, yi, lam, max_import=None):
        N = K.shape[0]
        C = int(yi.max()) + 1
        Y = np.eye(C)[yi]
        M = min(max_import or self.max_import or N, N)
        idx = np.zeros(M, np.int32)
        mask = np.zeros(M)
        alpha = np.zeros((M, C - 1))
        chosen = np.zeros(N, bool)
        Kj, Yj = jnp.asarray(K), jnp.asarray(Y)
        hist = [float(np.log(C))]
        bar = tqdm(total=M, desc="IVM import set", disable=not self.progress, leave=False)
        for k in range(M):
            H = np.asarray(
                _score_candidates(
                    Kj,
                    jnp.asarray(idx),
                    jnp.asarray(mask),
                    jnp.asarray(alpha),
                    Yj,
                    lam,
                    jnp.asarray(~chosen),
                )
            )
            best = int(np.argmin(H))
            idx[k], mask[k], chosen[best] = best, 1.0, True
            h = None
            for _ in range(self.refit_steps):
                a, h = _newton(Kj, jnp.asarray(idx), jnp.asarray(mask), jnp.asarray(alpha), Yj, lam)
                alpha = np.asarray(a)
            hist.append(float(h))
            bar.update()
            if k >= 1 and abs(hist[-2] - hist[-1]) < self.tol * abs(hist[-1]):
                break
        bar.close()
        n = int(mask.sum())
        return idx[:n].copy(), alpha[:n].copy(), hist

    def _select(self, Z, yi):
        """Bandwidth and regulariser: given values, or a k-fold CV grid search."""
        if self.kernel == "gak":
            base = kernels.gak_sigma(Z, seed=self.seed)
        else:
            D = np.asarray(kernels.dtw_matrix(Z, Z))
            base = float(np.median(D[np.triu_indices(len(Z), 1)]))
        sigmas = [self.sigma] if self.sigma is not None else [base * f for f in (0.5, 1.0, 2.0)]
        lams = [self.lam] if self.lam is not None else [1e-5, 1e-4, 1e-3]
        if len(sigmas) == 1 and len(lams) == 1:
            return float(sigmas[0]), float(lams[0])
        rng = np.random.default_rng(self.seed)
        folds = np.array_split(rng.permutation(len(Z)), self.cv_folds)
        best, best_score = None, np.inf
        for s in sigmas:
            K = self._train_gram(Z, s)
            for lam in lams:
                loss = 0.0
                for f in folds:
                    tr = np.setdiff1d(np.arange(len(Z)), f)
                    if len(np.unique(yi[tr])) < len(np.unique(yi)):
                        continue
                    idx, alpha, _ = self._grow(
                        K[np.ix_(tr, tr)], yi[tr], lam, max_import=min(self.max_import, len(tr))
                    )
                    Fv = K[np.ix_(f, tr[idx])] @ alpha
                    logits = np.concatenate([np.zeros((len(f), 1)), Fv], 1)
                    logits -= logits.max(1, keepdims=True)
                    logp = logits - np.log(np.exp(logits).sum(1, keepdims=True))
                    loss -= logp[np.arange(len(f)), yi[f]].sum()
                if loss < best_score:
                    best, best_score = (float(s), float(lam)), loss
        return best

    # ---- prediction -----------------------------------------------------------------

    def _check_fitted(self):
        if not hasattr(self, "params_"):
            raise ValueError("this IVM is not fitted yet; call fit(X, y) first.")

    def predict_proba(self, X):
        """(n, C) class probabilities, columns in the order of ``classes_``."""
        self._check_fitted()
        X = self._check_X(X)
        if X.shape[-1] != self.params_.import_X.shape[-1]:
            raise ValueError(
                f"X has {X.shape[-1]} dimensions, the IVM was fitted on "
                f"{self.params_.import_X.shape[-1]}."
            )
        return np.asarray(jax.jit(ivm_predict_proba)(self.params_, X.astype(np.float32)))

    def predict(self, X):
        """(n,) most probable class labels."""
        self._check_fitted()
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]
