"""Ready-made planning problems for the README, the tests and the benchmarks.

``crossing_problem``: the iiwa sweeps across a table while a forearm blocks it. The robot
moves its wrist from one side of the table to the other (joint 1 from -1 to +1 rad). A
person's forearm reaches in from +x and rests, with Gaussian uncertainty, on the straight
line's midpoint, so the straight line is infeasible and the planner must go over or around
the arm.

``random_problem``: a random query for any arm, with a moving, uncertain person near the
straight line (full covariances).
"""

from __future__ import annotations

import jax
import numpy as np

from ..robot import Robot, iiwa14
from ._human import HumanSpheres
from ._problem import CostWeights, PlannerConfig, PlanningProblem

__all__ = ["crossing_problem", "random_problem", "Q_LEFT", "Q_RIGHT"]

Q_LEFT = np.array([-1.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
Q_RIGHT = np.array([1.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


def crossing_problem(
    robot: Robot | None = None,
    *,
    n_waypoints: int = 24,
    duration: float = 3.0,
    delta: float = 0.95,
    sigma: float = 0.03,
    n_actions: int = 1,
    n_spheres: int = 5,
    seed: int = 0,
    weights: CostWeights | None = None,
) -> PlanningProblem:
    """The crossing problem.

    Args:
      robot: default the bundled iiwa14 (base at the origin, table top at z = 0).
      n_waypoints: waypoints of the trajectory.
      duration: duration of the trajectory, s.
      delta: confidence level.
      sigma: per-axis standard deviation of the forearm's sphere centres, m.
      n_actions: action hypotheses; hypothesis c shifts the forearm 8 cm along y per step
        away from the first (weights decrease geometrically), as a predictor would when
        unsure which object the person reaches for.
      n_spheres: spheres along the forearm (radius 6 cm).
      seed: random milestones.
    """
    robot = robot or iiwa14()
    line = np.linspace(Q_LEFT, Q_RIGHT, n_waypoints)
    q_mid = jax.numpy.asarray(line[n_waypoints // 2], np.float32)
    mid = np.asarray(robot.flange(q_mid))[:3, 3]
    hand = mid - np.array([0.0, 0.0, 0.08])
    # a tool on the flange (its spheres on the last link) hangs lower: keep the forearm
    # 4.9 cm below its lowest point, as it lies below the bare flange's wrist capsule
    tool = np.asarray(robot.sphere_link) == robot.n_links - 1
    if tool.any():
        S = np.asarray(robot.spheres(q_mid))[tool]
        hand[2] = min(hand[2], float(np.min(S[:, 2] - S[:, 3])) - 0.049)
    u = np.linspace(0.0, 1.0, n_spheres)[:, None]
    arm = hand + u * np.array([0.35, 0.0, -0.05])  # forearm from the hand towards the elbow
    w = 0.5 ** np.arange(n_actions)
    w = w / w.sum()
    means = np.stack([arm + [0.0, 0.08 * c, 0.0] for c in range(n_actions)])  # (A, H, 3)
    human = HumanSpheres(
        weights=w,
        means=np.broadcast_to(means[:, None], (n_actions, n_waypoints, n_spheres, 3)),
        covs=np.full((n_actions, n_waypoints, n_spheres, 3), sigma**2),
        radii=np.full(n_spheres, 0.06),
    )
    table_pose = np.eye(4)
    table_pose[:3, 3] = [0.45, 0.0, -0.01]  # top at z = 0
    table = (table_pose, [0.9, 0.9, 0.01])
    return PlanningProblem.create(
        robot,
        Q_LEFT,
        Q_RIGHT,
        n_waypoints=n_waypoints,
        duration=duration,
        human=human,
        delta=delta,
        boxes=[table],
        seed=seed,
        weights=weights,
    )


def _random_cov(rng, lo, hi):
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q @ np.diag(rng.uniform(lo, hi, 3) ** 2) @ Q.T


def random_problem(
    robot: Robot,
    seed: int = 0,
    *,
    n_waypoints: int = 8,
    duration: float = 2.0,
    n_actions: int = 2,
    n_spheres: int = 4,
    delta: float = 0.9,
    sigma: tuple[float, float] = (0.01, 0.05),
    radius: float = 0.05,
    max_tries: int = 500,
) -> PlanningProblem:
    """A random query with a moving, uncertain person near the straight line.

    Start and goal lie +-0.35 rad per joint around a random configuration in the middle
    half of the joint ranges. A column of ``n_spheres`` human spheres (8 cm apart) sits
    20-30 cm from a random robot sphere of the middle pose; each of the ``n_actions``
    hypotheses (Dirichlet weights) drifts by about 8 cm over the trajectory, with a full,
    randomly rotated covariance (per-axis std in ``sigma``) drawn afresh at every waypoint.
    Draws whose start or goal pose is itself unsafe (a human mean within 10 cm of contact,
    a body bound > 0.01, or self-collision) are redrawn, so a plan can exist. Used by the tests and
    ``bench/bench_safety.py``: nothing in it is tuned to the planner.
    """
    from ._verify import moving_index, verify

    rng = np.random.default_rng(seed)
    T, H = n_waypoints, n_spheres
    lo, hi = np.asarray(robot.q_limits, np.float64).T
    span = np.minimum(hi - lo, 2 * np.pi)
    check = PlannerConfig(n_waypoints=T, substeps=0)
    for _ in range(max_tries):
        mid_q = np.clip(0.5 * (lo + hi) + rng.uniform(-0.25, 0.25, robot.dof) * span, lo, hi)
        step = rng.uniform(-0.35, 0.35, robot.dof)
        q0, qg = np.clip(mid_q - step, lo, hi), np.clip(mid_q + step, lo, hi)
        mid = robot.spheres(jax.numpy.asarray(0.5 * (q0 + qg), np.float32))
        S = np.asarray(mid)[moving_index(robot)]
        u = rng.normal(size=3)
        reach = rng.uniform(0.2, 0.3) * u / np.linalg.norm(u)
        anchor = S[rng.integers(len(S) // 2, len(S)), :3] + reach
        w = rng.dirichlet(np.ones(n_actions))
        means = np.zeros((n_actions, T, H, 3))
        covs = np.zeros((n_actions, T, H, 3, 3))
        column = np.outer(np.arange(H), [0.0, 0.0, 0.08])
        for a in range(n_actions):
            start, drift = anchor + rng.normal(0, 0.04, 3), rng.normal(0, 0.08, 3)
            for t in range(T):
                means[a, t] = start + (t / (T - 1)) * drift + column
                for k in range(H):
                    covs[a, t, k] = _random_cov(rng, *sigma) + np.eye(3) * 1e-5
        human = HumanSpheres(weights=w, means=means, covs=covs, radii=np.full(H, radius))
        p = PlanningProblem.create(
            robot, q0, qg, n_waypoints=T, duration=duration, human=human, delta=delta,
            seed=int(rng.integers(1 << 30)),
        )  # fmt: skip
        gaps = []
        for x in (q0, qg):  # cheap pre-check on the means before the rigorous one
            E = np.asarray(robot.spheres(jax.numpy.asarray(x, np.float32)))[moving_index(robot)]
            d = np.linalg.norm(means[..., None, :] - E[:, :3], axis=-1) - E[:, 3] - radius
            gaps.append(d.min())
        if min(gaps) < 0.1:
            continue
        ends = [
            verify(jax.numpy.asarray(np.broadcast_to(x, (T, robot.dof))), p, check)
            for x in (q0, qg)
        ]
        if all(float(e.max_bound) <= 0.01 and float(e.self_clearance) >= 0 for e in ends):
            return p
    raise ValueError(f"no safe start and goal found in {max_tries} draws; try another seed.")
