"""Human body spheres with Gaussian centres from a prediction (paper eqs. 8-9).

A body sphere between joints a and b at interpolation u has centre
``c = (1 - u) z_a + u z_b``. With independent per-channel Gaussians (docs/design.md §5.6) its
covariance is ``(1 - u)^2 S_a + u^2 S_b``, diagonal; full (3, 3) covariances are accepted
by every consumer. Predicted frames are resampled linearly to the planner's waypoint times
(``HumanPrediction.at``); past the horizon the mean holds and the variance grows by the
prediction's growth model. The spheres of each segment cover its capsule
(``Skeleton.sphere_weights``, the chain rule of the robot capsules).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["HumanSpheres", "JointGaussians", "human_spheres", "joint_gaussians", "static_human"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class HumanSpheres:
    """Gaussian-centred human spheres for A action hypotheses at T waypoints."""

    weights: jax.Array
    """(A,) action probabilities p(c | F, p), summing to <= 1."""
    means: jax.Array
    """(A, T, H, 3) sphere centre means, m."""
    covs: jax.Array
    """(A, T, H, 3) diagonal variances or (A, T, H, 3, 3) covariances, m^2."""
    radii: jax.Array
    """(H,) sphere radii, m."""

    @property
    def n_actions(self) -> int:
        return self.weights.shape[0]

    def full_covs(self) -> jax.Array:
        """(A, T, H, 3, 3) covariances: diagonal ones expanded. The rank of ``covs``
        relative to ``means`` says which form it is (H = 3 would be ambiguous otherwise)."""
        c = jnp.asarray(self.covs)
        if c.ndim == jnp.ndim(self.means):
            return c[..., None] * jnp.eye(3, dtype=c.dtype)
        return c


@dataclass(frozen=True)
class JointGaussians:
    """The prediction's own model of the body at T waypoints: independent Gaussian joints,
    and every body sphere on the segment between two of them, ``c = (1 - u) z_a + u z_b``
    (eqs. 8-9). Spheres of one segment share their joints, so they move together;
    ``spheres()`` gives each sphere's marginal Gaussian, the model the planner bounds
    (its union bound holds whatever the dependence). ``monte_carlo_collision(...,
    joints=)`` samples this correlated model."""

    weights: jax.Array
    """(A,) action probabilities."""
    means: jax.Array
    """(A, T, J, 3) joint means, m."""
    vars: jax.Array
    """(A, T, J, 3) per-channel joint variances, m^2."""
    joint_a: np.ndarray
    """(H,) first joint of each sphere's segment."""
    joint_b: np.ndarray
    """(H,) second joint."""
    u: np.ndarray
    """(H,) position along the segment, in [0, 1]."""
    radii: jax.Array
    """(H,) sphere radii, m."""

    def spheres(self) -> HumanSpheres:
        """Each sphere's marginal Gaussian: mean ``(1 - u) m_a + u m_b``, variance
        ``(1 - u)^2 v_a + u^2 v_b`` (the joints are independent)."""
        u = jnp.asarray(self.u, self.means.dtype)[:, None]
        m, v, ja, jb = self.means, self.vars, self.joint_a, self.joint_b
        return HumanSpheres(
            weights=self.weights,
            means=(1 - u) * m[:, :, ja] + u * m[:, :, jb],
            covs=(1 - u) ** 2 * v[:, :, ja] + u**2 * v[:, :, jb],
            radii=self.radii,
        )


def joint_gaussians(prediction, skeleton, times, *, current=None) -> JointGaussians:
    """The joints' Gaussians at the waypoint times, with the body spheres' placement.

    Arguments, validation and the handling of times before the first frame and past the
    horizon: as ``human_spheres`` (which is ``joint_gaussians(...).spheres()``).
    """
    mean, var = jnp.asarray(prediction.mean), jnp.asarray(prediction.var)
    if mean.ndim != 4 or mean.shape[-1] != 3 or var.shape != mean.shape:
        raise ValueError(f"prediction mean/var must be (A, n_f, J, 3), got {mean.shape}.")
    if mean.shape[2] != skeleton.n_joints:
        raise ValueError(
            f"prediction has {mean.shape[2]} joints but skeleton {skeleton.name} has "
            f"{skeleton.n_joints}; use the skeleton the predictor was trained on."
        )
    t_np = np.asarray(times) if not isinstance(times, jax.core.Tracer) else None
    if t_np is not None and (t_np.ndim != 1 or not np.all(np.isfinite(t_np))):
        raise ValueError(f"times must be a finite (T,) array of seconds, got shape {t_np.shape}.")
    if current is not None and jnp.shape(current) != mean.shape[2:]:
        raise ValueError(f"current must be the ({mean.shape[2]}, 3) current pose.")
    m, v = prediction.at(times, current=current)  # (A, T, J, 3)
    ja, jb, u, radius = (np.asarray(x) for x in skeleton.sphere_weights())
    return JointGaussians(
        weights=jnp.asarray(prediction.action_proba, mean.dtype),
        means=m,
        vars=v,
        joint_a=ja,
        joint_b=jb,
        u=u.astype(np.float64),
        radii=jnp.asarray(radius, mean.dtype),
    )


def human_spheres(prediction, skeleton, times, *, current=None) -> HumanSpheres:
    """Sphere Gaussians along the body segments, at the waypoint times.

    Args:
      prediction: a ``HumanPrediction`` (mean / var (A, n_f, J, 3), frame spacing ``dt``,
        frame k predicted at ``(k + 1) dt`` after now).
      skeleton: the ``Skeleton`` whose segments and radii define the body spheres.
      times: (T,) waypoint times relative to now, s. Past the horizon ``n_f dt`` the mean
        holds the last predicted frame and the variance grows as
        ``var_{n_f} + D(t - n_f dt)`` (the prediction's growth model; it holds when the
        prediction has none).
      current: optional (J, 3) current pose (e.g. ``prediction.anchor``) used for times in
        ``[0, dt)``. Its variance is the prediction's sensing variance inflated by the
        anchor age (``HumanPrediction.current_var``), or the first frame's variance when
        the prediction carries no sensing model. Without it those times take the first
        predicted frame.

    Returns:
      ``HumanSpheres`` with weights ``prediction.action_proba`` (summing to 1 for the
      predictor's output: unseen actions are broad catch-all hypotheses).
    """
    return joint_gaussians(prediction, skeleton, times, current=current).spheres()


def static_human(centres, sigma, radii, n_times: int) -> HumanSpheres:
    """One hypothesis of spheres held still with isotropic uncertainty (for tests, demos).

    Args:
      centres: (H, 3) sphere centre means, m.
      sigma: () or (H,) standard deviation per axis, m.
      radii: (H,) or () radii, m.
      n_times: T waypoints.
    """
    c = jnp.asarray(centres, jnp.float32)
    H = c.shape[0]
    s2 = jnp.broadcast_to(jnp.asarray(sigma, c.dtype) ** 2, (H,))
    return HumanSpheres(
        weights=jnp.ones(1, c.dtype),
        means=jnp.broadcast_to(c, (1, n_times, H, 3)),
        covs=jnp.broadcast_to(s2[:, None], (1, n_times, H, 3)),
        radii=jnp.broadcast_to(jnp.asarray(radii, c.dtype), (H,)),
    )
