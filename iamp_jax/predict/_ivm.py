"""Import vector machine (Zhu & Hastie 2005), paper eq. 3; docs/design.md §5.3-5.4.

Kernel logistic regression on a greedily grown import set S. With class 0 as reference
(``f_0 = 0``; otherwise the model is not identifiable):

    f_c(x) = sum_{s in S} a_{s,c} K(x, x_s),     p(c | x) = softmax_c(f(x))     (eq. 3)

    H(a) = -(1/N) sum_i log p(y_i | x_i) + (lam / 2) sum_c a_c^T K_SS a_c.

Each greedy round scores every candidate l outside S. Its score is H after one
Newton/IRLS step on S + {l}, started from the current fit (block-diagonal across
classes). The round then adds the best candidate and refits the coefficients with a few
Newton steps. The candidates share one Cholesky factor of the current system: adding l
borders it by one row, so its step is a Schur-complement update, and all candidates are
scored at once with batched matrix products (a few (C, N, N) arrays per round). Growth
stops when the relative decrease of H falls below ``tol`` (1e-3) or the import set
reaches ``max_import``. Rows enter the objective through weights; a cross-validation
fold fits on its training rows alone (the held-out rows would weigh 0 and cost compute),
padded with zero-weight rows to a width shared by every fold, so they share one
compiled program (the same fit as weighting the held-out rows 0 on the whole Gram; on
512 one-point reaches the search ran 1.4-1.5x faster than on the whole Gram).

Hyperparameters (``sigma``, ``lam`` left None) are chosen by validation: on a given
validation set, else by k-fold cross-validation, by group when ``groups`` (e.g. subject
ids) are given, so the choice is made across people. Per bandwidth, one Gram serves all
folds; per fold, the import set is grown once at the middle regulariser and the path of
regularisers is refitted on it with warm-started Newton steps; the held-out negative
log-likelihood (or, with ``select_by="errors"``, the error count) picks the pair. Inputs
may be ragged (``lengths``, or a list of series; ``_series``), and are scaled by
``standardize`` ("global" by default: one scale for all channels).

The kernel is a convex sum of a series kernel and a current-pose term,

    K(x, y) = (1 - w) K_series(x, y) + w exp(-||n(x) - n(y)||^2 / (2 s_n^2)),

where n(x) is the mean of the last ``now_frames`` frames (``now_vectors``). Alignment
kernels weigh every frame alike, but early in an action the latest frames carry most of
the evidence (measured on reaches from their first third, by subject: the last frame
alone beat whole-series GAK and 1-NN DTW). Both terms are PSD, so the sum is; w = 0 is
the paper's kernel, and w is chosen by validation with the others (``now_grid``), the
bandwidth s_n scaled with sigma from its own median-distance heuristic.

The default series kernel is the normalised global alignment kernel (PSD). The plain DTW kernel
``exp(-(DTW / s)^2)`` is available but is not PSD in general: its training Gram gets the
negative eigenvalues clipped, with a warning.
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from .. import kernels
from ._series import as_padded, scaling

__all__ = ["IVM", "IVMParams", "ivm_predict_proba", "ivm_import_norms", "now_vectors"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class IVMParams:
    """A fitted IVM as a pytree (everything ``ivm_predict_proba`` needs)."""

    import_X: jax.Array
    """(M, T, d) standardised import windows (padded when ragged)."""
    alpha: jax.Array
    """(M, C - 1) coefficients of the non-reference classes."""
    sigma: jax.Array
    """() kernel bandwidth (GAK sigma, or the DTW kernel scale)."""
    mean: jax.Array
    """(d,) feature mean used for standardisation."""
    scale: jax.Array
    """(d,) feature scale used for standardisation."""
    import_lengths: jax.Array | None = None
    """(M,) int lengths of the import windows (None: all T)."""
    logit_shift: jax.Array | None = None
    """(C,) log class-prior ratio added to the logits (``class_prior`` of fit; None: 0)."""
    kernel: str = field(metadata=dict(static=True), default="gak")
    """"gak" or "dtw" (static)."""
    import_now: jax.Array | None = None
    """(M, d) current-pose vectors of the import windows (``now_vectors``; None: no term)."""
    now_weight: jax.Array | None = None
    """() weight w of the current-pose term in the kernel (0: the series kernel alone)."""
    now_sigma: jax.Array | None = None
    """() bandwidth of the current-pose SE term."""
    now_frames: int = field(metadata=dict(static=True), default=1)
    """Frames averaged into the current-pose vector (static)."""
    now_mask: jax.Array | None = None
    """(d,) 1 for the channels of the current-pose vector, 0 for those left out."""


@partial(jax.jit, static_argnames="kernel")
def _gram(X, Y, sigma, kernel: str, x_lengths=None, y_lengths=None, y_log_self=None):
    """(A, B) Gram of the series kernel; Y=None: the symmetric self Gram of X."""
    if kernel == "gak":
        return kernels.gak_matrix(
            X, Y, sigma, x_lengths=x_lengths, y_lengths=y_lengths, y_log_self=y_log_self
        )
    D = kernels.dtw_matrix(X, Y, x_lengths=x_lengths, y_lengths=y_lengths)
    return jnp.exp(-((D / sigma) ** 2))


def now_vectors(Z, lengths, n_frames: int):
    """(n, d) current pose of each series: the mean of its last ``n_frames`` valid frames.

    Args:
      Z: (n, T, d) (standardised) series.
      lengths: (n,) int lengths, or None (all T).
      n_frames: frames averaged (clipped to each series' length).
    """
    n, T = Z.shape[:2]
    L = jnp.full((n,), T, jnp.int32) if lengths is None else jnp.asarray(lengths, jnp.int32)
    k = jnp.arange(n_frames)
    idx = jnp.clip(L[:, None] - 1 - k[None, :], 0, T - 1)  # (n, n_frames)
    use = (k[None, :] < L[:, None]).astype(Z.dtype)
    frames = jnp.take_along_axis(Z, idx[..., None], axis=1)  # (n, n_frames, d)
    return jnp.sum(frames * use[..., None], 1) / jnp.sum(use, 1, keepdims=True)


def _now_gram(A, B, sigma):
    """SE kernel exp(-||a - b||^2 / (2 sigma^2)) between (n, d) and (m, d) vectors."""
    d2 = jnp.sum(A**2, 1)[:, None] + jnp.sum(B**2, 1)[None, :] - 2.0 * A @ B.T
    return jnp.exp(-jnp.maximum(d2, 0.0) / (2.0 * sigma**2))


def ivm_import_norms(params: IVMParams):
    """(M,) GAK normalisers ``log K(z, z)`` of the import windows (None for DTW).

    They depend on the model only: an online caller computes them once and passes them
    to every ``ivm_predict_proba`` call, which then aligns each window with the imports
    only (about half the alignment work of a call).
    """
    if params.kernel != "gak":
        return None
    return kernels.log_gak_self(params.import_X, params.sigma, lengths=params.import_lengths)


def ivm_predict_proba(params: IVMParams, X, lengths=None, import_norms=None):
    """p(c | x) for windows X (n, T, d) -> (n, C). Pure and jittable (eq. 3).

    Args:
      params: a fitted IVMParams.
      X: (n, T, d) windows (raw, unscaled).
      lengths: optional (n,) int lengths of ragged windows padded to T.
      import_norms: optional (M,) ``ivm_import_norms(params)``, precomputed (GAK).
    """
    Z = (jnp.asarray(X) - params.mean) / params.scale
    lx, li = lengths, params.import_lengths
    if (lx is None) != (li is None):  # the kernels take both or neither
        lx = jnp.full(Z.shape[0], Z.shape[1], jnp.int32) if lx is None else lx
        li = (
            jnp.full(params.import_X.shape[0], params.import_X.shape[1], jnp.int32)
            if li is None
            else li
        )

    def series():
        return _gram(Z, params.import_X, params.sigma, params.kernel, lx, li, import_norms)

    if params.now_weight is None:
        K = series()
    else:  # the current-pose term (IVM docstring)
        V = now_vectors(Z, lengths, params.now_frames)
        V = V if params.now_mask is None else V * params.now_mask
        Kn = _now_gram(V, params.import_now, params.now_sigma).astype(Z.dtype)
        w = params.now_weight
        # w = 1 skips the alignment kernel (a select, computing both, under a batched vmap)
        K = jax.lax.cond(w >= 1.0, lambda: Kn, lambda: (1.0 - w) * series() + w * Kn)
    f = K @ params.alpha
    f = jnp.concatenate([jnp.zeros((f.shape[0], 1), f.dtype), f], axis=1)
    if params.logit_shift is not None:
        f = f + params.logit_shift
    return jax.nn.softmax(f, axis=1)


def _log_softmax0(F):
    """log p (N, C) from latent values of the non-reference classes F (..., N, C-1)."""
    z = jnp.zeros(F.shape[:-1] + (1,), F.dtype)
    return jax.nn.log_softmax(jnp.concatenate([z, F], axis=-1), axis=-1)


def _objective(F, Y, r, lam, quad):
    """H for latent values F (N, C-1), one-hot Y (N, C), row weights r (N,), quad = sum a^T K a."""
    ll = jnp.sum(Y * _log_softmax0(F), axis=-1)
    return -jnp.sum(r * ll, axis=-1) / jnp.sum(r) + 0.5 * lam * quad


def _systems(K, idx, mask, alpha, Y, r, lam):
    """The per-class Newton systems on the active import set.

    K (N, N) training Gram; idx (Mmax,) import indices (padded); mask (Mmax,) active;
    alpha (Mmax, C-1); r (N,) row weights (0 outside the training rows). Inactive slots
    decouple (identity rows) and stay 0. Newton on H is
    ``(KNS^T W KNS / n + lam KSS) a_new = KNS^T z / n`` with ``W = r p (1 - p)``,
    ``z = W f + r (y - p)`` and ``n = sum r``.

    Returns:
      KNS (N, M), KSS (M, M), W (N, C-1), A (C-1, M, M), b (C-1, M), z (N, C-1), n.
    """
    M = idx.shape[0]
    n = jnp.sum(r)
    KNS = K[:, idx] * mask[None, :]
    KSS = K[idx][:, idx] * (mask[:, None] * mask[None, :])
    F = KNS @ alpha
    P = jnp.exp(_log_softmax0(F))[:, 1:]
    W = r[:, None] * jnp.maximum(P * (1 - P), 1e-6)
    z = W * F + r[:, None] * (Y[:, 1:] - P)
    A = jnp.einsum("nm,nc,nk->cmk", KNS, W, KNS) / n + lam * KSS + jnp.diag(1.0 - mask)
    A = A + (1e-8 * jnp.trace(A, axis1=1, axis2=2) / M)[:, None, None] * jnp.eye(M)
    b = (KNS.T @ z).T / n
    return KNS, KSS, W, A, b, z, n


@jax.jit
def _newton(K, idx, mask, alpha, Y, r, lam, steps=1):
    """``steps`` (traced) block-diagonal Newton steps of the coefficients; returns
    (alpha, H)."""

    def step(_, carry):
        KNS, KSS, _, A, b, _, _ = _systems(K, idx, mask, carry[0], Y, r, lam)
        new = jax.vmap(lambda a, v: jax.scipy.linalg.solve(a, v, assume_a="pos"))(A, b).T
        quad = jnp.sum(new * (KSS @ new))
        return new, _objective(KNS @ new, Y, r, lam, quad)

    return jax.lax.fori_loop(0, steps, step, (alpha, jnp.zeros((), alpha.dtype)))


@jax.jit
def _system_matrices(K, idx, mask, alpha, Y, r, lam):
    """(C-1, M, M) Newton matrices of the current fit (inverted on the host: XLA:CPU's
    batched triangular solves are slow, numpy's are not)."""
    return _systems(K, idx, mask, alpha, Y, r, lam)[3]


@jax.jit
def _score_candidates(K, idx, mask, alpha, Y, r, lam, cand_ok, A_inv):
    """H after one Newton step on S + {l}, for every training point l (inf if not allowed).

    All candidates at once: per class, the bordered system's Schur complement for every
    column l of K, with batched products (C-1, N, M) and (C-1, N, N). ``A_inv`` is the
    inverse of ``_system_matrices`` at the same arguments.

    Layout: class-major, candidates before slots, and every sum over the classes unrolled
    over (N, N) planes. XLA:CPU reduces over a minor axis fast but over a leading or
    middle one slowly (a sum over the leading axis of (7, 400, 400) took 15 ms, against
    3.6 ms over the minor one), so each reduction here runs over the minor axis or is a
    product: 16 against 38-48 ms for 400 rows and 8 classes, the same scores to 2e-6.
    """
    KNS, KSS, W, A, b, z, n = _systems(K, idx, mask, alpha, Y, r, lam)
    kS = K[idx] * mask[:, None]  # (M, N): K(x_s, x_l)
    U = jnp.einsum("nm,nc,nl->clm", KNS, W, K) / n + lam * kS.T[None]  # (C-1, N, M)
    d = W.T @ (K * K) / n + lam * jnp.diagonal(K)[None]  # (C-1, N)
    e = z.T @ K / n  # (C-1, N)
    Mb = jnp.einsum("cmk,ck->cm", A_inv, b)  # (C-1, M)
    MU = U @ A_inv  # (C-1, N, M); A_inv is symmetric
    s = jnp.maximum(d - jnp.sum(U * MU, axis=-1), 1e-12)
    beta = (e - jnp.sum(U * Mb[:, None], axis=-1)) / s  # (C-1, N)
    a_new = Mb[:, None] - MU * beta[..., None]  # (C-1, N, M): the new coefficients on S
    per_class = (
        jnp.sum(a_new * (a_new @ KSS), axis=-1)
        + 2 * beta * jnp.sum(kS.T[None] * a_new, axis=-1)
        + beta * beta * jnp.diagonal(K)[None]
    )  # (C-1, N)
    C1 = per_class.shape[0]
    quad = sum(per_class[c] for c in range(C1))  # (N,)
    F = jnp.einsum("nm,clm->cnl", KNS, a_new) + K[None] * beta[:, None, :]  # (C-1, n, l)
    planes = [F[c] for c in range(C1)]
    m = jnp.maximum(functools.reduce(jnp.maximum, planes), 0.0)  # the reference class's 0
    lse = m + jnp.log(jnp.exp(-m) + sum(jnp.exp(f - m) for f in planes))  # (n, l)
    fy = sum(Y[:, c + 1][:, None] * f for c, f in enumerate(planes))  # 0 for the reference
    nll = -(r @ (fy - lse)) / n  # (l,)
    H = nll + 0.5 * lam * quad
    return jnp.where(cand_ok, H, jnp.inf)


def _heldout_score(K, rows, idx, alpha, yi):
    """(errors, summed negative log-likelihood) of rows under the fit (host-side)."""
    F = K[np.ix_(rows, idx)] @ alpha
    logits = np.concatenate([np.zeros((len(rows), 1)), F], 1)
    logits -= logits.max(1, keepdims=True)
    logp = logits - np.log(np.exp(logits).sum(1, keepdims=True))
    errors = int(np.sum(np.argmax(logp, 1) != yi[rows]))
    return errors, -float(logp[np.arange(len(rows)), yi[rows]].sum())


class IVM:
    """Multi-class import vector machine with a sklearn-like interface.

    Args:
      kernel: "gak" (default, PSD) or "dtw" (``exp(-(DTW/s)^2)``, PSD-repaired).
      sigma: kernel bandwidth; ``None`` picks it by validation among
        ``sigma_grid`` times ``kernels.gak_sigma`` (GAK) or the median DTW distance (DTW).
      lam: regularisation; ``None`` picks it by validation among ``lam_grid``.
      max_import: largest import set (default min(N, 100)).
      tol: relative decrease of H that stops the growth (Zhu & Hastie: 1e-3).
      refit_steps: Newton steps after each addition.
      standardize: "global" (default), "channel", "none" (or False), or (d,) int group
        ids: see ``_series.scaling``. True means "channel" (the behaviour before 0.5).
      cv_folds: folds for the hyperparameter search (by group when groups are given).
      sigma_grid: bandwidth multipliers tried.
      lam_grid: regularisers tried (a warm-started path).
      select_by: "nll" (default: the held-out negative log-likelihood, a proper and
        smooth score) or "errors" (fewest held-out errors, ties broken by the NLL).
      now_weight: weight w of the current-pose term; ``None`` (default) picks it by
        validation among ``now_grid`` (0 is the series kernel alone).
      now_grid: weights tried.
      now_frames: frames averaged into the current-pose vector.
      now_channels: optional (d,) bool mask (or int indices) of the channels the
        current-pose vector uses (e.g. positions, not the noisier accelerations); None:
        all.
      progress: show a progress bar while fitting.
      seed: seed of the folds and of the bandwidth heuristic.
      cv_score: also score fixed hyperparameters (sigma, lam and now_weight all given)
        on the cross-validation folds, so that ``cv_nll_`` can be compared with another
        classifier's (``PredictorConfig(intention="auto")``).

    Attributes (after fit): ``classes_``, ``import_indices_`` (into the training set),
    ``params_`` (IVMParams), ``objective_`` (H per round), ``sigma_``, ``lam_``,
    ``selection_`` (held-out errors and NLL per (sigma, lam) tried; None when both were
    given),
    ``selection_seconds_`` and ``fit_seconds_`` (wall time of the search and of the fit),
    ``cv_nll_`` (the chosen setting's held-out negative log-likelihood per window; None
    without a search, unless ``cv_score``).

    Example:
      >>> import numpy as np
      >>> from iamp_jax.predict import IVM
      >>> rng = np.random.default_rng(0)
      >>> lengths, offsets = rng.integers(8, 14, 20), [0, 3] * 10
      >>> X = [rng.normal(size=(int(n), 2)) + c for n, c in zip(lengths, offsets)]
      >>> clf = IVM(sigma=2.0, lam=1e-3).fit(X, [0, 1] * 10)
      >>> clf.predict(X[:4]).tolist()
      [0, 1, 0, 1]
    """

    def __init__(
        self,
        kernel="gak",
        sigma=None,
        lam=None,
        max_import=100,
        tol=1e-3,
        refit_steps=3,
        standardize="global",
        cv_folds=3,
        sigma_grid=(0.5, 1.0, 2.0),
        lam_grid=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
        select_by="nll",
        now_weight=None,
        now_grid=(0.0, 0.5, 0.75, 1.0),
        now_frames=1,
        now_channels=None,
        progress=False,
        seed=0,
        cv_score=False,
    ):
        self.cv_score = bool(cv_score)
        if kernel not in ("gak", "dtw"):
            raise ValueError(f"kernel must be 'gak' or 'dtw', got {kernel!r}.")
        if standardize is True:
            standardize = "channel"
        elif standardize is False or standardize is None:
            standardize = "none"
        if select_by not in ("errors", "nll"):
            raise ValueError(f"select_by must be 'errors' or 'nll', got {select_by!r}.")
        self.select_by = select_by
        if cv_folds < 2:
            raise ValueError(f"cv_folds must be >= 2, got {cv_folds}.")
        if not isinstance(refit_steps, int) or refit_steps < 1:
            raise ValueError(f"refit_steps must be an int >= 1, got {refit_steps!r}.")
        self.kernel, self.sigma, self.lam = kernel, sigma, lam
        self.max_import, self.tol, self.refit_steps = max_import, tol, refit_steps
        self.standardize, self.cv_folds = standardize, cv_folds
        self.sigma_grid, self.lam_grid = tuple(sigma_grid), tuple(sorted(lam_grid, reverse=True))
        self.progress, self.seed = progress, seed
        grid = tuple(float(w) for w in now_grid)
        if now_weight is not None:
            grid = (float(now_weight),)
        if not grid or not all(0.0 <= w <= 1.0 for w in grid):
            raise ValueError(f"now_weight and now_grid must lie in [0, 1], got {grid}.")
        if int(now_frames) < 1:
            raise ValueError(f"now_frames must be >= 1, got {now_frames}.")
        self.now_weight, self.now_grid, self.now_frames = now_weight, grid, int(now_frames)
        self.now_channels = None if now_channels is None else np.asarray(now_channels)

    # ---- fitting ------------------------------------------------------------------

    def fit(self, X, y, lengths=None, groups=None, validation=None, class_prior=None):
        """Fit on windows and labels.

        Args:
          X: (n, T, d) windows (or (n, T) univariate), or a list of (T_i, d) series.
          y: (n,) labels.
          lengths: optional (n,) lengths of ragged windows padded to T.
          groups: optional (n,) group ids (e.g. subjects): cross-validation folds then
            hold out whole groups, so hyperparameters are chosen across people.
          validation: optional ``(X_val, y_val)`` or ``(X_val, y_val, lengths_val)``:
            choose the hyperparameters on it instead of by cross-validation (it is not
            trained on).
          class_prior: optional (C,) class frequencies of the population the model will
            see, in the order of ``np.unique(y)``. When the training windows were
            resampled (e.g. class-balanced), the logits are shifted by
            ``log(class_prior / training frequency)`` so that ``predict_proba`` is the
            posterior under that population (prior-shift correction).
        """
        X, lengths = as_padded(X, lengths)
        y = np.asarray(y)
        n = X.shape[0]
        if y.shape != (n,):
            raise ValueError(f"y must have shape ({n},), got {y.shape}.")
        self.classes_, yi = np.unique(y, return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError("IVM needs at least two classes in y.")
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (n,):
                raise ValueError(f"groups must have shape ({n},), got {groups.shape}.")
        mean, scale = scaling(X, lengths, self.standardize)
        Z = (X - mean) / scale
        self._mask = self._now_mask(X.shape[-1])
        val = None
        if validation is not None:
            Xv, yv, *lv = validation
            Xv, lv = as_padded(Xv, lv[0] if lv else None, name="X_val")
            if Xv.shape[-1] != X.shape[-1]:
                raise ValueError("validation windows have a different number of channels.")
            yv = np.asarray(yv)
            if yv.shape != (len(Xv),) or not np.isin(yv, self.classes_).all():
                raise ValueError(
                    "validation labels must be (n_val,) and among the training classes."
                )
            val = ((Xv - mean) / scale, lv, np.searchsorted(self.classes_, yv))
        t0 = time.perf_counter()
        with jax.enable_x64(True):
            sigma, lam, w, now_sigma = self._select(Z, lengths, yi, groups, val)
            self.selection_seconds_ = time.perf_counter() - t0
            K = self._full_gram(Z, lengths, sigma, w, now_sigma)
            r = np.ones(n)
            idx, alpha, mask, hist = self._grow(K, yi, r, lam, np.ones(n, bool))
            m = int(mask.sum())
            idx, alpha = idx[:m], alpha[:m]
        self.sigma_, self.lam_, self.now_weight_ = sigma, lam, w
        self.fit_seconds_ = time.perf_counter() - t0
        self.import_indices_ = idx
        self.objective_ = np.asarray(hist)
        now = self._now_vectors(Z, lengths)
        self.params_ = IVMParams(
            import_X=jnp.asarray(Z[idx], jnp.float32),
            alpha=jnp.asarray(alpha, jnp.float32),
            sigma=jnp.asarray(sigma, jnp.float32),
            mean=jnp.asarray(mean, jnp.float32),
            scale=jnp.asarray(scale, jnp.float32),
            import_lengths=None if lengths is None else jnp.asarray(lengths[idx], jnp.int32),
            logit_shift=self._shift(class_prior, yi),
            kernel=self.kernel,
            import_now=jnp.asarray(now[idx], jnp.float32),
            now_weight=jnp.asarray(w, jnp.float32),
            now_sigma=jnp.asarray(now_sigma, jnp.float32),
            now_frames=self.now_frames,
            now_mask=jnp.asarray(self._mask, jnp.float32),
        )
        return self

    def _shift(self, class_prior, yi):
        if class_prior is None:
            return None
        prior = np.asarray(class_prior, np.float64)
        C = len(self.classes_)
        if prior.shape != (C,) or np.any(prior <= 0) or not np.all(np.isfinite(prior)):
            raise ValueError(f"class_prior must be ({C},) positive frequencies, got {prior}.")
        freq = np.bincount(yi, minlength=C) / len(yi)
        return jnp.asarray(np.log(prior / prior.sum()) - np.log(freq), jnp.float32)

    def _train_gram(self, Z, lz, Y, ly, sigma):
        both = (lz is not None) or (ly is not None)
        lz = np.full(len(Z), Z.shape[1]) if both and lz is None else lz
        ly = np.full(len(Y), Y.shape[1]) if both and ly is None else ly
        Zf = jnp.asarray(Z, jnp.float32)  # f32 Gram: 2x faster
        if Z is not Y:
            Yf = jnp.asarray(Y, jnp.float32)
            return np.asarray(_gram(Zf, Yf, jnp.float32(sigma), self.kernel, lz, ly), np.float64)
        # Self Gram: the kernels compute the pairs on and above the diagonal only.
        K = np.asarray(_gram(Zf, None, jnp.float32(sigma), self.kernel, lz, None), np.float64)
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

    def _grow(self, K, yi, r, lam, allowed):
        """Greedy import-set growth on the rows with weight r > 0 (candidates: allowed).

        Returns ``(idx (M,), alpha (M, C-1), mask (M,), H per round)`` over all M =
        min(max_import, candidates) slots, the active ones first: refits on them compile
        once per slot count, not once per grown size.
        """
        N = K.shape[0]
        C = len(self.classes_)
        Y = np.eye(C)[yi]
        M = min(self.max_import or N, int(allowed.sum()))
        idx = np.zeros(M, np.int32)
        mask = np.zeros(M)
        alpha = np.zeros((M, C - 1))
        chosen = ~allowed
        Kj, Yj, rj = jnp.asarray(K), jnp.asarray(Y), jnp.asarray(r, K.dtype)
        hist = [float(np.log(C))]
        bar = tqdm(total=M, desc="IVM import set", disable=not self.progress, leave=False)
        with threadpool_limits(1, user_api="blas"):  # small matrices: threads only contend
            for k in range(M):
                state = (Kj, jnp.asarray(idx), jnp.asarray(mask), jnp.asarray(alpha), Yj, rj, lam)
                A_inv = np.linalg.inv(np.asarray(_system_matrices(*state)))
                H = np.asarray(_score_candidates(*state, jnp.asarray(~chosen), A_inv))
                best = int(np.argmin(H))
                idx[k], mask[k], chosen[best] = best, 1.0, True
                alpha, h = self._refit(Kj, idx, mask, alpha, Yj, rj, lam, self.refit_steps)
                hist.append(h)
                bar.update()
                if k >= 1 and abs(hist[-2] - hist[-1]) < self.tol * abs(hist[-1]):
                    break
        bar.close()
        return idx, alpha, mask, hist

    @staticmethod
    def _refit(Kj, idx, mask, alpha, Yj, rj, lam, steps):
        """``steps`` Newton steps in one program; (alpha (M, C-1), H)."""
        a, h = _newton(
            Kj, jnp.asarray(idx), jnp.asarray(mask), jnp.asarray(alpha), Yj, rj, lam, steps=steps
        )
        return np.asarray(a), float(h)

    def _folds(self, n, yi, groups):
        rng = np.random.default_rng(self.seed)
        if groups is not None and len(np.unique(groups)) >= 2:
            ug = rng.permutation(np.unique(groups))
            k = min(self.cv_folds, len(ug))
            return [np.flatnonzero(np.isin(groups, g)) for g in np.array_split(ug, k)]
        return [np.sort(f) for f in np.array_split(rng.permutation(n), self.cv_folds)]

    def _now_mask(self, d):
        """(d,) 0/1 channel mask of the current-pose vector (``now_channels``)."""
        c = self.now_channels
        if c is None:
            return np.ones(d)
        if c.dtype == bool:
            if c.shape != (d,) or not c.any():
                raise ValueError(f"now_channels must be a ({d},) bool mask with a True entry.")
            return c.astype(np.float64)
        if c.ndim != 1 or len(c) == 0 or c.min() < 0 or c.max() >= d:
            raise ValueError(f"now_channels must index channels in [0, {d}), got {c}.")
        mask = np.zeros(d)
        mask[c] = 1.0
        return mask

    def _now_vectors(self, Z, lengths):
        return np.asarray(now_vectors(jnp.asarray(Z), lengths, self.now_frames)) * self._mask

    def _now_gram(self, Z, lengths, sigma):
        V = jnp.asarray(self._now_vectors(Z, lengths))
        return np.asarray(_now_gram(V, V, sigma), np.float64)

    def _full_gram(self, Z, lengths, sigma, w, now_sigma):
        """Training Gram of the kernel (1 - w) K_series + w K_now."""
        K = self._train_gram(Z, lengths, Z, lengths, sigma) if w < 1.0 else 0.0
        if w > 0.0:
            K = (1.0 - w) * K + w * self._now_gram(Z, lengths, now_sigma)
        return K

    def _bases(self, Z, lengths):
        """Heuristic bandwidths of the series kernel and of the current-pose term."""
        if self.kernel == "gak":
            base = kernels.gak_sigma(Z, seed=self.seed)
        else:
            D = np.asarray(kernels.dtw_matrix(Z, Z, x_lengths=lengths, y_lengths=lengths))
            base = float(np.median(D[np.triu_indices(len(Z), 1)]))
        V = self._now_vectors(Z, lengths)
        d = np.sqrt(((V[:, None] - V[None]) ** 2).sum(-1))[np.triu_indices(len(V), 1)]
        base_now = float(np.median(d[d > 0])) if np.any(d > 0) else 1.0
        return base, base_now

    def _select(self, Z, lengths, yi, groups, val):
        """Bandwidth, regulariser and current-pose weight (see the module docstring).

        Returns ``(sigma, lam, w, now_sigma)``. One bandwidth multiplier f scales both
        heuristics. With several weights the search is coordinate-wise: every weight at
        the middle multiplier, then every multiplier at the best weight.
        """
        base, base_now = self._bases(Z, lengths)
        mults = [self.sigma / base] if self.sigma is not None else list(self.sigma_grid)
        lams = [self.lam] if self.lam is not None else list(self.lam_grid)
        ws = list(self.now_grid)
        self.selection_, self.cv_nll_ = None, None

        def result(f, lam, w):
            return float(base * f), float(lam), float(w), float(base_now * f)

        if len(mults) == 1 and len(lams) == 1 and len(ws) == 1 and not self.cv_score:
            return result(mults[0], lams[0], ws[0])
        n = len(Z)
        if val is not None:
            Zv, lv, yv = val
            if (lengths is None) != (lv is None) or Zv.shape[1] != Z.shape[1]:
                T = max(Z.shape[1], Zv.shape[1])

                def pad(A, L):
                    L = np.full(len(A), A.shape[1], np.int32) if L is None else L
                    return np.concatenate([A, np.repeat(A[:, -1:], T - A.shape[1], 1)], 1), L

                (Z, lengths), (Zv, lv) = pad(Z, lengths), pad(Zv, lv)
            Zall = np.concatenate([Z, Zv])
            lall = None if lengths is None else np.concatenate([lengths, lv])
            yall = np.concatenate([yi, yv])
            splits = [np.arange(n, n + len(Zv))]
        else:
            Zall, lall, yall = Z, lengths, yi
            splits = [f for f in self._folds(n, yi, groups)]
        N = len(Zall)
        C = len(self.classes_)
        # each fold fits on its training rows alone (the held-out rows carry zero weight,
        # so they only cost compute), padded to one width (a multiple of 8, or n) so that
        # every fold runs the same programs; padding rows weigh 0, are never candidates
        folds = []
        for fold in splits:
            train = np.arange(N) < n  # the validation rows are never trained on
            train[fold] = False
            if len(np.unique(yall[train])) == C:
                folds.append((fold, np.flatnonzero(train)))
        width = min(n, -(-max((len(rows) for _, rows in folds), default=0) // 8) * 8)
        mid = lams[len(lams) // 2]
        scores, series, now = {}, {}, {}

        def score(f, w):
            if w < 1.0 and f not in series:
                series[f] = self._train_gram(Zall, lall, Zall, lall, base * f)
            if w > 0.0 and f not in now:
                now[f] = self._now_gram(Zall, lall, base_now * f)
            K = (1.0 - w) * series[f] if w < 1.0 else 0.0
            K = K + w * now[f] if w > 0.0 else K
            for fold, rows in folds:
                sub = np.r_[rows, np.full(width - len(rows), rows[0])]
                r = (np.arange(width) < len(rows)).astype(np.float64)
                Ks = K[np.ix_(sub, sub)]
                idx, alpha, mask, _ = self._grow(Ks, yall[sub], r, mid, r > 0)
                Kj, Yj, rj = jnp.asarray(Ks), jnp.asarray(np.eye(C)[yall[sub]]), jnp.asarray(r)
                for lam in lams:  # a warm-started regularisation path on this import set
                    alpha, _ = self._refit(Kj, idx, mask, alpha, Yj, rj, lam, 4)
                    got = np.array(_heldout_score(K, fold, sub[idx], alpha, yall))
                    key = (float(f), float(lam), float(w))
                    scores[key] = scores.get(key, 0.0) + got

        def best(keys):
            if self.select_by == "nll":
                return min(keys, key=lambda k: scores[k][1])
            return min(keys, key=lambda k: tuple(scores[k]))  # errors, then NLL

        f_mid = mults[len(mults) // 2]
        for w in ws:
            score(f_mid, w)
        if scores and len(ws) > 1:
            ws = [best(list(scores))[2]]
        for f in mults:
            if f != f_mid:
                score(f, ws[0])
        if not scores:
            # documented fallback: no fold can score (a class lives in one subject only)
            f = mults[0] if self.sigma is not None else 1.0
            lam = self.lam if self.lam is not None else lams[len(lams) // 2]
            w = ws[len(ws) // 2] if self.now_weight is None else self.now_weight
            warnings.warn(
                "IVM: every validation fold lacks a class in its training part, so the "
                f"bandwidth ({base * f:.3g}, the heuristic), lam ({lam:g}, the middle of "
                f"lam_grid) and now_weight ({w:g}) were not validated; pass sigma, lam "
                "and now_weight, or more data per class.",
                stacklevel=3,
            )
            return result(f, lam, w)
        self.selection_ = {
            (base * k[0], k[1], k[2]): dict(errors=int(v[0]), nll=float(v[1]))
            for k, v in scores.items()
        }
        f, lam, w = best(list(scores))
        rows = sum(len(fold) for fold, _ in folds)
        self.cv_nll_ = float(scores[(f, lam, w)][1]) / max(rows, 1)
        return result(f, lam, w)

    # ---- prediction -----------------------------------------------------------------

    def _check_fitted(self):
        if not hasattr(self, "params_"):
            raise ValueError("this IVM is not fitted yet; call fit(X, y) first.")

    def predict_proba(self, X, lengths=None):
        """(n, C) class probabilities, columns in the order of ``classes_``.

        Args:
          X: (n, T, d) windows, or a list of (T_i, d) series.
          lengths: optional (n,) lengths of ragged windows padded to T.
        """
        self._check_fitted()
        X, lengths = as_padded(X, lengths)
        if X.shape[-1] != self.params_.import_X.shape[-1]:
            raise ValueError(
                f"X has {X.shape[-1]} dimensions, the IVM was fitted on "
                f"{self.params_.import_X.shape[-1]}."
            )
        li = None if lengths is None else jnp.asarray(lengths)
        return np.asarray(jax.jit(ivm_predict_proba)(self.params_, X.astype(np.float32), li))

    def predict(self, X, lengths=None):
        """(n,) most probable class labels."""
        self._check_fitted()
        return self.classes_[np.argmax(self.predict_proba(X, lengths), axis=1)]
