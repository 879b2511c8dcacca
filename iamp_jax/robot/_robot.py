"""Robot kinematics compiled from a model file into an unrolled JAX function (DESIGN.md 5.8).

Models are parsed with MuJoCo (MJCF); the kinematic tree becomes a ``Robot`` pytree:
- per-link local transforms, joint axes and anchors as arrays (leaves);
- the tree structure as static tuples.
``fk`` walks the tree in a Python loop that tracing unrolls: no ``mjx``, no scan. MuJoCo C
stays the oracle in the tests.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Robot", "iiwa14", "fetch_arm"]


def _quat_to_mat(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _axis_angle(axis, angle):
    """(4, 4) rotation about a unit axis (Rodrigues), jnp."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = jnp.cos(angle), jnp.sin(angle)
    C = 1 - c
    R = jnp.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )
    return jnp.eye(4, dtype=R.dtype).at[:3, :3].set(R)


def _mm4(A, B):
    """4x4 product as a broadcast multiply-add. Under vmap it stays elementwise; XLA:CPU
    runs batched tiny dot products one matrix at a time (2.4x slower for 4096 configs)."""
    return jnp.sum(A[:, :, None] * B[None, :, :], axis=1)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Robot:
    """A serial or tree-structured arm with revolute joints.

    Arrays are leaves (so base pose and limits can be traced); the structure is static.
    """

    local: jax.Array
    """(L, 4, 4) pose of each link in its parent link at q = 0."""
    axis: jax.Array
    """(L, 3) unit joint axis in the link frame (zeros for fixed links)."""
    anchor: jax.Array
    """(L, 3) joint anchor in the link frame, m."""
    base: jax.Array
    """(4, 4) pose of the robot base in the world frame."""
    q_limits: jax.Array
    """(dof, 2) joint position limits, rad."""
    v_limits: jax.Array
    """(dof,) joint velocity limits, rad/s."""
    a_limits: jax.Array
    """(dof,) joint acceleration limits, rad/s^2."""
    parents: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """Parent link index per link (-1: the base)."""
    joint_of: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """Index into q driving each link (-1: fixed)."""
    link_names: tuple[str, ...] = field(metadata=dict(static=True), default=())
    joint_names: tuple[str, ...] = field(metadata=dict(static=True), default=())
    name: str = field(metadata=dict(static=True), default="robot")

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def n_links(self) -> int:
        return len(self.parents)

    # ---- loading ----------------------------------------------------------------------

    @classmethod
    def from_mjcf(cls, path, base=None) -> Robot:
        """Parse an MJCF file with MuJoCo.

        Every body below the world becomes a link, in MuJoCo's tree order. Hinge joints
        drive their links; bodies without joints are fixed links. Velocity and
        acceleration limits come from the ``<custom><numeric name="velocity_limits">`` and
        ``"acceleration_limits"`` entries, defaulting to inf.

        Args:
          path: the .xml file.
          base: optional (4, 4) base pose in the world (default identity).
        """
        import mujoco

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no such MJCF file: {path}")
        try:
            m = mujoco.MjModel.from_xml_path(str(path))
        except Exception as e:
            raise ValueError(f"MuJoCo could not load {path}: {e}") from None
        return cls._from_mjmodel(m, base, name=path.stem)

    @classmethod
    def _from_mjmodel(cls, m, base=None, name="robot") -> Robot:
        import mujoco

        kinds = {
            int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
            int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
            int(mujoco.mjtJoint.mjJNT_BALL): "ball",
            int(mujoco.mjtJoint.mjJNT_FREE): "free",
        }
        local, axis, anchor, parents, joint_of, links, joints, limits = (
            [],
            [],
            [],
            [],
            [],
            [],
            [],
            [],
        )
        for b in range(1, m.nbody):
            T = np.eye(4)
            T[:3, :3] = _quat_to_mat(m.body_quat[b])
            T[:3, 3] = m.body_pos[b]
            local.append(T)
            parents.append(int(m.body_parentid[b]) - 1)
            links.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}")
            n = int(m.body_jntnum[b])
            if n == 0:
                axis.append(np.zeros(3))
                anchor.append(np.zeros(3))
                joint_of.append(-1)
                continue
            j = int(m.body_jntadr[b])
            jname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            kind = int(m.jnt_type[j])
            if n > 1 or kind != int(mujoco.mjtJoint.mjJNT_HINGE):
                raise ValueError(
                    f"joint {jname!r} of body {links[-1]!r} is a {kinds.get(kind, kind)} joint"
                    f"{' (one of several on the body)' if n > 1 else ''}; iamp-jax robots "
                    "support one hinge (revolute) joint per body."
                )
            axis.append(m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j]))
            anchor.append(m.jnt_pos[j].copy())
            joint_of.append(len(joints))
            joints.append(jname)
            lim = m.jnt_range[j] if m.jnt_limited[j] else np.array([-np.inf, np.inf])
            limits.append(lim)
        if not joints:
            raise ValueError("the model has no hinge joints.")

        def numeric(key):
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, key)
            if i < 0:
                return np.full(len(joints), np.inf)
            adr, size = int(m.numeric_adr[i]), int(m.numeric_size[i])
            vals = np.asarray(m.numeric_data[adr : adr + size])
            if size != len(joints):
                raise ValueError(f"{key} has {size} entries for {len(joints)} joints.")
            return vals

        base = np.eye(4) if base is None else np.asarray(base, np.float64)
        if base.shape != (4, 4):
            raise ValueError(f"base must be a (4, 4) pose, got {base.shape}.")
        f32 = lambda a: jnp.asarray(np.asarray(a), jnp.float32)  # noqa: E731
        return cls(
            local=f32(local),
            axis=f32(axis),
            anchor=f32(anchor),
            base=f32(base),
            q_limits=f32(limits),
            v_limits=f32(numeric("velocity_limits")),
            a_limits=f32(numeric("acceleration_limits")),
            parents=tuple(parents),
            joint_of=tuple(joint_of),
            link_names=tuple(links),
            joint_names=tuple(joints),
            name=name,
        )

    def with_base(self, base) -> Robot:
        """The same robot with another (4, 4) base pose."""
        base = jnp.asarray(base, self.base.dtype)
        if base.shape != (4, 4):
            raise ValueError(f"base must be a (4, 4) pose, got {base.shape}.")
        return dataclasses.replace(self, base=base)

    # ---- kinematics ---------------------------------------------------------------------

    def fk(self, q):
        """World frames of every link.

        Args:
          q: (dof,) joint angles, rad.

        Returns:
          (L, 4, 4) link frames in kinematic order; the last is the flange / tool frame.
        """
        q = jnp.asarray(q)
        if q.shape[-1:] != (self.dof,) or q.ndim != 1:
            raise ValueError(f"q must have shape ({self.dof},) for {self.name}, got {q.shape}.")
        dtype = jnp.result_type(q, self.local)
        frames = []
        for i, (p, j) in enumerate(zip(self.parents, self.joint_of)):
            parent = self.base.astype(dtype) if p < 0 else frames[p]
            T = _mm4(parent, self.local[i].astype(dtype))
            if j >= 0:
                a = self.anchor[i].astype(dtype)
                R = _axis_angle(self.axis[i].astype(dtype), q[j])
                R = R.at[:3, 3].set(a - jnp.sum(R[:3, :3] * a, axis=1))  # about the anchor
                T = _mm4(T, R)
            frames.append(T)
        return jnp.stack(frames)

    def flange(self, q):
        """(4, 4) pose of the last link (flange / tool)."""
        return self.fk(q)[-1]


def _bundled(name: str) -> Path:
    return Path(str(resources.files("iamp_jax.robot") / "models" / name))


def iiwa14(base=None) -> Robot:
    """The bundled KUKA LBR iiwa 14 R820 (our MJCF, DESIGN.md 6)."""
    return Robot.from_mjcf(_bundled("iiwa14.xml"), base)


def fetch_arm(base=None) -> Robot:
    """The bundled Fetch 7-DOF arm with the torso lift held at 0 (our MJCF, DESIGN.md 6)."""
    return Robot.from_mjcf(_bundled("fetch_arm.xml"), base)
