"""The closed loop's state machine: the robot's phases (``Move``, ``Dwell``), the query of a
move to plan (``MoveQuery``), what an episode carries from step to step (``LoopState``) and
what stays fixed over it (``LoopContext``). The stages that advance the state are
``_stages``; ``_loop`` runs them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..human import KINECT_UPPER_10
from ._measure import _Tally
from ._person import KinectSensor, SimulatedPerson
from ._records import Delivery, Fetch, StepRecord
from ._track import Track
from ._workspace import Workspace

if TYPE_CHECKING:
    from ._loop import LoopConfig
    from ._scene import Scene

__all__ = ["Move", "Dwell", "Phase", "MoveQuery", "LoopState", "LoopContext"]


@dataclass(slots=True)
class Move:
    """A phase of the robot's task: move to ``goal``. The loop sets its timing as it plans."""

    goal: np.ndarray
    """(dof,) joint angles to reach, rad."""
    obj: int | None
    """The object fetched (None: going home)."""
    what: str
    """"pick", "place" or "home"."""
    start: float = float("nan")
    """When the move starts, s."""
    end: float = float("nan")
    """When it arrives (moved later by replanning and braking), s."""
    planned: bool = False
    """Whether a plan of it has been committed."""


@dataclass(slots=True)
class Dwell:
    """A phase of the robot's task: hold the pose for ``s`` (grasp or release)."""

    s: float
    """How long, s."""
    obj: int
    """The object grasped or released."""
    what: str
    """"grasp" or "release"."""
    until: float = float("nan")
    """When it ends (set as it starts; cut short by a failed re-check), s."""


class MoveQuery(NamedTuple):
    """A move to plan, or to re-check, from the robot's state at its start."""

    start: float
    """When the move starts, s."""
    q: np.ndarray
    """(dof,) joint angles then, rad."""
    qd: np.ndarray
    """(dof,) joint velocities then, rad / s."""
    goal: np.ndarray
    """(dof,) where it ends, rad."""
    objects: np.ndarray
    """(n_objects, 3) object positions given to the predictor, m."""
    frame: int
    """The last sensed frame the prediction uses."""
    seed: int
    """The planner's seed (the step's index)."""


Phase = Move | Dwell
"""What the robot does: the queue of a fetch is Move, Dwell, Move, Dwell."""


@dataclass(slots=True)
class LoopState:
    """What an episode carries from one step to the next (the stages of ``_stages`` update
    it in place). Object ids are the task's (``Workspace.task.ids``)."""

    track: Track
    """The committed motion (the controller's reference); plans start from it."""
    t: float = 0.0
    """Start of the current step, s."""
    obs_buf: list[np.ndarray] = field(default_factory=list)
    """Per sensed frame so far, the (J, 3) sensed joint positions, m (``KinectSensor``)."""
    valid_buf: list[np.ndarray] = field(default_factory=list)
    """Per sensed frame so far, the (J,) joints tracked in it."""
    k_sensed: int = -1
    """Index of the last sensed frame (-1: none yet); frame k is sensed at (k + 1) / fps."""
    released: dict[int, np.ndarray] = field(default_factory=dict)
    """Object id -> (3,) flange position at its release, m."""
    delivered: set[int] = field(default_factory=set)
    """Objects released whose gripper has moved ``clear_m`` away (or the arm parked)."""
    handover: dict[int, Delivery] = field(default_factory=dict)
    """Object id -> its ``Delivery`` (``Episode.deliveries``), from its release on."""
    fetched: list[int] = field(default_factory=list)
    """Objects whose fetch ended (released), in order."""
    attached: int | None = None
    """The object in the gripper (None: none)."""
    events: list[tuple[float, str, int]] = field(default_factory=list)
    """Pending (time s, "grasp" or "release", object id) of the dwells under way."""
    phase: Phase | None = None
    """What the robot does now (None: idle)."""
    queue: list[Phase] = field(default_factory=list)
    """The phases to come (the rest of a fetch, or the move home)."""
    move_from: float = 0.0
    """When the last dwell ends: the next move starts then, s."""
    steps: list[StepRecord] = field(default_factory=list)
    """The step records so far (``Episode.steps``, ``StepRecord``)."""
    fetches: list[Fetch] = field(default_factory=list)
    """The finished fetches' records (``Episode.fetches``)."""
    fetch_rec: Fetch | None = None
    """The fetch under way (its ``after`` still None)."""
    tally: _Tally = field(default_factory=_Tally)
    """What the episode counts as it runs."""
    q_phys: list[np.ndarray] = field(default_factory=list)
    """(dof,) joint angles MuJoCo executed at each physics step (position mode), rad."""
    t_phys: list[float] = field(default_factory=list)
    """The times of ``q_phys``, s."""

    @classmethod
    def at_home(cls, q_home) -> LoopState:
        """The state at time 0: the arm held at ``q_home`` (dof,), rad, nothing sensed."""
        return cls(track=Track(q_home, 0.0), q_phys=[q_home.astype(np.float64)], t_phys=[0.0])


@dataclass(frozen=True)
class LoopContext:
    """What stays fixed over an episode: its inputs and what is derived from them once."""

    ws: Workspace
    """The workspace (robot, pickups, targets, poses)."""
    predictor: Any
    """The fitted ``IntentionPredictor``."""
    person: SimulatedPerson
    """The simulated person (advanced by ``execute``)."""
    sensor: KinectSensor
    """Their Kinect (frames with noise and dropouts)."""
    scene: Scene | None
    """The MuJoCo ``Scene`` of the ground truth (None: no contact checks)."""
    choose: Callable | None
    """The task policy ``choose(progress_state, options) -> object id`` (None: lowest id)."""
    config: LoopConfig
    """The episode's settings."""
    spheres: Callable
    """``_obstacle.spheres_fn`` of the skeleton: a prediction as sphere Gaussians."""
    n_p: int
    """Frames the predictor observes."""
    n_f: int
    """Frames it predicts (its horizon)."""
    fps: float
    """Sensor frame rate, Hz."""
    ids: tuple[int, ...]
    """The task's object ids."""
    sphere_weights: tuple[np.ndarray, ...]
    """The skeleton's spheres ``(ja, jb, u, radii)`` (``Skeleton.sphere_weights``)."""
    objects_layout: np.ndarray
    """(n_objects, 3) the arrangement the predictor was trained on (the targets), m."""
    bin_pos: dict[int, np.ndarray]
    """Object id -> (3,) where it rests once taken, m."""
    position: bool
    """Whether the scene's position actuators execute the motion."""
    n_sub: int
    """MuJoCo steps per physics step (position mode; 0 otherwise)."""

    @classmethod
    def create(cls, ws, predictor, person, sensor, scene, choose, config, spheres) -> LoopContext:
        """The context of an episode of ``predictor`` and ``person`` in ``ws``."""
        ids = tuple(ws.task.ids)
        position = scene is not None and scene.mode == "position"
        n_sub = max(1, int(round(config.physics_dt / scene.model.opt.timestep))) if position else 0
        return cls(
            ws=ws, predictor=predictor, person=person, sensor=sensor, scene=scene,
            choose=choose, config=config, spheres=spheres,
            n_p=predictor.config_.features.n_p, n_f=predictor.config_.features.n_f,
            fps=float(ws.task.fps), ids=ids,
            sphere_weights=tuple(np.asarray(x) for x in KINECT_UPPER_10.sphere_weights()),
            objects_layout=np.asarray(ws.targets, np.float32),
            bin_pos={a: person.bin_position(a) for a in ids}, position=position, n_sub=n_sub,
        )  # fmt: skip
