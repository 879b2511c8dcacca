"""Monte Carlo estimate of the whole-body collision probability of an executed motion.

The reference that every bound is checked against (tests, ``bench/bench_safety.py``). It
samples the same model that ``verify`` bounds: the robot moves by linear interpolation in
joint space between waypoints; each human sphere centre is Gaussian with its mean and
covariance interpolated linearly between waypoints; the action hypothesis is drawn with
probability ``p(c)``, and given it the sphere centres are drawn independently. A sample
collides when any robot sphere overlaps any human sphere.

With ``joints`` (a ``JointGaussians``, from ``planner.joint_gaussians``) it samples the
prediction's own, correlated model instead: the joints are drawn (independently, their
means and variances interpolated linearly between waypoints) and every sphere sits on its
segment, ``(1 - u) z_a + u z_b``, so the spheres of one segment move together. Each
sphere's marginal is the same Gaussian in both models; only the dependence differs, and
the union bound that ``verify`` certifies holds for either.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._problem import PlanningProblem
from ._verify import moving_index

__all__ = ["monte_carlo_collision"]


def _overlap_fraction(x, spheres, radii):
    """Fraction of the samples x (n, H, 3) of human sphere centres in which any robot
    sphere (R, 4) overlaps any human sphere (radii (H,))."""
    d2 = jnp.sum((x[:, None] - spheres[None, :, None, :3]) ** 2, -1)  # (n, R, H)
    reach = (spheres[None, :, None, 3] + radii) ** 2
    return jnp.mean(jnp.any(d2 <= reach, axis=(1, 2)))


@functools.partial(jax.jit, static_argnames="n")
def _any_hit(key, w, mu, chol, spheres, radii, n: int):
    """(N,) P(any overlap) at N times; w (A,), mu (N, A, H, 3), chol (N, A, H, 3, 3),
    spheres (N, R, 4), radii (H,)."""

    def one(args):
        k, m, c, sph = args
        ka, kz = jax.random.split(k)
        a = jax.random.choice(ka, w.shape[0], (n,), p=w / jnp.sum(w))
        z = jax.random.normal(kz, (n,) + m.shape[1:], m.dtype)
        x = m[a] + jnp.einsum("nhij,nhj->nhi", c[a], z)  # (n, H, 3)
        return _overlap_fraction(x, sph, radii)

    keys = jax.random.split(key, mu.shape[0])
    return jax.lax.map(one, (keys, mu, chol, spheres)) * jnp.sum(w)


@functools.partial(jax.jit, static_argnames="n")
def _any_hit_joints(key, w, mu, sd, ja, jb, u, spheres, radii, n: int):
    """(N,) P(any overlap) with correlated spheres; mu, sd (N, A, J, 3) joint means and
    standard deviations, ja, jb, u (H,) the spheres' segments and positions."""
    uu = u[:, None]

    def one(args):
        k, m, s, sph = args
        ka, kz = jax.random.split(k)
        a = jax.random.choice(ka, w.shape[0], (n,), p=w / jnp.sum(w))
        z = m[a] + s[a] * jax.random.normal(kz, (n,) + m.shape[1:], m.dtype)  # (n, J, 3)
        x = (1 - uu) * z[:, ja] + uu * z[:, jb]  # (n, H, 3)
        return _overlap_fraction(x, sph, radii)

    keys = jax.random.split(key, mu.shape[0])
    return jax.lax.map(one, (keys, mu, sd, spheres)) * jnp.sum(w)


def monte_carlo_collision(
    problem: PlanningProblem,
    trajectory,
    times,
    *,
    n_samples: int = 100_000,
    seed: int = 0,
    joints=None,
):
    """Sampled P(any robot sphere touches any human sphere) at the given times.

    Args:
      problem: the planning problem (robot, waypoint times, ``HumanSpheres``).
      trajectory: (T, dof) waypoints, executed by linear interpolation.
      times: (N,) query times within ``problem.times``, s.
      n_samples: samples per time.
      seed: random seed.
      joints: optional ``JointGaussians`` at the problem's waypoint times (the same
        body as ``problem.human``): sample the correlated model (module docstring).

    Returns:
      ``(p, se)``: (N,) estimates and their standard errors.
    """
    h = problem.human
    wt = np.asarray(problem.times, np.float64)
    ts = np.asarray(times, np.float64)
    if ts.ndim != 1 or np.any(ts < wt[0] - 1e-9) or np.any(ts > wt[-1] + 1e-9):
        raise ValueError("times must be (N,) within the problem's waypoint times.")
    i = np.clip(np.searchsorted(wt, ts, side="right") - 1, 0, len(wt) - 2)
    f = (ts - wt[i]) / (wt[i + 1] - wt[i])

    def lerp(x):  # (A, T, ...) -> (N, A, ...)
        x = np.moveaxis(np.asarray(x, np.float64), 1, 0)
        fb = f.reshape((-1,) + (1,) * (x.ndim - 1))
        return (1 - fb) * x[i] + fb * x[i + 1]

    q = np.asarray(trajectory, np.float64)
    q = (1 - f[:, None]) * q[i] + f[:, None] * q[i + 1]
    spheres = jax.vmap(problem.robot.spheres)(jnp.asarray(q, jnp.float32))
    spheres = spheres[:, moving_index(problem.robot)]
    if joints is not None:
        if tuple(np.shape(joints.means)[1:2]) != (len(wt),) or len(joints.u) != len(h.radii):
            raise ValueError(
                "joints must be the JointGaussians of problem.human: (A, T, J, 3) at the "
                f"problem's {len(wt)} waypoints, with its {len(h.radii)} spheres "
                "(planner.joint_gaussians(prediction, skeleton, times))."
            )
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        p = _any_hit_joints(
            jax.random.PRNGKey(seed), f32(joints.weights), f32(lerp(joints.means)),
            f32(np.sqrt(np.maximum(lerp(joints.vars), 0.0))), jnp.asarray(joints.joint_a),
            jnp.asarray(joints.joint_b), f32(joints.u), spheres, f32(joints.radii),
            n=int(n_samples),
        )  # fmt: skip
        p = np.asarray(p, np.float64)
        return p, np.sqrt(np.maximum(p * (1 - p), 1.0 / n_samples) / n_samples)
    mu, cov = lerp(h.means), lerp(h.full_covs())
    p = np.asarray(
        _any_hit(
            jax.random.PRNGKey(seed), jnp.asarray(h.weights, jnp.float32),
            jnp.asarray(mu, jnp.float32), jnp.asarray(np.linalg.cholesky(cov), jnp.float32),
            spheres, jnp.asarray(h.radii, jnp.float32), n=int(n_samples),
        ),
        np.float64,
    )  # fmt: skip
    return p, np.sqrt(np.maximum(p * (1 - p), 1.0 / n_samples) / n_samples)
