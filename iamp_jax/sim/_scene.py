"""The MuJoCo scene of the table task: robot, table, objects, targets and a seated person.

The scene is built in code with ``mujoco.MjSpec`` (no hand-written XML). World frame as in
``iamp_jax.human.synthetic``: the robot base at the origin on the table top (z = 0), z up,
the person at ``+x`` facing ``-x``.

- **Robot.** The bundled MJCF (or any MJCF path) is attached through an ``MjsFrame`` at the
  robot's base pose, with its collision geoms. ``Scene.robot`` is the project's ``Robot``
  with that same base, so ``scene.robot.fk(q)`` equals MuJoCo's link frames.
- **Fetch.** ``fetch_arm.xml`` is the arm on its torso with the lift held at 0, and its base
  cylinder stands on the floor. A Fetch next to a 0.74 m table raises its torso; with the
  lift fixed at 0 we lower the base instead. ``FETCH_BASE`` puts base_link 0.486 m below
  the table top (a Fetch on the floor with its torso lifted 0.254 m, of 0-0.386 m), 0.40 m
  behind the origin, so the shoulder-lift joint is 0.30 m above the table top at
  x = -0.25 m. The base cylinder stands clear of the table, whose robot-side edge is then
  at x = -0.05 m (``Table.for_robot``).
- **Person.** One capsule per skeleton segment, radius ``Skeleton.segment_radii``, each in
  its own mocap body. ``set_human`` puts each body at the segment's midpoint, its z axis
  along the segment, and writes the half-length into ``model.geom_size`` together with the
  bounding data (``geom_rbound``, ``geom_aabb``) that MuJoCo's broad phase and
  ``mj_geomDistance`` read, so collisions honour the new length. A degenerate segment
  (j, j) is a sphere. Upper-body skeletons (no ``spine_base`` joint) get a torso: a
  vertical capsule of radius ``TORSO_RADIUS`` hanging ``TORSO_LENGTH`` below the
  shoulder centre (the segment (head, shoulder_center) already covers head and neck).
- **Collision filtering** by contype/conaffinity bits. Robot geoms collide with human and
  environment geoms (table, objects); human geoms only with the robot; nothing else
  collides (no robot self-contacts, no human-table contacts). ``contacts()`` reports
  robot-human and robot-environment contacts separately.
- **Modes.** ``"kinematic"`` (default): ``set_robot`` writes joint angles, ``forward``
  recomputes positions and contacts (playback). ``"position"``: position actuators on the
  robot joints, gravity compensated; ``step_to`` advances the physics.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from ..human._skeleton import KINECT_UPPER_10, Skeleton
from ..robot import Robot

__all__ = [
    "Scene",
    "Table",
    "Contacts",
    "Distance",
    "FETCH_BASE",
    "ROBOT_BIT",
    "HUMAN_BIT",
    "ENV_BIT",
    "TORSO_RADIUS",
    "TORSO_LENGTH",
]

ROBOT_BIT, HUMAN_BIT, ENV_BIT = 1, 2, 4
"""contype/conaffinity bits of robot, human and environment (table, objects) geoms."""

TORSO_RADIUS = 0.13
"""Radius of the seated torso capsule of upper-body skeletons, m."""

TORSO_LENGTH = 0.45
"""Length of the torso axis below the shoulder centre, m (its top starts 0.12 m below)."""

_TORSO_TOP = 0.12

FETCH_BASE = np.array(
    [[1.0, 0, 0, -0.40], [0, 1.0, 0, 0.0], [0, 0, 1.0, -0.486], [0, 0, 0, 1.0]], np.float64
)
"""(4, 4) default mount of the Fetch arm's base_link in the world (see the module docstring)."""

_ROBOTS = {"iiwa14": "iiwa14.xml", "fetch": "fetch_arm.xml", "fetch_arm": "fetch_arm.xml"}
_MODES = ("kinematic", "position")
_PARK = np.array([10.0, 0.0, -10.0])
"""Where the person waits (far below the floor) until the first ``set_human``."""


@dataclass(frozen=True)
class Table:
    """The table: a box whose top face is at z = 0, legs and a floor (visual).

    Only the top collides (with the robot).
    """

    x: tuple[float, float] = (-0.30, 0.80)
    """Extent of the top along x (robot side, person side), m."""
    y: tuple[float, float] = (-0.60, 0.60)
    """Extent of the top along y, m."""
    thickness: float = 0.04
    """Thickness of the top, m (it spans z in [-thickness, 0])."""
    height: float = 0.74
    """Height of the top above the floor, m (the floor is at z = -height)."""

    def __post_init__(self):
        if not (self.x[0] < self.x[1] and self.y[0] < self.y[1]):
            raise ValueError(f"Table x and y must be (low, high) ranges, got {self.x}, {self.y}.")
        if not (0 < self.thickness < self.height):
            raise ValueError(
                f"Table needs 0 < thickness < height, got {self.thickness}, {self.height}."
            )

    @classmethod
    def for_robot(cls, robot: str) -> Table:
        """The default table for a bundled robot: for the Fetch the robot-side edge is at
        x = -0.05 m, clear of its base cylinder at ``FETCH_BASE``."""
        if robot in ("fetch", "fetch_arm"):
            return cls(x=(-0.05, 0.80))
        return cls()


@dataclass(frozen=True)
class Contacts:
    """Contacts of the current state (after ``Scene.forward``).

    Only robot-vs-human contacts are collisions; robot-vs-environment contacts (table,
    objects) are reported apart. Human-table and robot self-contacts are never generated.
    """

    n_human: int
    """Number of robot-human contact points."""
    penetration: float
    """Deepest robot-human penetration, m (>= 0; 0 without contact)."""
    pairs: tuple[tuple[str, str], ...]
    """Distinct (robot geom, human geom) names in contact."""
    n_environment: int = 0
    """Number of robot-environment contact points (table, objects)."""
    environment_pairs: tuple[tuple[str, str], ...] = ()
    """Distinct (robot geom, environment geom) names in contact."""

    @property
    def collision(self) -> bool:
        """Whether the robot touches the person."""
        return self.n_human > 0


@dataclass(frozen=True, eq=False)
class Distance:
    """Minimum signed distance between the robot's and the person's geoms."""

    distance: float
    """Minimum distance, m (negative: penetration depth); ``max_distance`` when every pair
    is farther than that."""
    robot_geom: str | None
    """Name of the robot geom of the closest pair (None when beyond ``max_distance``)."""
    human_geom: str | None
    """Name of the human geom of the closest pair (None when beyond ``max_distance``)."""
    points: np.ndarray | None
    """(2, 3) nearest points on the robot and the human geom, m (None as above)."""


def _as_base(base) -> np.ndarray:
    base = np.asarray(base, np.float64)
    if base.shape != (4, 4) or not np.all(np.isfinite(base)):
        raise ValueError(f"base must be a finite (4, 4) pose, got shape {base.shape}.")
    R = base[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("base must be a rigid pose: its rotation block must be orthonormal.")
    return base


def _points(name: str, x, n: int | None = None) -> np.ndarray:
    arr = np.asarray(x, np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(n, 3)"
        raise ValueError(f"{name} must have shape {want} (positions in m), got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf; pass finite positions in m.")
    return arr


def _quat_z_to(v: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, np.asarray(v, np.float64))
    return quat


def _look_at(pos, target) -> np.ndarray:
    """Camera quaternion: looking from pos to target (camera -z), world z up."""
    fwd = np.asarray(target, float) - np.asarray(pos, float)
    fwd /= np.linalg.norm(fwd)
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:  # looking straight down: image up is world +x
        x = np.cross(fwd, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, -fwd], axis=1).ravel())
    return quat


def _mat_quat(R) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(R, np.float64).ravel())
    return quat


def _add_environment(spec, table: Table, objects, targets, block_size: float) -> None:
    """Floor, table, object blocks (mocap), target markers, cameras and a light."""
    wb = spec.worldbody
    tex = spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.82, 0.82, 0.80],
        rgb2=[0.70, 0.70, 0.68],
        width=256,
        height=256,
    )
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.92, 0.94, 0.97],
        rgb2=[0.55, 0.65, 0.78],
        width=256,
        height=256,
    )
    mat = spec.add_material(name="floor", texrepeat=[8, 8])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    visual = dict(contype=0, conaffinity=0)
    wb.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[4, 4, 0.1],
        pos=[0, 0, -table.height],
        material="floor",
        **visual,
    )
    (x0, x1), (y0, y1), t = table.x, table.y, table.thickness
    wb.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[(x1 - x0) / 2, (y1 - y0) / 2, t / 2],
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, -t / 2],
        rgba=[0.62, 0.45, 0.30, 1],
        contype=ENV_BIT,
        conaffinity=ROBOT_BIT,
    )
    leg = (table.height - t) / 2
    for k, (x, y) in enumerate([(x0, y0), (x0, y1), (x1, y0), (x1, y1)]):
        wb.add_geom(
            name=f"table_leg{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.025, 0.025, leg],
            pos=[x - np.sign(x - (x0 + x1) / 2) * 0.05, y - np.sign(y) * 0.05, -t - leg],
            rgba=[0.45, 0.32, 0.22, 1],
            **visual,
        )
    h = block_size / 2
    colours = [[0.85, 0.2, 0.2, 1], [0.2, 0.45, 0.85, 1], [0.95, 0.8, 0.2, 1], [0.3, 0.7, 0.3, 1]]
    for i, p in enumerate(objects):
        body = wb.add_body(name=f"object{i}", pos=p + [0, 0, h], mocap=True)
        body.add_geom(
            name=f"object{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[h, h, h],
            rgba=colours[i % len(colours)],
            contype=ENV_BIT,
            conaffinity=ROBOT_BIT,
        )
    for i, p in enumerate(targets):
        wb.add_geom(
            name=f"target{i}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.04, 0.001, 0],
            pos=p + [0, 0, 0.001],
            rgba=[0.1, 0.8, 0.3, 0.5],
            **visual,
        )
    cx = 0.5 * (x0 + x1)
    for name, pos, at in (
        ("table", [cx, -2.2, 1.25], [cx, 0.0, 0.3]),
        ("top", [cx, 0.0, 2.3], [cx, 0.0, 0.0]),
    ):
        wb.add_camera(name=name, pos=pos, quat=_look_at(pos, at), fovy=45)
    wb.add_light(
        name="sun",
        pos=[0, 0, 3],
        dir=[0.2, 0.3, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.6, 0.6, 0.6],
        castshadow=True,
    )


def _add_human(spec, skeleton: Skeleton) -> bool:
    """One mocap body per segment (capsule, or a sphere for (j, j)), plus a torso for
    upper-body skeletons. Returns whether a torso was added."""
    wb = spec.worldbody
    skin = [0.93, 0.76, 0.62, 1]
    coll = dict(contype=HUMAN_BIT, conaffinity=ROBOT_BIT)
    names = skeleton.joints
    for k, ((a, b), r) in enumerate(zip(skeleton.segments, skeleton.segment_radii)):
        body = wb.add_body(name=f"human/segment{k}", pos=_PARK + [0, 0.3 * k, 0], mocap=True)
        if a == b:
            body.add_geom(
                name=f"human/{names[a]}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[r, 0, 0],
                rgba=skin,
                **coll,
            )
        else:
            body.add_geom(
                name=f"human/{names[a]}-{names[b]}",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                size=[r, 0.1, 0],
                rgba=skin,
                **coll,
            )
    torso = "spine_base" not in names and (
        "shoulder_center" in names or {"shoulder_left", "shoulder_right"} <= set(names)
    )
    half = 0.5 * (TORSO_LENGTH - _TORSO_TOP)
    body = wb.add_body(name="human/torso", pos=_PARK + [0, -0.5, 0], mocap=True)
    if torso:
        body.add_geom(
            name="human/torso",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[TORSO_RADIUS, half, 0],
            rgba=[0.25, 0.35, 0.6, 1],
            **coll,
        )
    return torso


class Scene:
    """A MuJoCo table-task scene; build one with ``Scene.build``.

    A mutable simulation handle around ``model`` (``mujoco.MjModel``) and ``data``
    (``mujoco.MjData``), not a pytree. ``set_robot``, ``set_human`` and ``set_objects``
    write the state; ``contacts``, ``min_distance`` and rendering run ``forward`` first
    whenever the state changed since the last one.
    """

    def __init__(self, *, spec, model, robot, skeleton, mode, block_size, torso):
        m = model
        self.spec = spec
        """The ``mujoco.MjSpec`` the model was compiled from."""
        self.model = m
        self.data = mujoco.MjData(m)
        self.robot: Robot = robot
        """The project's robot, with the base pose it has in this scene."""
        self.skeleton: Skeleton = skeleton
        self.mode: str = mode
        """``"kinematic"`` or ``"position"``."""

        def oid(kind, name):
            return mujoco.mj_name2id(m, kind, name)

        J, B = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY
        jid = [oid(J, "robot/" + j) for j in robot.joint_names]
        if min(jid) < 0:
            raise ValueError("every hinge joint of the robot's MJCF must have a name.")
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jid])
        """(dof,) qpos address of each of ``robot.joint_names``."""
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jid])
        """(dof,) qvel address of each of ``robot.joint_names``."""
        self.robot_bodies = np.array([oid(B, "robot/" + b) for b in robot.link_names])
        """(L,) MuJoCo body id of each of ``robot.link_names``."""
        self.geom_names: tuple[str, ...] = tuple(
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}" for g in range(m.ngeom)
        )
        self.robot_geoms = np.array(
            [g for g in range(m.ngeom) if m.geom_contype[g] & ROBOT_BIT], int
        )
        """Ids of the robot's collision geoms."""
        seg_bodies = [oid(B, f"human/segment{k}") for k in range(len(skeleton.segments))]
        self._seg_mocap = np.array([m.body_mocapid[b] for b in seg_bodies], int)
        self._seg_geom = np.array([m.body_geomadr[b] for b in seg_bodies], int)
        self._torso_mocap = int(m.body_mocapid[oid(B, "human/torso")]) if torso else -1
        torso_geom = [int(m.body_geomadr[oid(B, "human/torso")])] if torso else []
        self.human_geoms = np.array(list(self._seg_geom) + torso_geom, int)
        """Ids of the person's geoms: the segments in ``skeleton.segments`` order, then the
        torso (upper-body skeletons)."""
        self.env_geoms = np.array([g for g in range(m.ngeom) if m.geom_contype[g] & ENV_BIT], int)
        """Ids of the environment's collision geoms (table top, objects)."""
        self.n_objects = sum(
            1 for b in range(m.nbody) if (m.body(b).name or "").startswith("object")
        )
        self._obj_mocap = np.array(
            [m.body_mocapid[oid(B, f"object{i}")] for i in range(self.n_objects)], int
        )
        self._block_half = 0.5 * block_size
        self._kind = np.zeros(m.ngeom, int)  # 0 other, 1 robot, 2 human, 3 environment
        self._kind[self.robot_geoms] = 1
        self._kind[self.human_geoms] = 2
        self._kind[self.env_geoms] = 3
        shoulders = [
            skeleton.joints.index(n)
            for n in ("shoulder_left", "shoulder_right")
            if n in skeleton.joints
        ]
        self._centre = (
            [skeleton.joints.index("shoulder_center")]
            if "shoulder_center" in skeleton.joints
            else shoulders
        )
        if self.mode == "position":
            self.data.ctrl[:] = self.q
        self.forward()

    # ---- construction -----------------------------------------------------------------

    @classmethod
    def build(
        cls,
        robot: str | os.PathLike = "iiwa14",
        *,
        objects=None,
        targets=None,
        skeleton: Skeleton = KINECT_UPPER_10,
        timestep: float = 0.01,
        table: Table | None = None,
        base=None,
        mode: str = "kinematic",
        block_size: float = 0.05,
        kp: float = 400.0,
        kv: float = 40.0,
    ) -> Scene:
        """Build the scene in code (``mujoco.MjSpec``).

        Args:
          robot: ``"iiwa14"``, ``"fetch"`` (the bundled models) or the path of an MJCF file
            with one hinge joint per moving body.
          objects: (n, 3) object positions, m: the centre of each block's bottom face (on
            the table top, z = 0, as ``synthetic.arrangement_positions`` gives them).
            Default: the 1x4 arrangement of ``TableTaskConfig()``; ``np.zeros((0, 3))``
            for none.
          targets: (m, 3) delivery positions, m: flat markers, visual only. Default: none.
          skeleton: the person's skeleton (default ``KINECT_UPPER_10``).
          timestep: physics time step, s.
          table: the table (default ``Table.for_robot(robot)``).
          base: (4, 4) robot base pose in the world (default: identity; ``FETCH_BASE`` for
            the Fetch).
          mode: ``"kinematic"`` (playback of ``set_robot``) or ``"position"`` (position
            actuators and ``step_to``).
          block_size: edge of the cubic object blocks, m.
          kp: actuator position gain, N m / rad (``mode="position"``).
          kv: actuator velocity gain, N m s / rad (``mode="position"``).

        Returns:
          The scene at q = 0, the person parked out of reach until ``set_human``.
        """
        if mode not in _MODES:
            raise ValueError(f"unknown mode {mode!r}; choose 'kinematic' or 'position'.")
        if not timestep > 0:
            raise ValueError(f"timestep must be > 0 s, got {timestep}.")
        if not block_size > 0:
            raise ValueError(f"block_size must be > 0 m, got {block_size}.")
        if not (kp > 0 and kv >= 0):
            raise ValueError(f"need kp > 0 and kv >= 0, got kp={kp}, kv={kv}.")
        if not isinstance(skeleton, Skeleton):
            raise ValueError("skeleton must be an iamp_jax.human.Skeleton, e.g. KINECT_UPPER_10.")
        key = str(robot)
        if key in _ROBOTS:
            path = str(resources.files("iamp_jax.robot") / "models" / _ROBOTS[key])
            default_base = FETCH_BASE if _ROBOTS[key] == "fetch_arm.xml" else np.eye(4)
        else:
            path = os.fspath(robot)
            if not (path.endswith(".xml") and os.path.isfile(path)):
                raise ValueError(
                    f"unknown robot {robot!r}; choose 'iiwa14' or 'fetch', or pass the path "
                    "of an MJCF .xml file."
                )
            default_base = np.eye(4)
        base = default_base if base is None else _as_base(base)
        table = Table.for_robot(key) if table is None else table
        if not isinstance(table, Table):
            raise ValueError("table must be an iamp_jax.sim.Table.")
        if objects is None:
            from ..human.synthetic import TableTaskConfig, arrangement_positions

            objects = arrangement_positions(TableTaskConfig())
        objects = _points("objects", objects)
        targets = _points("targets", np.zeros((0, 3)) if targets is None else targets)
        rob = Robot.from_mjcf(path, base)

        spec = mujoco.MjSpec()
        spec.modelname = "iamp_table_task"
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 960
        _add_environment(spec, table, objects, targets, block_size)
        torso = _add_human(spec, skeleton)

        child = mujoco.MjSpec.from_file(path)
        for i, g in enumerate(child.geoms):
            if not g.name:
                g.name = f"geom{i}"
            if g.contype or g.conaffinity:
                g.contype, g.conaffinity = ROBOT_BIT, HUMAN_BIT | ENV_BIT
        if mode == "position":
            for b in child.bodies:
                b.gravcomp = 1.0
        frame = spec.worldbody.add_frame(pos=base[:3, 3], quat=_mat_quat(base[:3, :3]))
        spec.attach(child, prefix="robot/", frame=frame)
        if mode == "position":
            for j, lim in zip(rob.joint_names, np.asarray(rob.q_limits, np.float64)):
                act = spec.add_actuator(name=f"robot/{j}_position", target=f"robot/{j}")
                act.trntype = mujoco.mjtTrn.mjTRN_JOINT
                act.set_to_position(kp=kp, kv=kv)
                if np.all(np.isfinite(lim)):
                    act.ctrlrange = lim
                    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                jnt = spec.joint(f"robot/{j}")
                jnt.armature = max(jnt.armature, 0.05)
        model = spec.compile()
        # MuJoCo never collides mocap bodies with bodies welded to the world: the robot's
        # fixed base would pass through the person. Explicit pairs bypass that filter.
        static = [
            g
            for g in range(model.ngeom)
            if model.geom_contype[g] & ROBOT_BIT and model.body_weldid[model.geom_bodyid[g]] == 0
        ]
        human = [g for g in range(model.ngeom) if model.geom_contype[g] & HUMAN_BIT]
        if static and human:
            for g in static:
                for h in human:
                    spec.add_pair(geomname1=model.geom(g).name, geomname2=model.geom(h).name)
            model = spec.compile()
        return cls(
            spec=spec,
            model=model,
            robot=rob,
            skeleton=skeleton,
            mode=mode,
            block_size=block_size,
            torso=torso,
        )

    # ---- state --------------------------------------------------------------------------

    @property
    def dof(self) -> int:
        return self.robot.dof

    @property
    def q(self) -> np.ndarray:
        """(dof,) current robot joint angles, rad (in ``robot.joint_names`` order)."""
        return self.data.qpos[self.qpos_adr].copy()

    def _check_q(self, q, what: str = "q") -> np.ndarray:
        q = np.asarray(q, np.float64)
        if q.shape != (self.dof,):
            raise ValueError(
                f"{what} must have shape ({self.dof},) (joint angles of {self.robot.name} in "
                f"rad, order {self.robot.joint_names}), got {q.shape}."
            )
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{what} contains NaN or inf; pass finite joint angles in rad.")
        return q

    def set_robot(self, q) -> None:
        """Set the robot's joint angles (kinematic playback); joint velocities become 0.

        In ``mode="position"`` the actuator targets are set to q as well, so that the
        robot holds the pose under ``step_to``.

        Args:
          q: (dof,) joint angles, rad, in ``robot.joint_names`` order.
        """
        q = self._check_q(q)
        self.data.qpos[self.qpos_adr] = q
        self.data.qvel[self.dof_adr] = 0.0
        if self.mode == "position":
            self.data.ctrl[:] = q
        self._dirty = True

    def set_human(self, pose, valid=None) -> None:
        """Place the person's capsules on a skeleton pose.

        Segment (a, b) goes to the midpoint of joints a and b, its axis along b - a, its
        half-length ``|b - a| / 2`` (written into ``model.geom_size`` with the matching
        ``geom_rbound`` and ``geom_aabb``, which MuJoCo's collision detection reads). The
        torso hangs below the shoulder centre. A segment with a NaN, infinite or invalid
        joint keeps its previous placement (the person stays parked until each segment
        has seen both joints once); a whole-skeleton dropout (all NaN) changes nothing.

        Args:
          pose: (J, 3) skeleton joint positions in the world frame, m.
          valid: optional (J,) bool, False for joints to treat as missing.
        """
        J = self.skeleton.n_joints
        pose = np.asarray(pose, np.float64)
        if pose.shape != (J, 3):
            raise ValueError(
                f"pose must have shape ({J}, 3) (the {self.skeleton.name} joints in m, world "
                f"frame), got {pose.shape}."
            )
        ok = np.all(np.isfinite(pose), axis=1)
        if valid is not None:
            valid = np.asarray(valid)
            if valid.shape != (J,):
                raise ValueError(
                    f"valid must have shape ({J},) (one flag per joint), got {valid.shape}."
                )
            ok &= valid.astype(bool)
        m, d = self.model, self.data
        for k, (a, b) in enumerate(self.skeleton.segments):
            if not (ok[a] and ok[b]):
                continue
            mid, g, mc = 0.5 * (pose[a] + pose[b]), self._seg_geom[k], self._seg_mocap[k]
            d.mocap_pos[mc] = mid
            if a == b:
                continue
            axis = pose[b] - pose[a]
            half = max(0.5 * float(np.linalg.norm(axis)), 1e-6)
            if half > 1e-6:
                d.mocap_quat[mc] = _quat_z_to(axis)
            r = m.geom_size[g, 0]
            m.geom_size[g, 1] = half
            m.geom_rbound[g] = r + half
            m.geom_aabb[g] = [0.0, 0.0, 0.0, r, r, r + half]
        if self._torso_mocap >= 0 and np.all(ok[self._centre]):
            centre = pose[self._centre].mean(axis=0)
            half = 0.5 * (TORSO_LENGTH - _TORSO_TOP)
            d.mocap_pos[self._torso_mocap] = centre - [0.0, 0.0, _TORSO_TOP + half]
        self._dirty = True

    def set_objects(self, positions) -> None:
        """Move the object blocks (mocap bodies: the caller moves them, e.g. while the robot
        delivers one).

        Args:
          positions: (n_objects, 3) centre of each block's bottom face, m.
        """
        p = _points("positions", positions, self.n_objects)
        self.data.mocap_pos[self._obj_mocap] = p + [0.0, 0.0, self._block_half]
        self._dirty = True

    @property
    def objects(self) -> np.ndarray:
        """(n_objects, 3) centre of each block's bottom face, m."""
        return self.data.mocap_pos[self._obj_mocap] - [0.0, 0.0, self._block_half]

    def forward(self) -> None:
        """``mj_forward``: positions, contacts (and forces) of the current state."""
        mujoco.mj_forward(self.model, self.data)
        self._dirty = False

    def _fresh(self) -> None:
        if self._dirty:
            self.forward()

    def step_to(self, q_target, n_steps: int = 1, qd_target=None) -> np.ndarray:
        """Advance the physics ``n_steps`` time steps towards q_target (``mode="position"``).

        The position actuators track q_target (clipped to the joint limits); the person
        and the objects stay where they are. With ``qd_target`` the command becomes
        ``q_target + (kv / kp) qd_target``, so that the actuator's torque is the PD law
        ``kp (q_target - q) + kv (qd_target - qd)`` (velocity feed-forward: no lag behind
        a moving reference).

        Args:
          q_target: (dof,) target joint angles, rad.
          n_steps: number of ``timestep`` steps.
          qd_target: (dof,) target joint velocities, rad/s (None: 0).

        Returns:
          (dof,) joint angles after the steps, rad.
        """
        if self.mode != "position":
            raise ValueError(
                "step_to needs position actuators: build the scene with "
                "Scene.build(..., mode='position'); in kinematic mode use set_robot."
            )
        q_target = self._check_q(q_target, "q_target")
        if int(n_steps) != n_steps or n_steps < 0:
            raise ValueError(f"n_steps must be a non-negative integer, got {n_steps}.")
        if qd_target is not None:
            qd_target = self._check_q(qd_target, "qd_target")
            kp = self.model.actuator_gainprm[:, 0]
            kv = -self.model.actuator_biasprm[:, 2]
            q_target = q_target + kv / kp * qd_target
        self.data.ctrl[:] = q_target
        if n_steps:
            mujoco.mj_step(self.model, self.data, nstep=int(n_steps))
        self._dirty = True
        return self.q

    # ---- queries ------------------------------------------------------------------------

    def link_frames(self) -> np.ndarray:
        """(L, 4, 4) MuJoCo's world frames of ``robot.link_names`` (compare ``robot.fk``)."""
        self._fresh()
        T = np.tile(np.eye(4), (len(self.robot_bodies), 1, 1))
        T[:, :3, :3] = self.data.xmat[self.robot_bodies].reshape(-1, 3, 3)
        T[:, :3, 3] = self.data.xpos[self.robot_bodies]
        return T

    def contacts(self) -> Contacts:
        """Robot-human contacts (and robot-environment ones, apart) of the current state."""
        self._fresh()
        d = self.data
        n = d.ncon
        if n == 0:
            return Contacts(0, 0.0, ())
        geom = np.asarray(d.contact.geom[:n]).reshape(n, 2)
        dist = np.asarray(d.contact.dist[:n])
        kind = self._kind[geom]
        robot_first = kind[:, 0] == 1
        other = np.where(robot_first, geom[:, 1], geom[:, 0])
        rgeom = np.where(robot_first, geom[:, 0], geom[:, 1])
        okind = np.where(robot_first, kind[:, 1], kind[:, 0])
        has_robot = (kind == 1).any(axis=1)
        human = has_robot & (okind == 2)
        env = has_robot & (okind == 3)
        names = self.geom_names

        def pairs(mask):
            seen = dict.fromkeys((names[r], names[o]) for r, o in zip(rgeom[mask], other[mask]))
            return tuple(seen)

        depth = float(max(0.0, -dist[human].min())) if human.any() else 0.0
        return Contacts(int(human.sum()), depth, pairs(human), int(env.sum()), pairs(env))

    def min_distance(self, max_distance: float = 1.0) -> Distance:
        """Minimum signed distance over all robot x human geom pairs (``mj_geomDistance``).

        Pairs whose bounding spheres are farther apart than the best distance so far are
        skipped (their distance cannot be smaller).

        Args:
          max_distance: search radius, m; pairs farther apart report this value.

        Returns:
          The distance (negative: penetration), m, and the closest pair.
        """
        if not max_distance > 0:
            raise ValueError(f"max_distance must be > 0 m, got {max_distance}.")
        self._fresh()
        m, d = self.model, self.data
        R, H = self.robot_geoms, self.human_geoms
        gap = (
            np.linalg.norm(d.geom_xpos[R][:, None] - d.geom_xpos[H][None], axis=-1)
            - m.geom_rbound[R][:, None]
            - m.geom_rbound[H][None]
        )
        best, pair, pts = float(max_distance), None, None
        fromto = np.zeros(6)
        for flat in np.argsort(gap, axis=None):
            i, j = np.unravel_index(flat, gap.shape)
            if gap[i, j] >= best:
                break
            dist = mujoco.mj_geomDistance(m, d, int(R[i]), int(H[j]), best, fromto)
            if dist < best:
                best, pair, pts = float(dist), (int(R[i]), int(H[j])), fromto.reshape(2, 3).copy()
        if pair is None:
            return Distance(float(max_distance), None, None, None)
        return Distance(best, self.geom_names[pair[0]], self.geom_names[pair[1]], pts)

    def renderer(self, height: int = 240, width: int = 320, camera: str = "table"):
        """An offscreen ``SceneRenderer`` of this scene (see ``iamp_jax.sim.SceneRenderer``);
        close it, or use it as a context manager."""
        from ._render import SceneRenderer

        return SceneRenderer(self, height, width, camera)
