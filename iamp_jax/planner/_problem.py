"""Planner inputs and outputs: PlanningProblem (traced), PlannerConfig (static), PlanResult.

Everything that changes between control cycles (start, goal, delta, obstacles, cost
weights, the human prediction, the random key) lives in the ``PlanningProblem`` pytree, so a
change never recompiles ``plan`` (docs/design.md §5.10). Shapes (waypoints, starts, iterations,
the dynamic window) live in the hashable ``PlannerConfig``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..robot import Robot
from ._human import HumanSpheres

__all__ = [
    "CostWeights",
    "PlannerConfig",
    "PlanningProblem",
    "PlanResult",
    "OK",
    "INFEASIBLE",
    "INVALID_INPUT",
    "STATUS_NAMES",
    "no_human",
]

OK, INFEASIBLE, INVALID_INPUT = 0, 1, 2
STATUS_NAMES = ("ok", "infeasible", "invalid input")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CostWeights:
    """Weights of the cost terms (traced: changing them does not recompile).

    Defaults follow the authors' released code where it has one (velocity 10,
    acceleration 0.1 in their units; human 10), rescaled to our per-waypoint means.
    """

    acceleration: float | jax.Array = 1e-3
    """Squared joint accelerations (discrete eq. 12), per waypoint, (rad/s^2)^2."""
    velocity: float | jax.Array = 1e-2
    """Squared joint velocities (path length), (rad/s)^2."""
    limits: float | jax.Array = 100.0
    """Squared excess of |v| / v_max and |a| / a_max over ``PlannerConfig.limit_fraction``."""
    static: float | jax.Array = 1e3
    """Squared penetration of the static margin, m^2."""
    self_collision: float | jax.Array = 1e3
    """Squared penetration of the self-collision margin, m^2."""
    human: float | jax.Array = 10.0
    """Squared excess of the log collision bound over log(1 - delta)."""


_TUNED = (
    "learning_rate", "milestone_std", "limit_fraction", "human_log_margin", "static_margin",
    "self_margin", "stop_tol", "stop_every", "check_first_block",
)  # fmt: skip
_TUNED_DTYPES = {"stop_every": jnp.int32, "check_first_block": jnp.bool_}  # others float32


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PlannerTuning:
    """The planner's hyperparameters that need no new program, as traced leaves (optax's
    ``inject_hyperparams`` pattern): ``plan(problem, config, tuning=t)`` with a new ``t``
    runs the same compiled program, so a sweep compiles once. Each field means what the
    ``PlannerConfig`` field of the same name documents; ``plan`` without ``tuning`` uses
    the config's values. Build one with ``PlannerTuning.create(config, **overrides)``
    (float32 leaves; ``stop_every`` int32, ``check_first_block`` bool)."""

    learning_rate: jax.Array
    milestone_std: jax.Array
    limit_fraction: jax.Array
    human_log_margin: jax.Array
    static_margin: jax.Array
    self_margin: jax.Array
    stop_tol: jax.Array
    stop_every: jax.Array
    check_first_block: jax.Array

    @classmethod
    def create(cls, config: PlannerConfig | None = None, **overrides) -> PlannerTuning:
        """The config's values (default ``PlannerConfig()``), with ``overrides``."""
        config = config or PlannerConfig()
        unknown = set(overrides) - set(_TUNED)
        if unknown:
            raise ValueError(f"unknown tuning fields {sorted(unknown)}; choose from {_TUNED}.")
        vals = {k: overrides.get(k, getattr(config, k)) for k in _TUNED}
        concrete = {k: v for k, v in vals.items() if not isinstance(v, jax.core.Tracer)}
        for k, v in concrete.items():
            if not np.all(np.isfinite(np.asarray(v, float))):
                raise ValueError(f"tuning {k} must be finite, got {v}.")
        checks = {
            "stop_tol": (lambda v: np.all(np.asarray(v) >= 0), ">= 0"),
            "stop_every": (_is_int_at_least_0, "0 (off) or a positive int"),
            "check_first_block": (lambda v: np.asarray(v).dtype == bool, "True or False"),
        }
        for k, (ok, what) in checks.items():
            if k in concrete and not ok(concrete[k]):
                raise ValueError(
                    f"tuning {k} must be {what} (as PlannerConfig's), got {vals[k]!r}."
                )
        return cls(
            **{k: jnp.asarray(v, _TUNED_DTYPES.get(k, jnp.float32)) for k, v in vals.items()}
        )


def _is_int_at_least_0(v) -> bool:
    a = np.asarray(v)
    return a.dtype != bool and np.issubdtype(a.dtype, np.integer) and bool(np.all(a >= 0))


@dataclass(frozen=True)
class PlannerConfig:
    """Static planner settings: one compiled program per distinct config."""

    n_waypoints: int = 24
    """Trajectory points including start and goal."""
    n_starts: int = 6
    """Initial trajectories (Theorem 2): the straight line plus random milestones
    (default 6; docs/benchmarks.md, "Why the defaults")."""
    n_iters: int = 40
    """The most iterations (early stopping, ``stop_every``, usually ends sooner)."""
    learning_rate: float = 0.05
    """Adam's step (default 0.05): in the smoothness coordinates with ``covariant`` (the
    default), on joint angles (rad) without."""
    lr_decay: float = 0.05
    """Final learning rate as a fraction of ``learning_rate`` (cosine decay over the
    iterations; 1: constant). Adam's steps stay near the learning rate to the end, so at
    waypoint spacings of 0.1 s or less a constant rate leaves accelerations of order
    lr / dt^2; decaying it lets the last iterations settle inside tight limits."""
    covariant: bool = True
    """Take Adam's steps in the coordinates of the smoothness metric (CHOMP's covariant
    update): the interior waypoints are x0 + B z, optimised over z, with B = A^-1 (A the
    metric of the finite-difference accelerations on the problem's time grid,
    ``smoothing_basis``), so that a step moves smooth bumps instead of single waypoints.
    Plain Adam moves every waypoint by about the learning rate whatever its gradient,
    which leaves zig-zags of order lr / dt^2 in the accelerations."""
    stop_every: int = 5
    """Early stopping (0: off, run all ``n_iters``). Otherwise the iterations run in
    blocks of this many (the last one partial if ``n_iters`` is not a multiple). After a
    block in which the cheapest start's cost fell by less than ``stop_tol`` (relative),
    and after the first block (``check_first_block``), every start is verified, and the
    optimisation stops if one is feasible; otherwise it goes on.
    ``n_iters`` is the most it runs; ``PlanResult.iterations`` says how many ran. Traced
    in ``PlannerTuning``: a new value does not recompile."""
    check_first_block: bool = True
    """With ``stop_every``, also verify the starts after the first block, whose cost has
    no earlier value to settle against, and stop there if one is feasible (default
    True). False: the first check waits for the cost to settle. Traced in
    ``PlannerTuning``, as ``stop_every`` is."""
    stop_tol: float = 0.02
    """Relative decrease of the cheapest start's cost over a block that counts as
    converged (``stop_every``; traced in ``PlannerTuning``)."""
    window: tuple[int, int] | None = None
    """Waypoints [a, b) covered by the dynamic (human) cost; None: all of them."""
    milestone_std: float = 0.6
    """Spread of the random milestones around the straight line's midpoint, rad."""
    static_margin: float = 0.02
    """Clearance the static cost asks for, m (feasibility needs only >= 0)."""
    self_margin: float = 0.01
    limit_fraction: float = 0.9
    """The cost keeps |v| and |a| below this fraction of their limits."""
    human_log_margin: float = 0.7
    """The cost aims at bound <= (1 - delta) exp(-margin); feasibility needs <= 1 - delta."""
    active_pairs: int = 8
    """Robot-human sphere pairs per waypoint whose exact bound is optimised (the rest are
    screened by a cheap upper bound, docs/design.md §5.2 kept rigorous in ``verify``)."""
    reselect_every: int = 10
    """Iterations between re-selections of the active pairs."""
    bound_iters: int = 3
    """Newton iterations in the optimised bound (a valid, slightly larger bound)."""
    verify_iters: int = 8
    """Newton iterations in the feasibility check."""
    risk: str = "body"
    """What status ok bounds (docs/design.md §5.7). "body": at every checked time, the union
    bound over all robot-sphere x human-sphere pairs of P(any pair touches), each action
    hypothesis clipped at its weight, is <= 1 - delta. "pair": the paper's eq. 7, the
    largest single-pair mixture bound is <= 1 - delta (kept to reproduce its tables)."""
    bound: str = "grid"
    """Per-pair bound: "grid", the minimum of eq. 11's volume bound and the anchored grid
    bound (``kernels.sphere_grid_bound``: eigen-aligned columns placed where the ball's
    probability sits, never above the box bound); "min", the minimum of eq. 11 and the
    eigen-aligned box bound (docs/design.md §5.13); or "volume" (eq. 11 alone). Default
    "grid"; how tight each is: docs/grid-bound.md."""
    grid_cells: int = 8
    """Columns per lateral axis of the grid bound in ``verify`` (k^2 per pair)."""
    cost_grid_cells: int = 4
    """The same in the optimised cost (a looser, cheaper bound; feasibility is decided by
    ``verify``'s)."""
    substeps: int = 4
    """Check points per waypoint interval in ``verify`` (continuous time, docs/design.md §5.14):
    each sub-interval is checked at its midpoint with every sphere grown to cover its
    whole sub-interval. 0 checks the waypoints only (not rigorous between them)."""
    verify_pairs: int = 16
    """Pairs per check point whose exact bound ``verify`` computes; every other pair enters
    through its rigorous screened value."""
    refine_starts: int = 2
    """With ``bound="grid"``: how many starts the plan's final check gives the full grid
    bound (``grid_cells``). Every start is first checked with one column per pair (the box
    bound, a rigorous upper bound on the grid bound), then the ``refine_starts`` cheapest
    starts that meet every other check (limits, clearances) are checked with the full grid
    bound, which replaces their first check (``verify_starts``). 0: every start gets the
    full bound. Under ``shard_starts`` the count is per device."""
    shard_starts: bool = True
    """With several devices (and n_starts divisible by their number) the starts are
    sharded over them with ``jax.shard_map`` (docs/design.md §5.11). On a CPU host, expose the
    cores as devices with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``."""

    def __post_init__(self):
        if self.n_waypoints < 3:
            raise ValueError(f"n_waypoints must be >= 3, got {self.n_waypoints}.")
        if self.n_starts < 1 or self.n_iters < 0:
            raise ValueError("n_starts must be >= 1 and n_iters >= 0.")
        if not isinstance(self.covariant, bool):
            raise ValueError(f"covariant must be True or False, got {self.covariant!r}.")
        if not isinstance(self.stop_every, int) or self.stop_every < 0:
            raise ValueError(
                f"stop_every must be 0 (off) or a positive int, got {self.stop_every!r}."
            )
        if not isinstance(self.check_first_block, bool):
            raise ValueError(
                f"check_first_block must be True or False, got {self.check_first_block!r}."
            )
        if not self.stop_tol >= 0.0:
            raise ValueError(f"stop_tol must be >= 0, got {self.stop_tol}.")
        if not 0.0 < self.lr_decay <= 1.0:
            raise ValueError(f"lr_decay must lie in (0, 1], got {self.lr_decay}.")
        if self.risk not in ("body", "pair"):
            raise ValueError(f"risk must be 'body' or 'pair', got {self.risk!r}.")
        if self.bound not in ("grid", "min", "volume"):
            raise ValueError(f"bound must be 'grid', 'min' or 'volume', got {self.bound!r}.")
        for name in ("grid_cells", "cost_grid_cells"):
            k = getattr(self, name)
            if isinstance(k, bool) or not isinstance(k, int) or k < 1:
                raise ValueError(f"{name} must be a positive int, got {k!r}.")
        if (
            isinstance(self.refine_starts, bool)
            or not isinstance(self.refine_starts, int)
            or self.refine_starts < 0
        ):
            raise ValueError(
                f"refine_starts must be an int >= 0 (0: the full bound for every start), got "
                f"{self.refine_starts!r}."
            )
        if self.substeps < 0 or self.verify_pairs < 1 or self.active_pairs < 1:
            raise ValueError("substeps must be >= 0 and verify_pairs, active_pairs >= 1.")
        if self.window is not None:
            a, b = self.window
            if not 0 <= a < b <= self.n_waypoints:
                raise ValueError(
                    f"window {self.window} must satisfy 0 <= a < b <= n_waypoints "
                    f"({self.n_waypoints})."
                )

    @property
    def window_slice(self) -> slice:
        return slice(*(self.window or (0, self.n_waypoints)))

    @property
    def n_checks(self) -> int:
        """Check points of ``verify``: (T - 1) * substeps midpoints, or the T waypoints."""
        T = self.n_waypoints
        return (T - 1) * self.substeps if self.substeps else T

    def check_window(self) -> np.ndarray:
        """Indices of the check points whose human bound is checked (the dynamic window:
        waypoints [a, b), or the sub-steps of the intervals that start at them)."""
        a, b = self.window or (0, self.n_waypoints)
        if not self.substeps:
            return np.arange(a, b)
        last = min(b, self.n_waypoints - 1)
        return np.arange(a * self.substeps, max(last, a) * self.substeps)


def no_human(n_waypoints: int) -> HumanSpheres:
    """A weight-0 placeholder for problems without a person."""
    return HumanSpheres(
        weights=jnp.zeros(1),
        means=jnp.full((1, n_waypoints, 1, 3), 1e3),
        covs=jnp.ones((1, n_waypoints, 1, 3)),
        radii=jnp.full((1,), 0.1),
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PlanningProblem:
    """One planning query. Every field is traced. Build it with ``PlanningProblem.create``."""

    robot: Robot
    q_start: jax.Array
    """(dof,) start configuration, rad (exact first waypoint)."""
    qd_start: jax.Array
    """(dof,) start velocity, rad/s."""
    q_goal: jax.Array
    """(dof,) goal configuration, rad (exact last waypoint)."""
    times: jax.Array
    """(T,) increasing waypoint times, s."""
    obstacle_spheres: jax.Array
    """(O, 4) static spheres: centre (m), radius (m)."""
    box_poses: jax.Array
    """(B, 4, 4) static box poses in the world."""
    box_half: jax.Array
    """(B, 3) box half extents, m."""
    human: HumanSpheres
    """Human sphere Gaussians at the T waypoints."""
    delta: jax.Array
    """() confidence level: the collision probability must stay <= 1 - delta."""
    weights: CostWeights
    key: jax.Array
    """PRNG key for the random milestones."""
    warm: jax.Array
    """(T, dof) previous solution to warm-start from (used when ``use_warm``)."""
    use_warm: jax.Array
    """() bool: replace random start 1 by ``warm``."""

    @classmethod
    def create(
        cls,
        robot: Robot,
        q_start,
        q_goal,
        *,
        duration: float = 2.3,
        n_waypoints: int = 24,
        times=None,
        qd_start=None,
        obstacle_spheres=None,
        boxes=None,
        human: HumanSpheres | None = None,
        delta: float = 0.95,
        weights: CostWeights | None = None,
        seed: int = 0,
        warm=None,
    ) -> PlanningProblem:
        """Validate and assemble a problem (raises ValueError with what to fix).

        Args:
          robot: the arm.
          q_start: (dof,) start configuration inside the joint limits, rad.
          q_goal: (dof,) goal configuration inside the joint limits, rad.
          duration: trajectory duration when ``times`` is not given, s.
          n_waypoints: T, when ``times`` is not given (must match ``PlannerConfig``).
          times: (T,) increasing waypoint times, s.
          qd_start: (dof,) start velocity (default 0).
          obstacle_spheres: (O, 4) static spheres.
          boxes: sequence of ``(pose (4, 4), half_extents (3,))`` static boxes.
          human: ``HumanSpheres`` at the T waypoints (default: no person).
          delta: confidence in (0, 1).
          weights: ``CostWeights``.
          seed: random milestones.
          warm: optional (T, dof) previous trajectory.
        """
        dof = robot.dof
        lim = np.asarray(robot.q_limits, np.float64)

        def config(x, what):
            x = np.asarray(x, np.float64)
            if x.shape != (dof,):
                raise ValueError(
                    f"{what} must have shape ({dof},) for {robot.name}, got {x.shape}."
                )
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{what} contains NaN or inf: {x}.")
            return x

        q_start, q_goal = config(q_start, "q_start"), config(q_goal, "q_goal")
        for what, x in (("q_start", q_start), ("q_goal", q_goal)):
            # the tolerance of ``verify``'s limit check: a start state on a verified plan
            bad = np.flatnonzero((x < lim[:, 0] - 1e-5) | (x > lim[:, 1] + 1e-5))
            if bad.size:
                j = int(bad[0])
                raise ValueError(
                    f"{what} joint {robot.joint_names[j]!r} = {x[j]:.4f} rad is outside its "
                    f"limits [{lim[j, 0]:.4f}, {lim[j, 1]:.4f}]; the goal is unreachable."
                )
        qd = np.zeros(dof) if qd_start is None else config(qd_start, "qd_start")
        if times is None:
            times = np.linspace(0.0, float(duration), n_waypoints)
        times = np.asarray(times, np.float64)
        if times.ndim != 1 or len(times) < 3 or not np.all(np.diff(times) > 0):
            raise ValueError("times must be (T,) strictly increasing with T >= 3.")
        T = len(times)
        if not 0.0 < float(delta) < 1.0:
            raise ValueError(f"delta must lie in (0, 1), got {delta}.")
        O = np.zeros((0, 4)) if obstacle_spheres is None else np.asarray(obstacle_spheres, float)
        if O.ndim != 2 or O.shape[1] != 4 or not np.all(np.isfinite(O)) or np.any(O[:, 3] < 0):
            raise ValueError("obstacle_spheres must be (O, 4) finite centres and radii >= 0.")
        poses = np.asarray([np.asarray(p, float) for p, _ in (boxes or [])]).reshape(-1, 4, 4)
        half = np.asarray([np.asarray(h, float) for _, h in (boxes or [])]).reshape(-1, 3)
        if not (np.all(np.isfinite(poses)) and np.all(half > 0)):
            raise ValueError("boxes need finite (4, 4) poses and positive half extents.")
        human = no_human(T) if human is None else human
        _check_human(human, T)
        warm_arr = np.zeros((T, dof)) if warm is None else np.asarray(warm, float)
        if warm_arr.shape != (T, dof) or not np.all(np.isfinite(warm_arr)):
            raise ValueError(f"warm must be a finite ({T}, {dof}) trajectory.")
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        return cls(
            robot=robot,
            q_start=f32(q_start),
            qd_start=f32(qd),
            q_goal=f32(q_goal),
            times=f32(times),
            obstacle_spheres=f32(O),
            box_poses=f32(poses),
            box_half=f32(half),
            human=jax.tree_util.tree_map(f32, human),
            delta=f32(delta),
            weights=jax.tree_util.tree_map(f32, weights or CostWeights()),
            key=jax.random.PRNGKey(seed),
            warm=f32(warm_arr),
            use_warm=jnp.asarray(warm is not None),
        )

    def replace(self, **changes) -> PlanningProblem:
        """A copy with fields replaced, each leaf cast to the existing leaf's dtype, so the
        new problem hits the same compiled ``plan``. No validation: out-of-range values
        give status INVALID_INPUT at plan time."""
        cast = {}
        for k, v in changes.items():
            old = getattr(self, k)
            if k == "robot":
                cast[k] = v
                continue
            cast[k] = jax.tree_util.tree_map(lambda o, n: jnp.asarray(n, o.dtype), old, v)
        return dataclasses.replace(self, **cast)


def _check_human(h: HumanSpheres, T: int):
    means, covs = np.asarray(h.means), np.asarray(h.covs)
    w, radii = np.asarray(h.weights), np.asarray(h.radii)
    A = w.shape[0]
    if means.ndim != 4 or means.shape[:2] != (A, T) or means.shape[-1] != 3:
        raise ValueError(f"human means must be (A={A}, T={T}, H, 3), got {means.shape}.")
    H = means.shape[2]
    if covs.shape not in ((A, T, H, 3), (A, T, H, 3, 3)):
        raise ValueError(f"human covs must be ({A}, {T}, {H}, 3[, 3]), got {covs.shape}.")
    if radii.shape != (H,):
        raise ValueError(f"human radii must be ({H},), got {radii.shape}.")
    for name, x in (("weights", w), ("means", means), ("covs", covs), ("radii", radii)):
        if not np.all(np.isfinite(x)):
            raise ValueError(f"human {name} contain NaN or inf.")
    if np.any(w < 0) or w.sum() > 1 + 1e-4:
        raise ValueError("human weights must be >= 0 and sum to <= 1.")
    if covs.ndim == 4:
        spd = np.all(covs > 0)
    else:
        sym = np.allclose(covs, np.swapaxes(covs, -1, -2), atol=1e-9)
        spd = sym and np.all(np.linalg.eigvalsh(covs.reshape(-1, 3, 3)) > 0)
    if not spd:
        raise ValueError(
            "human covariances must be symmetric positive definite; add a small jitter "
            "(e.g. 1e-6 m^2 on the diagonal) to singular ones."
        )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PlanResult:
    """What ``plan`` returns. ``status``: 0 ok, 1 infeasible, 2 invalid input."""

    trajectory: jax.Array
    """(T, dof) joint angles of the chosen start, rad (the start pose held if invalid)."""
    times: jax.Array
    """(T,) waypoint times, s."""
    status: jax.Array
    """() int: OK, INFEASIBLE or INVALID_INPUT."""
    max_bound: jax.Array
    """() largest collision-probability bound over the dynamic window (``risk``: the
    whole body or the worst pair), over the whole executed motion."""
    bound: jax.Array
    """(T,) per waypoint, the largest check-point bound of the intervals touching it (0
    outside the window)."""
    bound_checks: jax.Array
    """(N,) the bound at each of ``verify``'s check points (``PlannerConfig.n_checks``)."""
    clearance: jax.Array
    """() minimum static clearance, m (inf without obstacles)."""
    self_clearance: jax.Array
    """() minimum self-collision distance, m."""
    cost: jax.Array
    """() total cost of the chosen start."""
    costs: jax.Array
    """(n_starts,) final cost per start, its human terms at the pairs the next iteration
    would use (re-selected there when ``PlannerConfig.reselect_every`` says so): the value
    of the ``value_and_grad`` that ended the optimisation."""
    feasible: jax.Array
    """(n_starts,) bool per start."""
    best: jax.Array
    """() index of the chosen start."""
    iterations: jax.Array | None = None
    """() int iterations run (fewer than ``n_iters`` when ``stop_every`` stopped early;
    with starts sharded over devices, the most any shard ran)."""

    @property
    def ok(self) -> bool:
        return int(self.status) == OK

    @property
    def status_name(self) -> str:
        return STATUS_NAMES[int(self.status)]

    def to_joint_trajectory(
        self, robot, start_velocity=None, start_acceleration=None, frame_id: str = ""
    ):
        """The plan as the fields of ROS ``trajectory_msgs/msg/JointTrajectory``
        (``ros.JointTrajectory.from_plan``): per waypoint the positions, and the velocities
        and accelerations of the executed quintic spline (from rest unless given), with
        ``time_from_start`` since the first waypoint.

        Args:
          robot: the ``robot.Robot`` planned for (its ``joint_names``).
          start_velocity: (dof,) rad/s at the first waypoint (default 0).
          start_acceleration: (dof,) rad/s^2 at the first waypoint (default 0).
          frame_id: the header's frame.
        """
        from ..ros import JointTrajectory

        return JointTrajectory.from_plan(
            self, robot, start_velocity, start_acceleration, frame_id=frame_id
        )
