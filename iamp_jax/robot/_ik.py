"""Batched multi-seed inverse kinematics (damped least squares with joint limits).

Each seed runs ``iters`` Levenberg-Marquardt steps ``dq = J^T (J J^T + lambda^2 I)^-1 e``
on the flange position error (and, optionally, the orientation error ``0.5 sum_i
r_i x r_i*``), clipped to the joint limits after every step. Seeds are vmapped, the
iterations are a ``lax.scan``; the best seed per target is returned with its residual and a
success flag. Unreachable targets end with a large residual and ``success = False``; they
are never reported as solved.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ._robot import Robot

__all__ = ["IKResult", "ik"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class IKResult:
    q: jax.Array
    """(..., dof) best configuration per target, rad (inside the limits)."""
    position_error: jax.Array
    """(...,) flange position error, m."""
    rotation_error: jax.Array
    """(...,) flange orientation error, rad (0 when no orientation was asked)."""
    success: jax.Array
    """(...,) bool: errors within the tolerances."""


def _pose_error(robot, q, pos, rot, use_rot):
    F = robot.flange(q)
    e_p = pos - F[:3, 3]
    e_r = 0.5 * jnp.sum(jnp.cross(F[:3, :3].T, rot.T), axis=0)  # small-angle axis * angle
    return jnp.concatenate([e_p, jnp.where(use_rot, e_r, 0.0)])


def _angle(R, target):
    """Rotation angle (rad) from ``target`` (3, 3) to R (3, 3) (not for gradients)."""
    c = 0.5 * (jnp.trace(target.T @ R) - 1.0)
    return jnp.arccos(jnp.clip(c, -1.0, 1.0))


def _solve_one(robot: Robot, pos, rot, use_rot, seeds, iters, damping, tol, tol_rot):
    lo, hi = robot.q_limits[:, 0], robot.q_limits[:, 1]
    lo_f, hi_f = jnp.maximum(lo, -2 * jnp.pi), jnp.minimum(hi, 2 * jnp.pi)

    def err(q):
        return _pose_error(robot, q, pos, rot, use_rot)

    def step(q, _):
        e = err(q)
        J = -jax.jacfwd(err)(q)  # (6, dof): d(flange)/dq
        JJt = J @ J.T + damping**2 * jnp.eye(6, dtype=q.dtype)
        dq = J.T @ jnp.linalg.solve(JJt, e)
        return jnp.clip(q + dq, lo_f, hi_f), None

    q, _ = jax.lax.scan(jax.vmap(step), seeds, None, length=iters)
    e = jax.vmap(err)(q)
    ep = jnp.linalg.norm(e[:, :3], axis=1)
    # the true angle to the target orientation: the small-angle error above vanishes at
    # 180 degrees too, where the steps stall, so it must not judge success
    er = jnp.where(use_rot, jax.vmap(lambda x: _angle(robot.flange(x)[:3, :3], rot))(q), 0.0)
    # among seeds within the tolerances prefer the one nearest seed 0 (q_init)
    near = jnp.sum((q - seeds[0]) ** 2, axis=1)
    good = (ep <= tol) & (er <= tol_rot)
    score = jnp.where(good, near, jnp.inf)
    best = jnp.where(jnp.any(good), jnp.argmin(score), jnp.argmin(ep + 0.1 * er))
    return q[best], ep[best], er[best]


def ik(
    robot: Robot,
    position,
    rotation=None,
    *,
    n_seeds: int = 16,
    iters: int = 60,
    seed: int = 0,
    q_init=None,
    damping: float = 0.02,
    tol_position: float = 1e-3,
    tol_rotation: float = 1e-2,
) -> IKResult:
    """Flange IK for one or many targets.

    Args:
      robot: the arm.
      position: (3,) or (N, 3) target flange positions in the world, m.
      rotation: optional (3, 3) or (N, 3, 3) target flange orientations.
      n_seeds: seeds per target: ``q_init`` (default q = 0, clipped to the limits) and
        uniform random ones inside the limits.
      q_init: (dof,) preferred configuration: of the seeds that reach the target, the one
        ending nearest to it is returned.
      iters: damped least-squares steps.
      damping: lambda, m.
      tol_position: success tolerance on the position, m.
      tol_rotation: success tolerance on the orientation (the true angle), rad.

    Returns:
      IKResult with a leading N axis when ``position`` is (N, 3).

    Example:
      >>> import jax.numpy as jnp
      >>> from iamp_jax import robot
      >>> r = robot.iiwa14()
      >>> res = robot.ik(r, jnp.array([0.5, 0.1, 0.6]))
      >>> bool(res.success)
      True
    """
    pos = jnp.asarray(position, jnp.float32)
    single = pos.ndim == 1
    pos = pos.reshape(-1, 3)
    if pos.shape[-1] != 3 or not bool(jnp.all(jnp.isfinite(pos))):
        raise ValueError(f"position must be finite (3,) or (N, 3), got shape {pos.shape}.")
    use_rot = rotation is not None
    if use_rot and jnp.shape(rotation)[-2:] != (3, 3):
        raise ValueError(f"rotation must be (3, 3) or (N, 3, 3), got {jnp.shape(rotation)}.")
    rot = jnp.broadcast_to(
        jnp.eye(3, dtype=pos.dtype) if rotation is None else jnp.asarray(rotation, pos.dtype),
        (pos.shape[0], 3, 3),
    )
    lo, hi = robot.q_limits[:, 0], robot.q_limits[:, 1]
    lo_f, hi_f = jnp.maximum(lo, -jnp.pi), jnp.minimum(hi, jnp.pi)
    u = jax.random.uniform(jax.random.PRNGKey(seed), (n_seeds, robot.dof), pos.dtype)
    q0 = jnp.zeros(robot.dof) if q_init is None else jnp.asarray(q_init, pos.dtype)
    if q0.shape != (robot.dof,):
        raise ValueError(f"q_init must have shape ({robot.dof},), got {q0.shape}.")
    seeds = (lo_f + u * (hi_f - lo_f)).at[0].set(jnp.clip(q0, lo, hi))
    q, ep, er = _ik_batch(
        robot, pos, rot, use_rot, seeds, iters, damping, tol_position, tol_rotation
    )
    ok = (ep <= tol_position) & ((er <= tol_rotation) | (not use_rot))
    res = IKResult(q, ep, jnp.where(use_rot, er, 0.0), ok)
    return jax.tree_util.tree_map(lambda x: x[0], res) if single else res


@functools.partial(jax.jit, static_argnames=("use_rot", "iters"))
def _ik_batch(robot, pos, rot, use_rot, seeds, iters, damping, tol, tol_rot):
    return jax.vmap(
        lambda p, R: _solve_one(robot, p, R, use_rot, seeds, iters, damping, tol, tol_rot)
    )(pos, rot)
