"""Robot kinematics compiled from a model file into an unrolled JAX function (docs/design.md §5.8).

Models are parsed with MuJoCo (MJCF) or from URDF (``_urdf``); the kinematic tree becomes a
``Robot`` pytree:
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

from ._spheres import Shape, cover_shape
from ._sweep import joint_axes, lever_arms, sweep_bound
from ._urdf import CONTINUOUS_LIMIT, load_urdf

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


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Robot:
    """A serial or tree-structured arm with revolute, continuous and prismatic joints.

    Arrays are leaves (so base pose and limits can be traced); the structure is static.
    Joint values are rad for revolute and continuous joints, m for prismatic ones (see
    ``joint_types``); their limits, velocities and accelerations follow (rad/s or m/s,
    rad/s^2 or m/s^2).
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
    """(dof, 2) joint position limits, rad (m for prismatic joints); finite: continuous
    joints get +-2 pi."""
    v_limits: jax.Array
    """(dof,) joint velocity limits, rad/s (m/s)."""
    a_limits: jax.Array
    """(dof,) joint acceleration limits, rad/s^2 (m/s^2)."""
    sphere_local: jax.Array
    """(S, 3) collision sphere centres in their link frames, m."""
    sphere_radius: jax.Array
    """(S,) collision sphere radii, m."""
    parents: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """Parent link index per link (-1: the base)."""
    joint_of: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """Index into q driving each link (-1: fixed)."""
    link_names: tuple[str, ...] = field(metadata=dict(static=True), default=())
    joint_names: tuple[str, ...] = field(metadata=dict(static=True), default=())
    joint_types: tuple[str, ...] = field(metadata=dict(static=True), default=())
    """"revolute", "continuous" or "prismatic" per joint."""
    name: str = field(metadata=dict(static=True), default="robot")
    sphere_link: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """Link index of every collision sphere."""
    sphere_moving: tuple[bool, ...] = field(metadata=dict(static=True), default=())
    """Whether each sphere moves with some joint (spheres on the fixed base do not)."""
    axis_code: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """0-5 for joint axes +x, +y, +z, -x, -y, -z; -1 for any other axis or a fixed link."""
    self_pairs: tuple[tuple[int, int], ...] = field(metadata=dict(static=True), default=())
    """Sphere index pairs checked for self-collision (see ``_self_pairs``)."""

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def n_links(self) -> int:
        return len(self.parents)

    @property
    def prismatic(self) -> tuple[bool, ...]:
        """Whether each joint is prismatic (translates along its axis)."""
        return tuple(t == "prismatic" for t in self.joint_types) or (False,) * self.dof

    # ---- loading ----------------------------------------------------------------------

    @classmethod
    def from_mjcf(cls, path, base=None) -> Robot:
        """Parse an MJCF file with MuJoCo.

        Every body below the world becomes a link, in MuJoCo's tree order. Hinge joints
        drive their links (an unlimited hinge is a continuous joint with limits +-2 pi);
        bodies without joints are fixed links. Velocity and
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
    def from_urdf(
        cls,
        path,
        base=None,
        *,
        base_link=None,
        end_link=None,
        locked=None,
        package_dirs=None,
    ) -> Robot:
        """Load the arm chain of a URDF (read in float64; meshes with trimesh, the
        ``[urdf]`` extra).

        Only the chain from ``base_link`` to ``end_link`` becomes the robot: its revolute,
        continuous and prismatic joints are the robot's joints, in chain order, and its
        links (fixed ones included) are the robot's links, ``end_link`` last. Links off
        the chain (wheels, a head, fingers below ``end_link``, other arms) are held at
        their default pose (``locked`` value, else 0 clipped into the limits) and their
        collision geometry is kept as static geometry of the chain link they hang from.
        Continuous joints get limits of +-2 pi; mimic joints and joints with
        ``lower == upper`` are held; a missing collision mesh becomes a primitive with a
        warning. The rules, in full, are in the ``_urdf`` module docstring.

        Args:
          path: the .urdf file (expand .xacro files first).
          base: optional (4, 4) pose of ``base_link`` in the world (default identity).
          base_link: the link fixed to the base (default: the URDF's root). Links not
            below it are dropped.
          end_link: the flange / tool link (default: the leaf below ``base_link`` with
            the most movable joints above it); it becomes the last link.
          locked: optional {joint name: value} of joints held fixed (rad, or m for
            prismatic joints), e.g. ``{"torso_lift_joint": 0.2}``: a locked chain joint
            is folded into a fixed transform; a locked joint off the chain sets the pose
            of its static geometry.
          package_dirs: optional {package name: folder} for ``package://`` meshes.

        Returns:
          the Robot, with ``a_limits`` = inf (URDFs carry no acceleration limits).

        Raises:
          ValueError: a missing or malformed file, unknown ``base_link`` / ``end_link`` /
            ``locked`` names, a ``locked`` value outside the joint's limits, a floating or
            planar joint on the chain, a mimic chain joint whose leader is free.
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no such URDF file: {path}")
        kin = load_urdf(
            path,
            base_link=base_link,
            end_link=end_link,
            locked=locked,
            package_dirs=package_dirs,
        )
        return cls._build(**kin, base=base)

    @classmethod
    def _from_mjmodel(cls, m, base=None, name="robot") -> Robot:
        import mujoco

        kinds = {
            int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
            int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
            int(mujoco.mjtJoint.mjJNT_BALL): "ball",
            int(mujoco.mjtJoint.mjJNT_FREE): "free",
        }
        local, axis, anchor, parents, joint_of, links, joints, limits, types = (
            [] for _ in range(9)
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
            limited = bool(m.jnt_limited[j])
            lim = m.jnt_range[j] if limited else np.array([-CONTINUOUS_LIMIT, CONTINUOUS_LIMIT])
            limits.append(lim)
            types.append("revolute" if limited else "continuous")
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

        shapes = [_mj_shapes(m, b) for b in range(1, m.nbody)]
        return cls._build(
            local=local,
            axis=axis,
            anchor=anchor,
            q_limits=limits,
            v_limits=numeric("velocity_limits"),
            a_limits=numeric("acceleration_limits"),
            parents=parents,
            joint_of=joint_of,
            link_names=links,
            joint_names=joints,
            joint_types=types,
            shapes=shapes,
            base=base,
            name=name,
        )

    @classmethod
    def _build(cls, *, shapes, base, spacing_ratio: float = 1.0, **kin) -> Robot:
        """Assemble a Robot from kinematic lists and per-link collision shapes."""
        base = np.eye(4) if base is None else np.asarray(base, np.float64)
        if base.shape != (4, 4):
            raise ValueError(f"base must be a (4, 4) pose, got {base.shape}.")
        parents, joint_of = tuple(kin.pop("parents")), tuple(kin.pop("joint_of"))
        types = tuple(kin.pop("joint_types"))
        q_lim = np.asarray(kin["q_limits"], np.float64).reshape(-1, 2)
        for j, t in enumerate(types):
            if t == "prismatic" and not np.all(np.isfinite(q_lim[j])):
                raise ValueError(
                    f"prismatic joint {kin['joint_names'][j]!r} needs finite limits (m): the "
                    "sweep bounds use its travel."
                )
        centres, radii, link_of = [np.zeros((0, 3))], [np.zeros(0)], []
        for i, link_shapes in enumerate(shapes):
            for sh in link_shapes:
                c, r = cover_shape(sh, spacing_ratio)
                centres.append(c)
                radii.append(r)
                link_of += [i] * len(r)
        moving = []
        for i in range(len(parents)):
            j, k = False, i
            while k >= 0 and not j:
                j, k = joint_of[k] >= 0, parents[k]
            moving.append(j)
        f32 = lambda a: jnp.asarray(np.asarray(a, np.float64), jnp.float32)  # noqa: E731
        axis_np = np.asarray(kin["axis"], np.float64)
        codes = []
        for i, ax in enumerate(axis_np):
            hit = [c for c in range(6) if np.allclose(ax, np.eye(3)[c % 3] * (1 - 2 * (c // 3)))]
            codes.append(hit[0] if hit and joint_of[i] >= 0 else -1)
        robot = cls(
            local=f32(kin.pop("local")),
            axis=f32(kin.pop("axis")),
            anchor=f32(kin.pop("anchor")),
            base=f32(base),
            q_limits=f32(kin.pop("q_limits")),
            v_limits=f32(kin.pop("v_limits")),
            a_limits=f32(kin.pop("a_limits")),
            sphere_local=f32(np.concatenate(centres)),
            sphere_radius=f32(np.concatenate(radii)),
            parents=parents,
            joint_of=joint_of,
            link_names=tuple(kin.pop("link_names")),
            joint_names=tuple(kin.pop("joint_names")),
            joint_types=types,
            name=kin.pop("name"),
            sphere_link=tuple(link_of),
            sphere_moving=tuple(moving[i] for i in link_of),
            axis_code=tuple(codes),
        )
        return dataclasses.replace(robot, self_pairs=_self_pairs(robot))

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
          q: (dof,) joint values, rad (m for prismatic joints), or (..., dof) for a batch
            (faster than ``vmap``: the batch stays the minor axis until the output).

        Returns:
          (..., L, 4, 4) link frames in kinematic order; the last is the flange / tool frame.
        """
        q = self._check_q(q)
        F = jnp.stack(self._frames(q))  # (L, 12, *batch)
        batch = q.shape[:-1]
        top = jnp.swapaxes(F.reshape((self.n_links, 4, 3) + batch), 1, 2)  # (L, 3, 4, *batch)
        bottom = jnp.broadcast_to(
            jnp.eye(4, dtype=F.dtype)[3].reshape((1, 1, 4) + (1,) * len(batch)),
            (self.n_links, 1, 4) + batch,
        )
        out = jnp.concatenate([top, bottom], axis=1)  # (L, 4, 4, *batch)
        return jnp.moveaxis(out, (0, 1, 2), (-3, -2, -1))

    def _check_q(self, q):
        q = jnp.asarray(q)
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ValueError(
                f"q must have shape ({self.dof},) or (..., {self.dof}) for {self.name}, got "
                f"{q.shape}."
            )
        return q

    def _frames(self, q):
        """Frames of every link as (12, *batch) arrays, batch last.

        Row ``3 k + r`` holds entry (r, k) of the link's rotation (column-major) and row
        ``9 + r`` coordinate r of its origin, m. A link's rows are its parent's rows mixed
        with coefficients affine in its joint's cos, sin (or value, for prismatic joints):
        row ``3 k + r`` is ``sum_m R_parent[r, m] M[m, k]`` and row ``9 + r`` is
        ``p_parent[r] + sum_m R_parent[r, m] v[m]`` (``_link_terms``). Each is one elementwise
        op over the whole batch, whose minor axis is the batch: (B, 3) or (B, 3, 3)
        intermediates vectorise badly on XLA:CPU. ``_materialise`` computes cos, sin and
        every link once (XLA:CPU would otherwise recompute them inside every consumer);
        ``_cos_sin`` vectorises where XLA:CPU's cos and sin do not.

        Args:
          q: (*batch, dof) joint values, rad (m for prismatic joints).

        Returns:
          L arrays (12, *batch) of dtype ``result_type(q, local)``.
        """
        dtype = jnp.result_type(q, self.local)
        qt = jnp.moveaxis(q.astype(dtype), -1, 0)  # (dof, *batch)
        ex = lambda v: v.reshape(v.shape + (1,) * (qt.ndim - 1))  # noqa: E731
        cs = _materialise(jnp.concatenate(_cos_sin(qt)))
        terms = self._link_terms(dtype)
        base = jnp.concatenate([self.base[:3, :3].T.reshape(9), self.base[:3, 3]]).astype(dtype)
        base = jnp.broadcast_to(ex(base), (12,) + qt.shape[1:])
        own = ex(jnp.asarray([0.0] * 9 + [1.0] * 3, dtype))  # the parent origin carries over
        Xs = []
        for i, (p, j) in enumerate(zip(self.parents, self.joint_of)):
            X = base if p < 0 else Xs[p]
            if j < 0:
                xy = [None, None]
            elif self.prismatic[j]:
                xy = [qt[j], None]
            else:
                xy = [cs[j], cs[self.dof + j]]
            out = own * X
            for m in range(3):
                coef = ex(terms[0][i, m])
                for w, x in zip(terms[1:], xy):
                    if x is not None:
                        coef = coef + ex(w[i, m]) * x
                out = out + jnp.tile(X[3 * m : 3 * m + 3], (4,) + (1,) * (qt.ndim - 1)) * coef
            Xs.append(_materialise(out))
        return Xs

    def _link_terms(self, dtype):
        """Coefficients of ``_frames``: three (L, 3, 12) arrays ``W0, W1, W2``; link i's
        coefficient of parent row ``3 m + r`` in its row ``3 k + r`` (and ``9 + r``) is
        ``W0 + W1 x + W2 y`` at ``[i, m, 3 k + r]``, with (x, y) = (cos, sin) of a revolute
        or continuous joint's value and x = the value of a prismatic joint (m).

        A revolute joint about the unit axis a through the anchor n turns by
        ``aa' + c (I - aa') + s [a]x``; rotating about n shifts the origin by
        ``M_local (n - rot n)``.
        """
        local = self.local.astype(dtype)
        Ml, t = local[:, :3, :3], local[:, :3, 3]  # (L, 3, 3), (L, 3)
        a, n = self.axis.astype(dtype), self.anchor.astype(dtype)
        aa = a[:, :, None] * a[:, None, :]
        cross = jnp.cross(a[:, None, :], -jnp.eye(3, dtype=dtype)[None])  # [a]x, (L, 3, 3)
        eye = jnp.broadcast_to(jnp.eye(3, dtype=dtype), aa.shape)
        mv = lambda M, v: jnp.einsum("lij,lj->li", M, v)  # noqa: E731
        revolute = np.array([j >= 0 and not self.prismatic[j] for j in self.joint_of])
        prismatic = np.array([j >= 0 and self.prismatic[j] for j in self.joint_of])
        rev = revolute[:, None, None]
        M0 = jnp.where(rev, Ml @ aa, Ml)
        M1 = jnp.where(rev, Ml @ (eye - aa), 0.0)
        M2 = jnp.where(rev, Ml @ cross, 0.0)
        v0 = t + jnp.where(revolute[:, None], mv(Ml, n) - mv(M0, n), 0.0)
        v1 = jnp.where(revolute[:, None], -mv(M1, n), jnp.where(prismatic[:, None], mv(Ml, a), 0.0))
        v2 = jnp.where(revolute[:, None], -mv(M2, n), 0.0)

        def rows(M, v):  # (L, 3, 12): M[m, k] at rows 3 k + r, v[m] at rows 9 + r
            return jnp.repeat(jnp.concatenate([M, v[:, :, None]], axis=2), 3, axis=2)

        return rows(M0, v0), rows(M1, v1), rows(M2, v2)

    def flange(self, q):
        """(4, 4) pose of the last link (flange / tool)."""
        return self.fk(q)[-1]

    @property
    def n_spheres(self) -> int:
        return len(self.sphere_link)

    def spheres(self, q):
        """World collision spheres.

        Args:
          q: (dof,) joint angles, rad, or (..., dof) for a batch (faster than ``vmap``).

        Returns:
          (..., S, 4) sphere centres (m) and radii (m).
        """
        q = self._check_q(q)
        S = self._spheres_from_frames(self._frames(q))  # (S, 4, *batch)
        return jnp.moveaxis(S, (0, 1), (-2, -1))

    def _spheres_from_frames(self, Xs):
        """(S, 4, *batch) sphere centres (m) and radii (m) from ``_frames``, batch last."""
        batch = Xs[0].shape[1:]
        dtype = Xs[0].dtype
        if not self.sphere_link:
            return jnp.zeros((0, 4) + batch, dtype)
        ex = lambda v: v.reshape(v.shape + (1,) * len(batch))  # noqa: E731
        F = jnp.stack(Xs)[np.asarray(self.sphere_link)]  # (S, 12, *batch)
        local = self.sphere_local.astype(dtype)
        c = F[:, 9:12]
        for m in range(3):
            c = c + F[:, 3 * m : 3 * m + 3] * ex(local[:, m, None])
        r = jnp.broadcast_to(ex(self.sphere_radius.astype(dtype)[:, None]), (len(c), 1) + batch)
        return jnp.concatenate([c, r], axis=1)

    def lever_arms(self):
        """(S, dof) configuration-independent bound on each sphere centre's distance to
        each joint axis, m (0 where the joint does not move the sphere); see ``_sweep``."""
        return lever_arms(self)

    def swept_spheres(self, q, dq, levers=None):
        """Spheres at q whose radii cover the whole joint-space segment ``q + tau dq``,
        ``|tau| <= 1`` (a rigorous bound on each centre's travel, derived in ``_sweep``).

        Args:
          q: (dof,) joint angles at the segment's middle, rad.
          dq: (dof,) half of the segment, rad.
          levers: optional precomputed ``lever_arms()``.

        Returns:
          (S, 4) centres at q (m) and inflated radii (m).
        """
        q, dq = jnp.asarray(q), jnp.asarray(dq)
        if q.shape != (self.dof,) or dq.shape != (self.dof,):
            raise ValueError(
                f"q and dq must have shape ({self.dof},) for {self.name}, got {q.shape} "
                f"and {dq.shape}."
            )
        Xs = self._frames(q)
        sph = self._spheres_from_frames(Xs)
        axes, points = joint_axes(self, Xs)
        grow = sweep_bound(self, sph[:, :3], axes, points, dq.astype(sph.dtype), levers)
        return sph.at[:, 3].add(grow)

    def self_distances(self, spheres):
        """(..., P) signed distances of the self-collision pairs, m (negative: penetration).

        Args:
          spheres: (..., S, 4) from ``spheres``.

        The pair differences are constant (P, S) +1/-1 matrix products, one per coordinate:
        XLA:CPU runs each as one GEMM, 3x faster than gathering the pairs under vmap, and
        no result carries a minor axis of size 3 (``kernels._geometry.sq_dist``).
        """
        if not self.self_pairs:
            return jnp.zeros(spheres.shape[:-2] + (0,), spheres.dtype)
        a, b = (np.asarray(x) for x in zip(*self.self_pairs))
        P, rows = len(a), np.arange(len(a))
        diff = np.zeros((P, self.n_spheres), np.float32)
        both = np.zeros((P, self.n_spheres), np.float32)
        diff[rows, a], diff[rows, b] = 1.0, -1.0
        both[rows, a], both[rows, b] = 1.0, 1.0
        dt = spheres.dtype
        D = jnp.asarray(diff, dt)
        d2 = sum(jnp.einsum("ps,...s->...p", D, spheres[..., i]) ** 2 for i in range(3))
        r = jnp.einsum("ps,...s->...p", jnp.asarray(both, dt), spheres[..., 3])
        return jnp.sqrt(d2 + 1e-12) - r


_PI_2 = (1.5703125, 4.837512969970703125e-4, 7.549789948768648e-8)  # pi / 2 in three parts


@jax.custom_jvp
def _cos_sin(x):
    """(cos x, sin x), elementwise.

    In float32, one Cody-Waite reduction to ``|r| <= pi / 4`` and Cephes' minimax
    polynomials (error <= 1e-7 for ``|x| <= 50``): plain elementwise arithmetic, which
    XLA:CPU vectorises, 10x faster than its cos and sin. Other dtypes use ``jnp``.
    """
    if x.dtype != jnp.float32:
        return jnp.cos(x), jnp.sin(x)
    k = jnp.round(x * np.float32(2 / np.pi))
    r = x
    for part in _PI_2:
        r = r - k * np.float32(part)
    z = r * r
    s = r + r * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * -1.9515295891e-4))
    c = (
        1.0
        - 0.5 * z
        + z * z * (4.166664568298827e-2 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5))
    )
    n = k.astype(jnp.int32) & 3  # quadrant
    odd = (n & 1) == 1
    cos, sin = jnp.where(odd, s, c), jnp.where(odd, c, s)
    return jnp.where(((n + 1) & 2) == 2, -cos, cos), jnp.where((n & 2) == 2, -sin, sin)


@_cos_sin.defjvp
def _cos_sin_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    c, s = _cos_sin(x)
    return (c, s), (-s * dx, c * dx)


def _materialise(x):
    """x, computed once: an XLA:CPU fusion boundary.

    XLA:CPU fuses a cheap elementwise producer into each of its consumers, recomputing it
    there (every FK link would recompute its whole chain, and every row the joint's cos and
    sin). It never fuses across a matrix product, so a product with the identity (exact,
    for finite x) makes x one buffer, computed once. ``lax.optimization_barrier`` does not:
    XLA:CPU drops it before fusion.
    """
    return jnp.tensordot(jnp.eye(x.shape[0], dtype=x.dtype), x, 1)


_MJ_KINDS = {2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}


def _mj_shapes(m, b: int) -> list[Shape]:
    """Collision geometry of MuJoCo body b, in the body frame."""
    out = []
    for g in range(m.ngeom):
        if int(m.geom_bodyid[g]) != b or not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        kind = _MJ_KINDS.get(int(m.geom_type[g]))
        gname = m.geom(g).name or f"geom{g}"
        if kind is None:
            raise ValueError(
                f"geom {gname!r} has type {int(m.geom_type[g])} (plane or height field), which "
                "cannot be a robot collision shape; remove it or set contype=conaffinity=0."
            )
        T = np.eye(4)
        T[:3, :3] = _quat_to_mat(m.geom_quat[g])
        T[:3, 3] = m.geom_pos[g]
        verts = faces = None
        if kind == "mesh":
            k = int(m.geom_dataid[g])
            va, vn = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
            fa, fn = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
            verts = np.asarray(m.mesh_vert[va : va + vn], float)
            faces = np.asarray(m.mesh_face[fa : fa + fn], int)
        out.append(Shape(kind, tuple(float(x) for x in m.geom_size[g]), T, verts, faces, gname))
    return out


def _self_pairs(robot: Robot) -> tuple[tuple[int, int], ...]:
    """Sphere pairs for self-collision: links at least three joints apart in the tree that do
    not already touch at q = 0 (MoveIt's "adjacent" and "default" exclusions). Links two joints
    apart share the short joint housing between them, whose capsules overlap at moderate bends."""
    if robot.n_spheres == 0:
        return ()
    chain = []
    for i in range(robot.n_links):
        path, k = [], i
        while k >= 0:
            path.append(k)
            k = robot.parents[k]
        chain.append(path)

    def joints_between(a, b):
        pa, pb = set(chain[a]), set(chain[b])
        return sum(robot.joint_of[k] >= 0 for k in pa ^ pb)

    S = np.asarray(robot.spheres(jnp.zeros(robot.dof)))
    links = robot.sphere_link
    pairs = []
    for i in range(len(links)):
        for j in range(i + 1, len(links)):
            if not (robot.sphere_moving[i] or robot.sphere_moving[j]):
                continue
            if joints_between(links[i], links[j]) < 3:
                continue
            if np.linalg.norm(S[i, :3] - S[j, :3]) <= S[i, 3] + S[j, 3]:
                continue
            pairs.append((i, j))
    # pairs whose links touch anywhere at home are dropped as a whole link pair
    touching = {
        (links[i], links[j])
        for i in range(len(links))
        for j in range(i + 1, len(links))
        if np.linalg.norm(S[i, :3] - S[j, :3]) <= S[i, 3] + S[j, 3]
    }
    return tuple(p for p in pairs if (links[p[0]], links[p[1]]) not in touching)


def _bundled(name: str) -> Path:
    return Path(str(resources.files("iamp_jax.robot") / "models" / name))


def iiwa14(base=None) -> Robot:
    """The bundled KUKA LBR iiwa 14 R820 (our MJCF, docs/design.md §6)."""
    return Robot.from_mjcf(_bundled("iiwa14.xml"), base)


def fetch_arm(base=None) -> Robot:
    """The bundled Fetch 7-DOF arm with the torso lift held at 0 (our MJCF, docs/design.md §6).

    Velocity and acceleration limits are MoveIt's planning limits
    (``fetch_moveit_config/config/joint_limits.yaml``): velocity 1.256, 1.0, 1.57, 1.5,
    1.57, 2.26, 2.26 rad/s and acceleration 1.5, 1.0, 1.5, 1.5, 1.5, 2.5, 2.5 rad/s^2 for
    shoulder pan, shoulder lift, upper-arm roll, elbow flex, forearm roll, wrist flex and
    wrist roll. The planner keeps within ``v_limits``, so it uses the planning set rather
    than the URDF's hard velocity limits (1.256, 1.454, 1.571, 1.521, 1.571, 2.268, 2.268),
    which are at or above them.
    """
    return Robot.from_mjcf(_bundled("fetch_arm.xml"), base)
