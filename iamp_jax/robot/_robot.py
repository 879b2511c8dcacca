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

from ._spheres import Shape, cover_shape
from ._sweep import joint_axes, lever_arms, sweep_bound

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
    name: str = field(metadata=dict(static=True), default="robot")
    sphere_link: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """Link index of every collision sphere."""
    sphere_moving: tuple[bool, ...] = field(metadata=dict(static=True), default=())
    """Whether each sphere moves with some joint (spheres on the fixed base do not)."""
    local_identity: tuple[bool, ...] = field(metadata=dict(static=True), default=())
    """Whether each link's local rotation is the identity (FK skips the product)."""
    axis_code: tuple[int, ...] = field(metadata=dict(static=True), default=())
    """0-5 for joint axes +x, +y, +z, -x, -y, -z; -1 for any other axis or a fixed link."""
    anchor_zero: tuple[bool, ...] = field(metadata=dict(static=True), default=())
    self_pairs: tuple[tuple[int, int], ...] = field(metadata=dict(static=True), default=())
    """Sphere index pairs checked for self-collision (see ``_self_pairs``)."""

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
    def from_urdf(cls, path, base=None, *, end_link=None, package_dirs=None) -> Robot:
        """Parse a URDF with pytorch-kinematics (the ``[urdf]`` extra).

        Kinematics come from pytorch-kinematics' chain; collision geometry (boxes,
        cylinders, spheres, meshes read with trimesh) from the URDF's ``<collision>``
        elements. ``package://pkg/rel`` mesh paths resolve through ``package_dirs[pkg]``,
        else against the URDF's folder and its parents.

        Args:
          path: the .urdf file.
          base: optional (4, 4) base pose.
          end_link: the flange / tool link (default: the leaf with the most joints above
            it); it becomes the last link.
          package_dirs: optional {package name: folder}.
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no such URDF file: {path}")
        try:
            import pytorch_kinematics as pk
        except ImportError:
            raise ValueError(
                "Robot.from_urdf needs pytorch-kinematics: pip install 'iamp-jax[urdf]'."
            ) from None
        text = path.read_text()
        try:
            chain = pk.build_chain_from_urdf(text.encode())
        except Exception as e:
            raise ValueError(f"pytorch-kinematics could not parse {path}: {e}") from None
        collisions = _urdf_collisions(text, path, package_dirs or {})
        return cls._from_pk_chain(chain, collisions, base, end_link, path.stem)

    @classmethod
    def _from_pk_chain(cls, chain, collisions, base, end_link, name) -> Robot:
        def mat(t):
            return t.get_matrix()[0].detach().cpu().double().numpy()

        def depth(f):
            return (f.joint.joint_type != "fixed") + max((depth(c) for c in f.children), default=0)

        def contains(f, link):
            return f.link.name == link or any(contains(c, link) for c in f.children)

        root = chain._root
        if end_link is None:
            node = root
            while node.children:
                node = max(node.children, key=depth)
            end_link = node.link.name
        elif not contains(root, end_link):
            raise ValueError(f"end_link {end_link!r} is not a link of the URDF.")
        order = []

        def visit(f, parent):
            order.append((f, parent))
            me = len(order) - 1
            for c in sorted(f.children, key=lambda c: contains(c, end_link)):
                visit(c, me)

        visit(root, -1)
        kin = dict(local=[], axis=[], anchor=[], parents=[], joint_of=[], link_names=[])
        joints, limits, vlims = [], [], []
        for f, parent in order:
            j = f.joint
            if (
                not np.allclose(mat(f.link.offset), np.eye(4))
                if f.link.offset is not None
                else False
            ):
                raise ValueError(f"link {f.link.name!r} has a link offset, which is unsupported.")
            kin["local"].append(np.eye(4) if j.offset is None else mat(j.offset))
            kin["parents"].append(parent)
            kin["link_names"].append(f.link.name)
            kin["anchor"].append(np.zeros(3))
            if j.joint_type == "fixed":
                kin["axis"].append(np.zeros(3))
                kin["joint_of"].append(-1)
                continue
            if j.joint_type not in ("revolute", "continuous"):
                raise ValueError(
                    f"joint {j.name!r} (link {f.link.name!r}) is a {j.joint_type} joint; "
                    "iamp-jax robots support revolute and continuous joints (hold others "
                    "fixed in the URDF)."
                )
            ax = j.axis.detach().cpu().double().numpy()
            kin["axis"].append(ax / np.linalg.norm(ax))
            kin["joint_of"].append(len(joints))
            joints.append(j.name)
            lim = j.limits if j.limits is not None and j.joint_type == "revolute" else None
            limits.append([-np.inf, np.inf] if lim is None else [float(lim[0]), float(lim[1])])
            vl = getattr(j, "velocity_limits", None)
            vlims.append(np.inf if vl is None else float(abs(vl[1])))
        if not joints:
            raise ValueError("the URDF has no revolute joints.")
        shapes = [collisions.get(f.link.name, []) for f, _ in order]
        return cls._build(
            **kin,
            q_limits=limits,
            v_limits=vlims,
            a_limits=np.full(len(joints), np.inf),
            joint_names=joints,
            shapes=shapes,
            base=base,
            name=name,
        )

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
        local_np = np.asarray(kin["local"], np.float64)
        axis_np = np.asarray(kin["axis"], np.float64)
        anchor_np = np.asarray(kin["anchor"], np.float64)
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
            name=kin.pop("name"),
            sphere_link=tuple(link_of),
            sphere_moving=tuple(moving[i] for i in link_of),
            local_identity=tuple(bool(np.allclose(T[:3, :3], np.eye(3))) for T in local_np),
            axis_code=tuple(codes),
            anchor_zero=tuple(bool(np.allclose(a, 0)) for a in anchor_np),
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
          q: (dof,) joint angles, rad.

        Returns:
          (L, 4, 4) link frames in kinematic order; the last is the flange / tool frame.
        """
        q = jnp.asarray(q)
        if q.shape[-1:] != (self.dof,) or q.ndim != 1:
            raise ValueError(f"q must have shape ({self.dof},) for {self.name}, got {q.shape}.")
        Rs, ps = self._frames(q)
        top = jnp.concatenate([jnp.stack(Rs), jnp.stack(ps)[:, :, None]], axis=2)
        bottom = jnp.broadcast_to(jnp.eye(4, dtype=top.dtype)[3], (len(Rs), 1, 4))
        return jnp.concatenate([top, bottom], axis=1)

    def _frames(self, q):
        """Rotations (3, 3) and origins (3,) of every link, specialised on the static
        structure: identity local rotations are skipped, and a joint about a coordinate axis
        mixes two columns (4 products) instead of a 3x3 product."""
        dtype = jnp.result_type(q, self.local)
        local = self.local.astype(dtype)
        Rs, ps = [], []
        for i, (p, j) in enumerate(zip(self.parents, self.joint_of)):
            if p < 0:
                Rp, pp = self.base[:3, :3].astype(dtype), self.base[:3, 3].astype(dtype)
            else:
                Rp, pp = Rs[p], ps[p]
            pos = pp + _rot(Rp, local[i, :3, 3])
            R = Rp if self.local_identity[i] else _rotm(Rp, local[i, :3, :3])
            if j >= 0:
                code = self.axis_code[i]
                if code >= 0:
                    c, sn = jnp.cos(q[j]), jnp.sin(q[j]) * (1.0 if code < 3 else -1.0)
                    k = code % 3
                    a, b = (k + 1) % 3, (k + 2) % 3  # rotation mixes columns a and b
                    cols = [R[:, 0], R[:, 1], R[:, 2]]
                    cols[a], cols[b] = c * cols[a] + sn * cols[b], c * cols[b] - sn * cols[a]
                    Rj = jnp.stack(cols, axis=1)
                else:
                    Rj = _rotm(R, _axis_angle(self.axis[i].astype(dtype), q[j])[:3, :3])
                if not self.anchor_zero[i]:
                    an = self.anchor[i].astype(dtype)
                    pos = pos + _rot(R, an) - _rot(Rj, an)  # rotate about the anchor
                R = Rj
            Rs.append(R)
            ps.append(pos)
        return Rs, ps

    def flange(self, q):
        """(4, 4) pose of the last link (flange / tool)."""
        return self.fk(q)[-1]

    @property
    def n_spheres(self) -> int:
        return len(self.sphere_link)

    def spheres(self, q):
        """World collision spheres.

        Args:
          q: (dof,) joint angles, rad.

        Returns:
          (S, 4) sphere centres (m) and radii (m).
        """
        q = jnp.asarray(q)
        if q.shape != (self.dof,):
            raise ValueError(f"q must have shape ({self.dof},) for {self.name}, got {q.shape}.")
        return self._spheres_from_frames(*self._frames(q))

    def _spheres_from_frames(self, Rs, ps):
        local = self.sphere_local.astype(Rs[0].dtype)
        out, start = [], 0
        for link, n in _runs(self.sphere_link):  # spheres come grouped by link
            p = local[start : start + n]  # (n, 3) in the link frame
            R = Rs[link]
            out.append(ps[link] + p[:, :1] * R[:, 0] + p[:, 1:2] * R[:, 1] + p[:, 2:] * R[:, 2])
            start += n
        c = jnp.concatenate(out) if out else jnp.zeros((0, 3), local.dtype)
        return jnp.concatenate([c, self.sphere_radius[:, None].astype(c.dtype)], axis=1)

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
        Rs, ps = self._frames(q)
        sph = self._spheres_from_frames(Rs, ps)
        axes, points = joint_axes(self, Rs, ps)
        grow = sweep_bound(self, sph[:, :3], axes, points, dq.astype(sph.dtype), levers)
        return sph.at[:, 3].add(grow)

    def self_distances(self, spheres):
        """(..., P) signed distances of the self-collision pairs, m (negative: penetration).

        Args:
          spheres: (..., S, 4) from ``spheres``.

        The pair differences are one constant (P, S) +1/-1 matrix product: XLA:CPU runs it
        as one GEMM, 3x faster than gathering the pairs under vmap.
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
        d = jnp.einsum("ps,...sk->...pk", jnp.asarray(diff, dt), spheres[..., :3])
        r = jnp.einsum("ps,...s->...p", jnp.asarray(both, dt), spheres[..., 3])
        return jnp.sqrt(jnp.sum(d**2, -1) + 1e-12) - r


def _rot(R, v):
    """R (3, 3) times v (3,) as a sum of scaled columns: elementwise under vmap (XLA:CPU
    runs batched tiny dot products one matrix at a time)."""
    return R[:, 0] * v[0] + R[:, 1] * v[1] + R[:, 2] * v[2]


def _rotm(R, M):
    """R @ M for 3x3 matrices, column by column with ``_rot``."""
    return jnp.stack([_rot(R, M[:, k]) for k in range(3)], axis=1)


def _runs(seq):
    """(value, length) of consecutive runs in seq."""
    out = []
    for v in seq:
        if out and out[-1][0] == v:
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return [tuple(r) for r in out]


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


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _resolve_mesh(filename: str, urdf: Path, package_dirs) -> Path:
    rel = filename
    if filename.startswith("package://"):
        pkg, _, rel = filename[len("package://") :].partition("/")
        if pkg in package_dirs:
            return Path(package_dirs[pkg]) / rel
    elif filename.startswith("file://"):
        return Path(filename[len("file://") :])
    for folder in [urdf.parent, *urdf.parent.parents]:
        if (folder / rel).is_file():
            return folder / rel
    raise ValueError(
        f"collision mesh {filename!r} not found near {urdf}; pass package_dirs={{name: folder}}."
    )


def _urdf_collisions(text: str, urdf: Path, package_dirs) -> dict[str, list[Shape]]:
    """Collision shapes per link name from the URDF XML (meshes read with trimesh)."""
    import xml.etree.ElementTree as ET

    out: dict[str, list[Shape]] = {}
    for link in ET.fromstring(text).iter("link"):
        for k, col in enumerate(link.iter("collision")):
            T = np.eye(4)
            org = col.find("origin")
            if org is not None:
                T[:3, 3] = [float(x) for x in org.get("xyz", "0 0 0").split()]
                T[:3, :3] = _rpy(*[float(x) for x in org.get("rpy", "0 0 0").split()])
            geo = col.find("geometry")
            g = geo[0] if geo is not None and len(geo) else None
            gname = f"{link.get('name')}/collision{k}"
            if g is None:
                continue
            if g.tag == "box":
                size = tuple(0.5 * float(x) for x in g.get("size").split())
                shape = Shape("box", size, T, name=gname)
            elif g.tag == "cylinder":
                shape = Shape(
                    "cylinder",
                    (float(g.get("radius")), 0.5 * float(g.get("length"))),
                    T,
                    name=gname,
                )
            elif g.tag == "sphere":
                shape = Shape("sphere", (float(g.get("radius")),), T, name=gname)
            elif g.tag == "mesh":
                import trimesh

                file = _resolve_mesh(g.get("filename"), urdf, package_dirs)
                mesh = trimesh.load(str(file), force="mesh")
                scale = np.array([float(x) for x in g.get("scale", "1 1 1").split()])
                shape = Shape(
                    "mesh",
                    (0.0,),
                    T,
                    np.asarray(mesh.vertices) * scale,
                    np.asarray(mesh.faces),
                    gname,
                )
            else:
                raise ValueError(f"unsupported URDF collision geometry <{g.tag}> in {gname}.")
            out.setdefault(link.get("name"), []).append(shape)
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
    """The bundled KUKA LBR iiwa 14 R820 (our MJCF, DESIGN.md 6)."""
    return Robot.from_mjcf(_bundled("iiwa14.xml"), base)


def fetch_arm(base=None) -> Robot:
    """The bundled Fetch 7-DOF arm with the torso lift held at 0 (our MJCF, DESIGN.md 6)."""
    return Robot.from_mjcf(_bundled("fetch_arm.xml"), base)
