"""Rigorous bounds on how far collision spheres move along a joint-space segment.

The planner executes waypoints by linear interpolation in joint space, and checks the
motion at a finite set of points (docs/design.md §5.14). Between two check points every sphere
centre must be covered, so each sphere's radius is grown by a bound on how far its centre
can travel from the check point. This module derives and computes that bound.

**Lever arms.** Let sphere s sit on link l, and let joint j (revolute, axis through the
anchor point a_j) be an ancestor of l. Turning joint j by dq_j moves the centre c along a
circle about the axis, by at most ``|dq_j| d_sj`` with ``d_sj`` the distance from c to the
axis. That distance is at most ``||c - a_j||``, and by the triangle inequality along the
chain from link i (driven by j) to link l:

    ||c - a_j|| <= ||anchor_i|| + sum_{k on the path, k != i} step_k + ||c_local||,
    step_k = ||t_k|| + 2 ||anchor_k||,

where ``t_k`` is link k's fixed translation in its parent and the ``2 ||anchor_k||`` term
covers the shift of a joint rotating about an off-origin anchor. None of these depends on
q: ``L_sj`` (``lever_arms``) bounds ``d_sj`` over every configuration (0 when j does not
move s).

**Sweep bound.** Along the path ``q(tau) = q + tau dq``, ``|tau| <= 1``, the centre's speed is
at most ``sum_j |dq_j| d_sj(tau)``, so it moves at most ``sum_j |dq_j| max_tau d_sj(tau)``.
Turning joint j itself does not change ``d_sj``; only joints k after j on the chain move c
relative to j's axis, by at most ``sum_k |dq_k| L_sk``. Hence

    ||c(q + tau dq) - c(q)|| <= sum_j |dq_j| min(L_sj, d_sj(q) + sum_{k after j} |dq_k| L_sk),

with ``d_sj(q)`` the exact distance at q (from FK). The test compares it with dense
sampling of the segment.

**Prismatic joints.** A prismatic joint j translates its subtree along its unit axis, so
it moves every centre below it by exactly ``|dq_j|``: its column of ``L`` is 1 (m per m)
for the spheres it moves and its term in the sum is ``|dq_j|``, whatever the other joints
do. As a link k on the path from a revolute joint to a sphere, it lengthens the step by
its largest travel: ``step_k = ||t_k|| + max(|lower_k|, |upper_k|)``. And it shifts the
centre relative to an earlier revolute axis by at most ``|dq_k| L_sk = |dq_k|``, which the
drift term above already counts.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["lever_arms", "joint_axes", "sweep_bound", "after_matrix"]


def _driven_link(robot) -> list[int]:
    """Link index driven by each joint."""
    out = [-1] * robot.dof
    for i, j in enumerate(robot.joint_of):
        if j >= 0:
            out[j] = i
    return out


def _ancestors(robot, link: int) -> list[int]:
    """Links from ``link`` up to the root, inclusive."""
    out = []
    while link >= 0:
        out.append(link)
        link = robot.parents[link]
    return out


def after_matrix(robot) -> np.ndarray:
    """(dof, dof) static 0/1: ``[j, k] = 1`` when joint k's link descends strictly from
    joint j's link (k moves the subtree's points relative to j's axis)."""
    drive = _driven_link(robot)
    M = np.zeros((robot.dof, robot.dof), np.float32)
    for k in range(robot.dof):
        up = _ancestors(robot, drive[k])[1:]
        for j in range(robot.dof):
            if drive[j] in up:
                M[j, k] = 1.0
    return M


def lever_arms(robot) -> jnp.ndarray:
    """(S, dof) ``L_sj``: a configuration-independent bound on the distance from sphere s's
    centre to joint j's axis (0 when joint j does not move sphere s), m. For a prismatic
    joint j the entry is 1 (the centre moves by ``|dq_j|``, m per m).

    Computed from the robot's (traced) link transforms, anchors, prismatic travel and
    sphere offsets.
    """
    dtype = robot.local.dtype
    t_norm = jnp.linalg.norm(robot.local[:, :3, 3], axis=-1)  # (L,)
    a_norm = jnp.linalg.norm(robot.anchor, axis=-1)  # (L,)
    travel = jnp.max(jnp.abs(robot.q_limits), axis=1)  # (dof,) largest prismatic offset
    c_norm = jnp.linalg.norm(robot.sphere_local, axis=-1)  # (S,)
    if robot.dof == 0 or robot.n_spheres == 0:
        return jnp.zeros((robot.n_spheres, robot.dof), dtype)
    revolute, prismatic, path, drive = _lever_structure(robot)
    # step_k = ||t_k|| + (2 ||anchor_k|| for a revolute joint, its travel for a prismatic one)
    is_pri = np.array([j >= 0 and bool(robot.prismatic[j]) for j in robot.joint_of])
    travel_l = travel[np.maximum(np.asarray(robot.joint_of), 0)].astype(dtype)
    extra = jnp.where(is_pri, travel_l, 2.0 * a_norm) * (np.asarray(robot.joint_of) >= 0)
    step = t_norm + extra  # (L,) bound on ||p_k - p_parent(k)||
    total = c_norm[:, None] + a_norm[drive][None, :] + jnp.einsum("sjl,l->sj", path, step)
    return jnp.where(revolute, total, 0.0).astype(dtype) + prismatic.astype(dtype)


def _lever_structure(robot):
    """Static 0/1 structure of ``lever_arms``: ``revolute`` / ``prismatic`` (S, dof), which
    joints move which spheres; ``path`` (S, dof, L), the links strictly below joint j's link
    on the way up from sphere s's link; ``drive`` (dof,), the link each joint drives."""
    drive = _driven_link(robot)
    S, n, L = robot.n_spheres, robot.dof, len(robot.parents)
    revolute, prismatic = np.zeros((S, n), bool), np.zeros((S, n), bool)
    path = np.zeros((S, n, L), np.float32)
    for s, link in enumerate(robot.sphere_link):
        up = _ancestors(robot, int(link))
        for j in range(n):
            if drive[j] not in up:
                continue
            if robot.prismatic[j]:
                prismatic[s, j] = True
                continue
            revolute[s, j] = True
            path[s, j, up[: up.index(drive[j])]] = 1.0
    return revolute, prismatic, path, np.asarray(drive, np.int64)


def joint_axes(robot, frames):
    """World axis directions (dof, 3) and anchor points (dof, 3), m, from the frames of
    ``Robot._frames`` (per link (12,): the rotation column by column, then the origin).
    Rotations are sums of scaled columns: elementwise under vmap (XLA:CPU runs batched tiny
    dot products one matrix at a time)."""
    drive = _driven_link(robot)
    dtype = frames[0].dtype

    def rot(X, v):  # R v
        return X[0:3] * v[0] + X[3:6] * v[1] + X[6:9] * v[2]

    dirs, pts = [], []
    for j in range(robot.dof):
        X, i = frames[drive[j]], drive[j]
        dirs.append(rot(X, robot.axis[i].astype(dtype)))
        pts.append(X[9:12] + rot(X, robot.anchor[i].astype(dtype)))
    return jnp.stack(dirs), jnp.stack(pts)


def sweep_bound(robot, centres, axes, points, dq, levers=None):
    """(S,) bound on ``||c_s(q + tau dq) - c_s(q)||`` over ``|tau| <= 1`` (module docstring).

    Args:
      robot: the arm.
      centres: (S, 3) sphere centres at q, m.
      axes, points: (dof, 3) joint axes and anchor points at q (``joint_axes``).
      dq: (dof,) half-extent of the segment, rad (m for prismatic joints).
      levers: optional (S, dof) ``lever_arms(robot)`` (computed when None).
    """
    L = lever_arms(robot) if levers is None else levers
    adq = jnp.abs(dq)
    # coordinate by coordinate (S, dof) arrays: no minor axis of size 3 (kernels.sq_dist)
    rel = [centres[:, None, i] - points[None, :, i] for i in range(3)]
    ax = [axes[None, :, i] for i in range(3)]
    along = rel[0] * ax[0] + rel[1] * ax[1] + rel[2] * ax[2]
    perp2 = sum((r - along * a) ** 2 for r, a in zip(rel, ax))
    d = jnp.sqrt(perp2 + 1e-12)  # (S, dof) exact distance to each axis
    after = jnp.asarray(after_matrix(robot), L.dtype)  # (dof, dof)
    drift = (L * adq[None]) @ after.T  # (S, dof): sum_k after[j, k] |dq_k| L_sk
    arm = jnp.minimum(L, d + drift)
    arm = jnp.where(jnp.asarray(robot.prismatic)[None], L, arm)  # prismatic: |dq_j| x 1
    return jnp.sum(adq[None] * arm * (L > 0), axis=1)
