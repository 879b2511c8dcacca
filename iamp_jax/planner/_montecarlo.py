"""Monte Carlo estimate of the whole-body collision probability of an executed motion.

The reference that every bound is checked against (tests, ``bench/bench_safety.py``). It
samples the same model that ``verify`` bounds: the robot moves by linear interpolation in
joint space between waypoints; each human sphere centre is Gaussian with its mean and
covariance interpolated linearly between waypoints; the action hypothesis is drawn with
probability ``p(c)``, and given it the sphere centres are drawn independently. A sample
collides when any robot sphere overlaps any human sphere.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._problem import PlanningProblem
from ._verify import moving_index

__all__ = ["monte_carlo_collision"]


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
        d2 = jnp.sum((x[:, None] - sph[None, :, None, :3]) ** 2, -1)  # (n, R, H)
        reach = (sph[None, :, None, 3] + radii) ** 2
        return jnp.mean(jnp.any(d2 <= reach, axis=(1, 2)))

    keys = jax.random.split(key, mu.shape[0])
    return jax.lax.map(one, (keys, mu, chol, spheres)) * jnp.sum(w)


def monte_carlo_collision(
    problem: PlanningProblem, trajectory, times, *, n_samples: int = 100_000, seed: int = 0
):
    """Sampled P(any robot sphere touches any human sphere) at the given times.

    Args:
      problem: the planning problem (robot, waypoint times, ``HumanSpheres``).
      trajectory: (T, dof) waypoints, executed by linear interpolation.
      times: (N,) query times within ``problem.times``, s.
      n_samples: samples per time.
      seed: random seed.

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

    mu, cov = lerp(h.means), lerp(h.full_covs())
    q = np.asarray(trajectory, np.float64)
    q = (1 - f[:, None]) * q[i] + f[:, None] * q[i + 1]
    spheres = jax.vmap(problem.robot.spheres)(jnp.asarray(q, jnp.float32))
    spheres = spheres[:, moving_index(problem.robot)]
    p = np.asarray(
        _any_hit(
            jax.random.PRNGKey(seed), jnp.asarray(h.weights, jnp.float32),
            jnp.asarray(mu, jnp.float32), jnp.asarray(np.linalg.cholesky(cov), jnp.float32),
            spheres, jnp.asarray(h.radii, jnp.float32), n=int(n_samples),
        ),
        np.float64,
    )  # fmt: skip
    return p, np.sqrt(np.maximum(p * (1 - p), 1.0 / n_samples) / n_samples)
