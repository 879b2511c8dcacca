"""HumanPrediction: the predictor's output, evaluated at any time (paper eq. 4 components).

Per action hypothesis, independent Gaussians per joint and axis (eqs. 8-9) at the predicted
frames, plus the sensing and growth models that extend them to the current pose and past
the horizon (docs/design.md §5.15). The ``_predictor`` module docstring derives the variance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

__all__ = ["HumanPrediction"]


SOURCES = ("exact", "nearest-progress")
"""Values of ``HumanPrediction.source``."""


def _growth(coef, power, t):
    """D(t) = coef t^power (0 at t <= 0, gradient-safe); t broadcasts against coef."""
    t = jnp.asarray(t)
    pos = t > 0
    tt = jnp.where(pos, t, 1.0)
    return jnp.where(pos, coef * jnp.exp(power * jnp.log(tt)), 0.0)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class HumanPrediction:
    """Predicted human intention and short-term motion (eq. 4 mixture components).

    Frame k of ``mean`` / ``var`` is predicted at ``(k + 1) dt`` after now; each channel
    (joint, axis) is an independent Gaussian per action (eqs. 8-9). ``var`` is the
    predictive variance of the true future position (see the ``_predictor`` module
    docstring), not the posterior of the mean. The optional leaves (None on hand-built
    predictions) carry the sensing and growth models; ``at`` evaluates the prediction at
    any time, past the horizon too.
    """

    action_proba: jax.Array
    """(A,) current-action probabilities p(c | F, p) (eq. 3), catch-all included; sums
    to 1."""
    next_action_proba: jax.Array
    """(A,) next-action probabilities sum_c p(c | F, p) p(n | p, c) (eq. 1)."""
    mean: jax.Array
    """(A, n_f, J, 3) per-action predicted joint positions, m."""
    var: jax.Array
    """(A, n_f, J, 3) per-action per-channel predictive variances of the true position,
    m^2: s_k (FITC latent + learned noise + D(anchor_age)) + sensing."""
    anchor: jax.Array | None = None
    """(J, 3) the pose the displacements are added to (the last tracked frame), m."""
    anchor_age: jax.Array | None = None
    """() age of the anchor pose, s: 0 when the last frame is tracked, k / fps after k
    untracked frames. A traced leaf: consumers do not recompile when it changes."""
    sensing_var: jax.Array | None = None
    """(J, 3) variance of a tracked pose about the truth, m^2."""
    growth_coef: jax.Array | None = None
    """(J, 3) a of the growth model D(t) = a t^b, m^2 s^-b."""
    growth_power: jax.Array | None = None
    """(J, 3) b of the growth model."""
    dt: float = field(metadata=dict(static=True), default=1 / 15)
    """Time between predicted frames, s."""
    source_code: jax.Array | int = 0
    """() int: how the progress state was served, an index into ``SOURCES`` (0 "exact",
    1 "nearest-progress"). A leaf, so a prediction passed into jitted code never
    retraces when it changes; read it as ``source``."""

    @property
    def source(self) -> str:
        """How the progress state was served: "exact" or "nearest-progress"."""
        return SOURCES[int(self.source_code)]

    @property
    def horizon(self) -> float:
        """Time of the last predicted frame, ``n_f dt``, s."""
        return self.mean.shape[1] * self.dt

    def mixture_mean(self) -> jax.Array:
        """(n_f, J, 3) the eq. 4 mixture mean ``sum_c p(c) mean_c``, m."""
        return jnp.einsum("a,a...->...", jnp.asarray(self.action_proba), jnp.asarray(self.mean))

    def growth(self, t) -> jax.Array:
        """D(t) (..., J, 3), m^2: variance added over t seconds (0 without a model)."""
        t = jnp.asarray(t, jnp.asarray(self.mean).dtype)[..., None, None]
        if self.growth_coef is None:
            return jnp.zeros(t.shape[:-2] + self.mean.shape[2:], t.dtype)
        return _growth(self.growth_coef, self.growth_power, t)

    def current_var(self) -> jax.Array | None:
        """(J, 3) variance of the current pose: sensing + D(anchor_age) (None if unknown)."""
        if self.sensing_var is None:
            return None
        age = 0.0 if self.anchor_age is None else self.anchor_age
        return jnp.asarray(self.sensing_var) + self.growth(age)

    def at(self, times, current=None) -> tuple[jax.Array, jax.Array]:
        """Mean and variance at arbitrary times after now.

        Between predicted frames both are interpolated linearly. Before the first frame
        (``t < dt``) they take the first frame, or with ``current`` they interpolate from
        ``current`` at t = 0, whose variance is ``current_var()`` (sensing noise and the
        anchor age; the first frame's variance when the prediction has no sensing model).
        Past the horizon the mean holds the last frame and the variance grows as
        ``var_{n_f} + D(t - n_f dt)``.

        Args:
          times: (T,) times relative to now, s (traced is fine).
          current: optional (J, 3) current pose, m (e.g. ``anchor``).

        Returns:
          ``(mean (A, T, J, 3), var (A, T, J, 3))``, m and m^2.
        """
        mean, var = jnp.asarray(self.mean), jnp.asarray(self.var)
        n_f = mean.shape[1]
        frame_t = (jnp.arange(n_f, dtype=mean.dtype) + 1.0) * self.dt
        if current is not None:
            shape = (mean.shape[0], 1) + mean.shape[2:]
            cur = jnp.broadcast_to(jnp.asarray(current, mean.dtype), shape)
            cv = self.current_var()
            cv = var[:, :1] if cv is None else jnp.broadcast_to(jnp.asarray(cv, var.dtype), shape)
            mean = jnp.concatenate([cur, mean], axis=1)
            var = jnp.concatenate([cv, var], axis=1)
            frame_t = jnp.concatenate([jnp.zeros(1, mean.dtype), frame_t])
        t = jnp.asarray(times, mean.dtype)
        m = _interp_frames(mean, frame_t, t)
        v = _interp_frames(var, frame_t, t)
        past = jnp.maximum(t - n_f * self.dt, 0.0)
        return m, v + self.growth(past)[None]


def _interp_frames(x, frame_t, t):
    """Linear interpolation of x (A, F, ...) from frame times (F,) to times (T,), clamped."""
    if frame_t.shape[0] == 1:
        return jnp.repeat(x, t.shape[0], axis=1)
    i = jnp.clip(jnp.searchsorted(frame_t, t, side="right") - 1, 0, frame_t.shape[0] - 2)
    w = jnp.clip((t - frame_t[i]) / (frame_t[i + 1] - frame_t[i]), 0.0, 1.0)
    w = w.reshape((1, -1) + (1,) * (x.ndim - 2))
    return (1 - w) * x[:, i] + w * x[:, i + 1]
