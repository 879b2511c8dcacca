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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.scipy.linalg import cho_solve, solve_triangular
from tqdm.auto import tqdm

from .. import kernels

__all__ = ["SPGP", "SPGPParams", "spgp_predict"]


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
    kernel: str = field(metadata=dict(static=True), default="gak")


@partial(jax.jit, static_argnames="kernel")
def _cov(X, Y, log_amp, log_width, kernel: str):
    amp = jnp.exp(log_amp)
    width = jnp.exp(log_width)
    if kernel == "gak":
        return amp * kernels.gak_matrix(X, Y, width)
    x = X.reshape(X.shape[0], -1)
    y = Y.reshape(Y.shape[0], -1)
    d2 = jnp.sum(x * x, 1)[:, None] + jnp.sum(y * y, 1)[None, :] - 2 * x @ y.T
    return amp * jnp.exp(-0.5 * jnp.maximum(d2, 0.0) / (width * width))


def spgp_predict(params: SPGPParams, X, noise: bool = False):
    """Predictive mean and variance per channel (eq. 2).

    Args:
      params: a fitted ``SPGPParams``.
      X: (S, ...) inputs, shaped like the training inputs.
      noise: False (default): the latent FITC variance of the mean function. True: plus
        the learned noise variance ``noise_var * y_scale^2``, the predictive variance of
        a new target.

    Returns:
      ``(mean (S, P), var (S, P))`` in the units of the targets (and their squares).
    """
    Zx = (jnp.asarray(X) - params.x_mean) / params.x_scale
    Ksu = _cov(Zx, params.Z, params.log_amp, params.log_width, params.kernel)
    mean = Ksu @ params.W
    latent = jnp.exp(params.log_amp) - jnp.sum((Ksu @ params.Q) * Ksu, axis=1)
    latent = jnp.maximum(latent, 0.0)
    if noise:
        if params.noise_var is None:
            raise ValueError("these SPGPParams carry no noise_var; refit the SPGP.")
        latent = latent + params.noise_var
    return mean * params.y_scale + params.y_mean, latent[:, None] * params.y_scale**2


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
      progress: show a progress bar.
      seed: seed of the pseudo-input choice.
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
        progress=False,
        seed=0,
    ):
        if kernel not in ("gak", "se"):
            raise ValueError(f"kernel must be 'gak' or 'se', got {kernel!r}.")
        if learn_pseudo and kernel != "se":
            raise ValueError("learn_pseudo=True needs kernel='se'.")
        self.kernel, self.n_pseudo, self.steps, self.learning_rate = (
            kernel,
            n_pseudo,
            steps,
            learning_rate,
        )
        self.learn_pseudo, self.sigma_grid, self.noise_floor = learn_pseudo, sigma_grid, noise_floor
        self.progress, self.seed = progress, seed

    def _inputs(self, X, name="X"):
        X = np.asarray(X, np.float64)
        if self.kernel == "gak" and X.ndim == 2:
            X = X[:, :, None]
        if self.kernel == "gak" and X.ndim != 3:
            raise ValueError(f"{name} must be windows (N, T, d) for kernel='gak', got {X.shape}.")
        if self.kernel == "se" and X.ndim == 1:
            X = X[:, None]
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name} contains NaN or inf; fill missing frames first.")
        return X

    def fit(self, X, Y):
        """Fit on inputs X (N, T, d) ("gak") or (N, D) ("se") and targets Y (N,) or (N, P)."""
        X = self._inputs(X)
        Y = np.asarray(Y, np.float64)
        Y = Y[:, None] if Y.ndim == 1 else Y.reshape(len(Y), -1)
        if len(Y) != len(X):
            raise ValueError(f"X has {len(X)} rows but Y has {len(Y)}.")
        if len(X) < 2:
            raise ValueError("SPGP needs at least two training points.")
        if not np.all(np.isfinite(Y)):
            raise ValueError("Y contains NaN or inf.")
        axes = tuple(range(X.ndim - 1))
        x_mean = X.mean(axis=axes)
        x_scale = np.where(X.std(axis=axes) > 1e-12, X.std(axis=axes), 1.0)
        y_mean, y_scale = Y.mean(0), np.where(Y.std(0) > 1e-12, Y.std(0), 1.0)
        Xs, Ys = (X - x_mean) / x_scale, (Y - y_mean) / y_scale
        M = min(self.n_pseudo, len(X))
        Zi = _farthest_points(Xs, M, self.seed)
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
                theta, Z, lml = self._optimise(Xs, Ys, Xs[Zi], np.log(w))
                if best is None or lml > best[2]:
                    best = (theta, Z, lml)
            theta, Z, lml = best
            W, Q = self._predictive(Xs, Ys, Z, theta)
        f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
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
            kernel=self.kernel,
        )
        return self

    def _lml(self, theta, Z, Xs, Ys):
        Kuu = _cov(Z, Z, theta["log_amp"], theta["log_width"], self.kernel)
        Kuf = _cov(Z, Xs, theta["log_amp"], theta["log_width"], self.kernel)
        kff = jnp.full(Xs.shape[0], jnp.exp(theta["log_amp"]))
        noise = jnp.exp(theta["log_noise"]) + self.noise_floor
        return kernels.fitc_log_marginal_likelihood(Kuu, Kuf, kff, Ys, noise, jitter=1e-6)

    def _optimise(self, Xs, Ys, Z0, log_width):
        theta = dict(
            log_amp=jnp.asarray(0.0),
            log_noise=jnp.asarray(np.log(0.1)),
            log_width=jnp.asarray(float(log_width)),
        )
        Z = jnp.asarray(Z0)
        learn_width = self.kernel == "se"
        Xj, Yj = jnp.asarray(Xs), jnp.asarray(Ys)
        scale = 1.0 / Ys.size  # per-datum objective for a steady step size

        def loss(params):
            th, z = params
            if not learn_width:
                th = dict(th, log_width=jax.lax.stop_gradient(th["log_width"]))
            return (
                -self._lml(th, z if self.learn_pseudo else jax.lax.stop_gradient(z), Xj, Yj) * scale
            )

        opt = optax.adam(self.learning_rate)
        params = (theta, Z)
        state = opt.init(params)

        @jax.jit
        def step(params, state):
            val, g = jax.value_and_grad(loss)(params)
            upd, state = opt.update(g, state)
            return optax.apply_updates(params, upd), state, val

        bar = tqdm(
            range(self.steps),
            desc="SPGP marginal likelihood",
            disable=not self.progress,
            leave=False,
        )
        for _ in bar:
            params, state, val = step(params, state)
        theta, Z = params
        lml = float(self._lml(theta, Z, Xj, Yj))
        if not np.isfinite(lml):
            raise ValueError(
                "SPGP training diverged (non-finite marginal likelihood); "
                "lower learning_rate or raise noise_floor."
            )
        return theta, Z, lml

    def _predictive(self, Xs, Ys, Z, theta):
        Kuu = _cov(Z, Z, theta["log_amp"], theta["log_width"], self.kernel)
        Kuf = _cov(Z, jnp.asarray(Xs), theta["log_amp"], theta["log_width"], self.kernel)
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
        return np.asarray(W), np.asarray(0.5 * (Q + Q.T))

    def _check_fitted(self):
        if not hasattr(self, "params_"):
            raise ValueError("this SPGP is not fitted yet; call fit(X, Y) first.")

    def predict(self, X, noise: bool = False):
        """(mean (S, P), var (S, P)): predictive moments per output channel.

        ``var`` is the latent variance, or with ``noise=True`` latent plus learned noise.
        """
        self._check_fitted()
        X = self._inputs(X)
        if X.shape[1:] != self.params_.Z.shape[1:]:
            raise ValueError(
                f"X rows have shape {X.shape[1:]}, the SPGP was fitted on "
                f"{self.params_.Z.shape[1:]}."
            )
        mean, var = jax.jit(spgp_predict, static_argnums=2)(
            self.params_, X.astype(np.float32), bool(noise)
        )
        return np.asarray(mean), np.asarray(var)
