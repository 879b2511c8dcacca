"""Sparse pseudo-input Gaussian process (Snelson & Ghahramani 2006), paper eq. 2.

FITC regression with M pseudo-inputs (M = 100, or N for smaller groups). The outputs
are the channels of xi_next and share one kernel and one factorisation. Each channel is
centred and scaled by its training statistics, so that shared hyperparameters fit
channels of different amplitude. The predictive variance is then rescaled per channel.

Kernels on the inputs:
- ``"gak"`` (default, the paper's DTW family): ``s^2 gak(x, y; sigma)`` on standardised
  windows (n, T, d). sigma is chosen from a small grid around ``kernels.gak_sigma`` by the
  optimised marginal likelihood.
- ``"se"``: ``s^2 exp(-||x - y||^2 / (2 l^2))`` on the flattened standardised inputs.

Hyperparameters (log s^2, log noise and, for "se", log l) are learned by maximising
``kernels.fitc_log_marginal_likelihood`` with optax (Adam) in float64. Pseudo-inputs are a
farthest-point subset of the training inputs; with ``learn_pseudo=True`` and the "se"
kernel they are optimised too. Prediction is precomputed down to two matrix products:
``mean = K_su W``, ``var = k_ss - diag(K_su Q K_us)``, with
``Q = K_uu^-1 - (K_uu + K_uf diag(1/nu) K_fu)^-1`` (the FITC predictive equations). That
is the latent variance (of the mean function); ``spgp_predict(..., noise=True)`` adds the
learned noise variance and gives the predictive variance of a new observation.

The outputs share one noise variance in standardised units, but channels differ in how
predictable they are (a displacement 1 frame ahead against one 30 frames ahead). With
``variance_scale="group_loo"`` each channel p gets a scale

    kappa_p = max(KAPPA_MIN, h mean_i (y_ip - m_ip)^2 / v_i),

from leave-one-group-out predictions with the fitted hyperparameters and pseudo-inputs:
``m_B`` and ``v_B`` are the moments of the rows of group B given all other rows under the
FITC prior ``C = Q_ff + diag(nu)``, in closed form ``y_B - m_B = (C^-1)_BB^-1 (C^-1 y)_B``,
``cov_B = (C^-1)_BB^-1`` (Woodbury; no refit). Groups are what a new input will be new
in (a subject, a recording; default: each row). kappa multiplies the latent and noise
variance alike, as a per-channel amplitude of the whole covariance would (the mean is
unchanged); it is that amplitude's cross-validated estimate (the leave-one-out estimate
of Sundararajan & Keerthi, 2001, by group), raised by ``h``, the mean of
``(y - m)^2 / v`` over the hardest group's rows and all channels, over that mean over all
rows (h >= 1; h = 1 when every group is one row): the prediction is calibrated for the
hardest left-out subject rather than the average one, since new people vary about the
average (docs/benchmarks.md has the coverage with and without it).

kappa narrows a channel as well as it widens one: every channel shares the one
standardised noise, so the FITC variance of a channel 1 frame ahead is far wider than its
errors. Leaving out a whole group predicts from fewer subjects than the final model has,
so kappa errs wide.

Inputs are scaled by ``standardize`` (``_series.scaling``: "global" by default, one scale
for all channels, or one per group of channels) and may be ragged (a list of series, or
``lengths``): the "gak" kernel aligns them as they are; the "se" kernel takes them
resampled to ``resample_length`` frames (default: the longest training series). The
optimiser is one jitted ``lax.scan`` at module level, so fits of equal shapes share one
compiled program.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.scipy.linalg import cho_solve, solve_triangular

from .. import kernels
from ._series import as_padded, resample, scaling

__all__ = ["SPGP", "SPGPParams", "spgp_predict", "spgp_pseudo_sq"]

KAPPA_MIN = 1e-3
"""The smallest ``group_loo`` variance scale (numerical floor only)."""

VARIANCE_SCALES = ("none", "group_loo")
"""The choices of ``SPGP(variance_scale=)`` (and ``PredictorConfig.spgp_variance``)."""


def check_variance_scale(value, name: str = "variance_scale") -> None:
    """ValueError unless ``value`` is one of ``VARIANCE_SCALES``."""
    if value not in VARIANCE_SCALES:
        raise ValueError(f"{name} must be 'none' or 'group_loo', got {value!r}.")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SPGPParams:
    """A fitted SPGP as a pytree (everything ``spgp_predict`` needs)."""

    Z: jax.Array
    """(M, ...) standardised pseudo-inputs."""
    log_amp: jax.Array
    """() log signal variance s^2."""
    log_width: jax.Array
    """() log of the GAK sigma or the SE lengthscale."""
    x_mean: jax.Array
    """Input standardisation mean (d,)."""
    x_scale: jax.Array
    """Input standardisation scale (d,)."""
    y_mean: jax.Array
    """(P,) output means."""
    y_scale: jax.Array
    """(P,) output scales."""
    W: jax.Array
    """(M, P) predictive mean weights (standardised outputs)."""
    Q: jax.Array
    """(M, M) predictive variance matrix."""
    noise_var: jax.Array | None = None
    """() learned noise variance of the standardised outputs (floor included)."""
    var_scale: jax.Array | None = None
    """(P,) per-channel multiplier of the predictive variance (``SPGP(variance_scale=)``;
    None: 1)."""
    Z_lengths: jax.Array | None = None
    """(M,) int lengths of ragged GAK pseudo-inputs (None: all full length)."""
    kernel: str = field(metadata=dict(static=True), default="gak")


@partial(jax.jit, static_argnames="kernel")
def _cov(X, Y, log_amp, log_width, kernel: str, x_lengths=None, y_lengths=None, y_sq=None):
    amp = jnp.exp(log_amp)
    width = jnp.exp(log_width)
    if kernel == "gak":
        return amp * kernels.gak_matrix(X, Y, width, x_lengths=x_lengths, y_lengths=y_lengths)
    x = X.reshape(X.shape[0], -1)
    y = Y.reshape(Y.shape[0], -1)
    yy = jnp.sum(y * y, 1) if y_sq is None else y_sq
    d2 = jnp.sum(x * x, 1)[:, None] + yy[None, :] - 2 * x @ y.T
    return amp * jnp.exp(-0.5 * jnp.maximum(d2, 0.0) / (width * width))


def spgp_pseudo_sq(params: SPGPParams):
    """(M,) squared norms of the flattened pseudo-inputs ("se" kernel; None for "gak").

    A constant of the model: an online caller computes it once and passes it to every
    ``spgp_predict`` call, which then reads the pseudo-inputs once instead of twice.
    """
    if params.kernel != "se":
        return None
    Z = params.Z.reshape(params.Z.shape[0], -1)
    return jnp.sum(Z * Z, axis=1)


def spgp_predict(params: SPGPParams, X, noise: bool = False, lengths=None, pseudo_sq=None):
    """Predictive mean and variance per channel (eq. 2).

    Args:
      params: a fitted ``SPGPParams``.
      X: (S, ...) inputs, shaped like the training inputs.
      noise: False (default): the latent FITC variance of the mean function. True: plus
        the learned noise variance ``noise_var * y_scale^2``, the predictive variance of
        a new target.
      lengths: optional (S,) int lengths of ragged GAK inputs (the "se" kernel takes
        inputs already resampled; see ``SPGP.predict``).
      pseudo_sq: optional (M,) ``spgp_pseudo_sq(params)``, precomputed ("se" kernel).

    Returns:
      ``(mean (S, P), var (S, P))`` in the units of the targets (and their squares).
    """
    Zx = (jnp.asarray(X) - params.x_mean) / params.x_scale
    lx, lz = lengths, params.Z_lengths
    if params.kernel == "gak" and (lx is None) != (lz is None):
        lx = jnp.full(Zx.shape[0], Zx.shape[1], jnp.int32) if lx is None else lx
        lz = jnp.full(params.Z.shape[0], params.Z.shape[1], jnp.int32) if lz is None else lz
    Ksu = _cov(Zx, params.Z, params.log_amp, params.log_width, params.kernel, lx, lz, pseudo_sq)
    mean = Ksu @ params.W
    latent = jnp.exp(params.log_amp) - jnp.sum((Ksu @ params.Q) * Ksu, axis=1)
    latent = jnp.maximum(latent, 0.0)
    if noise:
        if params.noise_var is None:
            raise ValueError("these SPGPParams carry no noise_var; refit the SPGP.")
        latent = latent + params.noise_var
    var = latent[:, None] * params.y_scale**2
    if params.var_scale is not None:
        var = var * params.var_scale
    return mean * params.y_scale + params.y_mean, var


def _group_loo_scale(nu, G, Kuf_nu, Ys, W, groups) -> np.ndarray:
    """(P,) kappa_p of the module docstring, float64 numpy.

    nu (N,), G (M, N) with ``C^-1 = diag(1/nu) - G^T G``, Kuf_nu (M, N) = K_uf diag(1/nu),
    Ys (N, P) standardised targets, W (M, P) the predictive weights
    (``(K_uu + K_uf diag(1/nu) K_fu)^-1 K_uf diag(1/nu) y``), groups (N,).
    """
    alpha = Ys / nu[:, None] - Kuf_nu.T @ W  # C^-1 y (Woodbury), (N, P)
    names, index, counts = np.unique(groups, return_inverse=True, return_counts=True)
    if np.all(counts == 1):  # one row at a time: the diagonal of C^-1 is enough
        d = 1.0 / nu - np.sum(G * G, 0)
        return np.maximum(KAPPA_MIN, np.mean(alpha**2 / d[:, None], 0))
    z2 = np.zeros_like(Ys)
    for k in range(len(names)):
        b = np.flatnonzero(index == k)
        P_bb = np.diag(1.0 / nu[b]) - G[:, b].T @ G[:, b]  # (C^-1)_BB, positive definite
        cov = np.linalg.pinv(0.5 * (P_bb + P_bb.T), hermitian=True)  # (C^-1)_BB^-1
        r = cov @ alpha[b]  # y_B - m_B
        z2[b] = r**2 / np.maximum(np.diag(cov), 1e-300)[:, None]
    # the pooled shape per channel, at the level of the hardest left-out group
    hardest = max(z2[index == k].mean() for k in range(len(names))) / max(z2.mean(), 1e-300)
    return np.maximum(KAPPA_MIN, z2.mean(0) * hardest)


def _farthest_points(X, M, seed):
    """Greedy farthest-point subset (k-center) of flattened inputs: M indices."""
    x = X.reshape(len(X), -1)
    rng = np.random.default_rng(seed)
    first = int(rng.integers(len(x)))
    chosen = [first]
    d = np.sum((x - x[first]) ** 2, 1)
    for _ in range(M - 1):
        nxt = int(np.argmax(d))
        chosen.append(nxt)
        d = np.minimum(d, np.sum((x - x[nxt]) ** 2, 1))
    return np.array(chosen)


def _lml(theta, Z, Xs, Ys, lz, lx, noise_floor, kernel):
    Kuu = _cov(Z, Z, theta["log_amp"], theta["log_width"], kernel, lz, lz)
    Kuf = _cov(Z, Xs, theta["log_amp"], theta["log_width"], kernel, lz, lx)
    kff = jnp.full(Xs.shape[0], jnp.exp(theta["log_amp"]))
    noise = jnp.exp(theta["log_noise"]) + noise_floor
    return kernels.fitc_log_marginal_likelihood(Kuu, Kuf, kff, Ys, noise, jitter=1e-6)


@partial(jax.jit, static_argnames=("kernel", "steps", "learn_pseudo", "learn_width"))
def _optimise(theta, Z, Xs, Ys, lz, lx, lr, noise_floor, *, kernel, steps, learn_pseudo,
              learn_width):  # fmt: skip
    """Adam on the per-datum negative FITC marginal likelihood: one scan, one compile."""
    scale = 1.0 / Ys.size

    def loss(params):
        th, z = params
        if not learn_width:
            th = dict(th, log_width=jax.lax.stop_gradient(th["log_width"]))
        z = z if learn_pseudo else jax.lax.stop_gradient(z)
        return -_lml(th, z, Xs, Ys, lz, lx, noise_floor, kernel) * scale

    opt = optax.adam(lr)
    params = (theta, Z)

    def step(carry, _):
        params, state = carry
        g = jax.grad(loss)(params)
        upd, state = opt.update(g, state)
        return (optax.apply_updates(params, upd), state), None

    (params, _), _ = jax.lax.scan(step, (params, opt.init(params)), None, length=steps)
    theta, Z = params
    return theta, Z, _lml(theta, Z, Xs, Ys, lz, lx, noise_floor, kernel)


class SPGP:
    """Multi-output FITC regression with learned hyperparameters.

    Args:
      kernel: "gak" (windows, DTW family; default) or "se" (vectors).
      n_pseudo: number of pseudo-inputs M (capped at N).
      steps: Adam steps on the marginal likelihood.
      learning_rate: Adam step size (on log parameters).
      learn_pseudo: also optimise the pseudo-inputs ("se" only).
      sigma_grid: GAK sigma multipliers of ``kernels.gak_sigma`` tried ("gak" only).
      noise_floor: lower bound on the noise variance of the standardised outputs.
      standardize: input scaling, "global" (default), "channel", "none" or (d,) int group
        ids (``_series.scaling``); True means "channel".
      resample_length: frames that ragged series are resampled to for the "se" kernel
        (default: the longest training series).
      progress: unused (kept for compatibility; the optimiser is one compiled scan).
      seed: seed of the pseudo-input choice.
      variance_scale: "none" (default, the FITC variance) or "group_loo" (a per-channel
        scale from leave-one-group-out predictions; see the module docstring and
        ``fit(groups=)``). ``var_scale_`` holds the (P,) scales.
    """

    def __init__(
        self,
        kernel="gak",
        n_pseudo=100,
        steps=100,
        learning_rate=0.05,
        learn_pseudo=False,
        sigma_grid=(0.1, 0.3, 1.0),
        noise_floor=1e-4,
        standardize="global",
        resample_length=None,
        progress=False,
        seed=0,
        variance_scale="none",
    ):
        if kernel not in ("gak", "se"):
            raise ValueError(f"kernel must be 'gak' or 'se', got {kernel!r}.")
        check_variance_scale(variance_scale)
        if learn_pseudo and kernel != "se":
            raise ValueError("learn_pseudo=True needs kernel='se'.")
        if standardize is True:
            standardize = "channel"
        elif standardize is False or standardize is None:
            standardize = "none"
        self.kernel, self.n_pseudo, self.steps, self.learning_rate = (
            kernel,
            n_pseudo,
            steps,
            learning_rate,
        )
        self.learn_pseudo, self.sigma_grid, self.noise_floor = learn_pseudo, sigma_grid, noise_floor
        self.standardize, self.resample_length = standardize, resample_length
        self.progress, self.seed, self.variance_scale = progress, seed, variance_scale

    def _inputs(self, X, lengths=None, name="X", fit=False):
        """(X, lengths) ready for the kernel: padded series ("gak") or vectors ("se")."""
        if self.kernel == "se" and not isinstance(X, (list, tuple)) and lengths is None:
            X = np.asarray(X, np.float64)
            if X.ndim == 1:
                X = X[:, None]
            if not np.all(np.isfinite(X)):
                raise ValueError(f"{name} contains NaN or inf; fill missing frames first.")
            return (X, None) if X.ndim == 2 else (X.reshape(len(X), -1), None)
        X, lengths = as_padded(X, lengths, name)
        if self.kernel == "gak":
            return X, lengths
        if fit:
            L = X.shape[1] if lengths is None else int(lengths.max())
            self.resample_length_ = int(self.resample_length or L)
        X = resample(X, lengths, self.resample_length_)
        return X.reshape(len(X), -1), None

    def fit(self, X, Y, lengths=None, groups=None):
        """Fit on inputs and targets.

        Args:
          X: (N, T, d) windows or a list of (T_i, d) series ("gak", or "se" after
            resampling), or (N, D) vectors ("se").
          Y: (N,) or (N, P) targets.
          lengths: optional (N,) lengths of ragged windows padded to T.
          groups: optional (N,) group labels for ``variance_scale="group_loo"`` (rows of
            one group are left out together; overlapping windows of one recording belong
            together). Default: each row its own group. At least two groups.
        """
        if self.kernel == "se" and isinstance(X, np.ndarray) and X.ndim == 3 and lengths is None:
            self.resample_length_ = X.shape[1]
        X, lengths = self._inputs(X, lengths, fit=True)
        Y = np.asarray(Y, np.float64)
        Y = Y[:, None] if Y.ndim == 1 else Y.reshape(len(Y), -1)
        if len(Y) != len(X):
            raise ValueError(f"X has {len(X)} rows but Y has {len(Y)}.")
        if len(X) < 2:
            raise ValueError("SPGP needs at least two training points.")
        if not np.all(np.isfinite(Y)):
            raise ValueError("Y contains NaN or inf.")
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (len(X),):
                raise ValueError(f"groups must have shape ({len(X)},), got {groups.shape}.")
            if self.variance_scale == "group_loo" and len(np.unique(groups)) < 2:
                raise ValueError(
                    "variance_scale='group_loo' needs at least two groups; pass groups=None "
                    "to leave out one row at a time."
                )
        mode = self.standardize
        if not isinstance(mode, str) and self.kernel == "se" and len(mode) != X.shape[-1]:
            mode = np.tile(np.asarray(mode), X.shape[-1] // len(mode))  # groups per frame
        x_mean, x_scale = scaling(X, lengths, mode)
        y_mean, y_scale = Y.mean(0), np.where(Y.std(0) > 1e-12, Y.std(0), 1.0)
        Xs, Ys = (X - x_mean) / x_scale, (Y - y_mean) / y_scale
        M = min(self.n_pseudo, len(X))
        Zi = _farthest_points(Xs, M, self.seed)
        lz = None if lengths is None else lengths[Zi]
        with jax.enable_x64(True):
            if self.kernel == "gak":
                base = kernels.gak_sigma(Xs, seed=self.seed)
                widths = [base * f for f in self.sigma_grid]
            else:
                x = Xs.reshape(len(Xs), -1)
                sub = x[
                    np.random.default_rng(self.seed).choice(len(x), min(len(x), 200), replace=False)
                ]
                d = np.sqrt(np.maximum(((sub[:, None] - sub[None]) ** 2).sum(-1), 0))
                widths = [float(np.median(d[d > 0])) if np.any(d > 0) else 1.0]
            best = None
            for w in widths:
                theta = dict(
                    log_amp=jnp.asarray(0.0),
                    log_noise=jnp.asarray(np.log(0.1)),
                    log_width=jnp.asarray(float(np.log(w))),
                )
                theta, Z, lml = _optimise(
                    theta, jnp.asarray(Xs[Zi]), jnp.asarray(Xs), jnp.asarray(Ys), lz, lengths,
                    self.learning_rate, self.noise_floor, kernel=self.kernel, steps=self.steps,
                    learn_pseudo=self.learn_pseudo, learn_width=self.kernel == "se",
                )  # fmt: skip
                lml = float(lml)
                if not np.isfinite(lml):
                    raise ValueError(
                        "SPGP training diverged (non-finite marginal likelihood); "
                        "lower learning_rate or raise noise_floor."
                    )
                if best is None or lml > best[2]:
                    best = (theta, Z, lml)
            theta, Z, lml = best
            loo = self.variance_scale == "group_loo"
            W, Q, parts = self._predictive(Xs, Ys, Z, theta, lz, lengths, loo=loo)
            scale = None
            if loo:
                scale = _group_loo_scale(
                    *parts, Ys, W, np.arange(len(Xs)) if groups is None else groups
                )
        f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
        self.var_scale_ = np.ones(Ys.shape[1]) if scale is None else scale
        self.log_marginal_likelihood_ = float(lml)
        self.noise_var_ = float(np.exp(theta["log_noise"]) + self.noise_floor)
        self.params_ = SPGPParams(
            Z=f32(Z),
            log_amp=f32(theta["log_amp"]),
            log_width=f32(theta["log_width"]),
            x_mean=f32(x_mean),
            x_scale=f32(x_scale),
            y_mean=f32(y_mean),
            y_scale=f32(y_scale),
            W=f32(W),
            Q=f32(Q),
            noise_var=f32(self.noise_var_),
            var_scale=None if scale is None else f32(scale),
            Z_lengths=None if lz is None else jnp.asarray(lz, jnp.int32),
            kernel=self.kernel,
        )
        return self

    def _predictive(self, Xs, Ys, Z, theta, lz=None, lx=None, loo=False):
        """(W, Q, parts): the predictive matrices and, with ``loo``, the (nu, G, K_uf /
        nu) that ``_group_loo_scale`` needs (else None)."""
        Kuu = _cov(Z, Z, theta["log_amp"], theta["log_width"], self.kernel, lz, lz)
        Kuf = _cov(Z, jnp.asarray(Xs), theta["log_amp"], theta["log_width"], self.kernel, lz, lx)
        M = Kuu.shape[0]
        Kuu = Kuu + 1e-6 * jnp.mean(jnp.diagonal(Kuu)) * jnp.eye(M)
        Luu = jnp.linalg.cholesky(Kuu)
        V = solve_triangular(Luu, Kuf, lower=True)
        amp = jnp.exp(theta["log_amp"])
        nu = amp - jnp.sum(V * V, 0) + jnp.exp(theta["log_noise"]) + self.noise_floor
        Sigma_inv = Kuu + (Kuf / nu) @ Kuf.T  # K_uu + K_uf diag(1/nu) K_fu
        Ls = jnp.linalg.cholesky(Sigma_inv)
        W = cho_solve((Ls, True), Kuf @ (jnp.asarray(Ys) / nu[:, None]))
        I = jnp.eye(M)
        Q = cho_solve((Luu, True), I) - cho_solve((Ls, True), I)
        parts = None
        if loo:
            G = solve_triangular(Ls, Kuf / nu, lower=True)  # (M, N): C^-1 = diag(1/nu) - G^T G
            parts = (np.asarray(nu), np.asarray(G), np.asarray(Kuf / nu))
        return np.asarray(W), np.asarray(0.5 * (Q + Q.T)), parts

    def _check_fitted(self):
        if not hasattr(self, "params_"):
            raise ValueError("this SPGP is not fitted yet; call fit(X, Y) first.")

    def predict(self, X, noise: bool = False, lengths=None):
        """(mean (S, P), var (S, P)): predictive moments per output channel.

        ``var`` is the latent variance, or with ``noise=True`` latent plus learned noise.
        X is shaped like the training inputs (ragged series as a list or with lengths).
        """
        self._check_fitted()
        X, lengths = self._inputs(X, lengths)
        if self.kernel == "se" and X.shape[1:] != self.params_.Z.shape[1:]:
            raise ValueError(
                f"X rows have shape {X.shape[1:]}, the SPGP was fitted on "
                f"{self.params_.Z.shape[1:]}."
            )
        if self.kernel == "gak" and X.shape[-1] != self.params_.Z.shape[-1]:
            raise ValueError(
                f"X has {X.shape[-1]} channels, the SPGP was fitted on {self.params_.Z.shape[-1]}."
            )
        li = None if lengths is None else jnp.asarray(lengths)
        mean, var = jax.jit(spgp_predict, static_argnums=2)(
            self.params_, X.astype(np.float32), bool(noise), li
        )
        return np.asarray(mean), np.asarray(var)
