"""URDF loading for ``Robot.from_urdf``: the kinematic chain, held joints, collision shapes.

The URDF is read with the standard library's XML parser, in float64, so that nothing of
the file is lost on the way (continuous vs. revolute, mimic tags, floating joints, which
pytorch-kinematics' chain drops or rejects); pytorch-kinematics stays the FK oracle in the
tests. Meshes are read with trimesh (the ``[urdf]`` extra).

What becomes of the URDF's tree:

- **The chain**: the links on the path from ``base_link`` (default: the root) to
  ``end_link``, in that order, become the robot's links; ``end_link`` is the last one. Their
  revolute, continuous and prismatic joints become the robot's joints, in chain order,
  except locked and mimic joints, which are folded into fixed transforms.
- **Off-chain links** (wheels, a head, fingers below ``end_link``, another arm) are held at
  their default pose, and their collision geometry is kept as static geometry of the
  chain link they hang from: a head on the torso rides with the torso lift; wheels stay
  part of the base. So the arm is checked against its own base and head for
  self-collision, and every one of it counts against the person. A held joint sits at
  ``locked[name]`` if given, else at 0 clipped into its limits (floating and planar joints
  off the chain at their origin).
- Links that do not hang below ``base_link`` are dropped.

Joints:

- ``revolute``: limits in rad. Without a ``<limit>`` (or without both ``lower`` and
  ``upper``) it is treated like a continuous joint, with a warning.
- ``continuous``: no position limits in the URDF; the model uses ``+-2 pi``
  (``CONTINUOUS_LIMIT``), two full turns, because the planner's seeds, the IK seeds and
  the sweep bounds all need finite ranges. The planner does not wrap angles: a goal is
  reached as given, not modulo 2 pi.
- ``prismatic``: translation along the axis, limits in m (required: a URDF prismatic
  joint without limits is an error), velocity in m/s.
- a joint with ``lower == upper`` cannot move: it is held at that value, with a warning.
- ``mimic``: the joint follows ``multiplier * leader + offset``. Robot joints are
  independent, so a mimic joint is held, at the value its held leader implies; a mimic
  joint on the chain whose leader is a free joint is an error (lock one of the two).
- ``fixed``: a fixed link. ``floating`` / ``planar`` on the chain are an error (pick a
  ``base_link`` below them).
- Velocity limits come from ``<limit velocity>``; a missing or non-positive one is
  ``inf`` (no limit), with a warning. URDFs carry no acceleration limits: ``a_limits``
  is ``inf``; set planning limits with ``dataclasses.replace``.

Collision geometry: ``<box>``, ``<cylinder>``, ``<sphere>``, ``<capsule>`` (a common
extension) and ``<mesh>``. ``package://pkg/rel`` paths resolve through
``package_dirs[pkg]``, then ``$ROS_PACKAGE_PATH``, then against the URDF's folder and its
parents (``rel`` and ``pkg/rel``). A mesh that cannot be found or read is replaced, with a
warning, by a primitive: the link's first primitive visual geometry if it has one, else
the bounding box of a visual mesh that loads, else a sphere of ``FALLBACK_RADIUS`` (5 cm)
at the collision origin (which covers little of a real link: supply the meshes). A link
with ``<visual>`` but no ``<collision>`` elements uses its visual geometry, with a warning
(an unchecked link would be invisible to the safety bound).
"""

from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._spheres import Shape

__all__ = ["CONTINUOUS_LIMIT", "FALLBACK_RADIUS", "load_urdf"]

CONTINUOUS_LIMIT = 2 * math.pi
"""Position limit (+-, rad) given to continuous and unlimited revolute joints."""
FALLBACK_RADIUS = 0.05
"""Radius (m) of the sphere that stands in for a missing mesh without any visual."""

_MOVABLE = ("revolute", "continuous", "prismatic")
_KINDS = (*_MOVABLE, "fixed", "floating", "planar")


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    """(4, 4) child frame in the parent link frame at q = 0."""
    axis: np.ndarray
    """(3,) unit axis in the child frame."""
    lower: float | None
    upper: float | None
    velocity: float | None
    mimic: tuple[str, float, float] | None
    """(leader joint, multiplier, offset)."""


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _floats(text, n, what):
    try:
        vals = [float(x) for x in text.split()]
    except ValueError:
        vals = []
    if len(vals) != n:
        raise ValueError(f"{what} must hold {n} numbers, got {text!r}; fix the URDF.")
    return vals


def _origin(el, what) -> np.ndarray:
    """(4, 4) pose of an ``<origin xyz rpy>`` child of el (identity if absent)."""
    T = np.eye(4)
    org = el.find("origin")
    if org is not None:
        T[:3, 3] = _floats(org.get("xyz", "0 0 0"), 3, f"<origin xyz> of {what}")
        T[:3, :3] = _rpy(*_floats(org.get("rpy", "0 0 0"), 3, f"<origin rpy> of {what}"))
    return T


def _opt_float(el, key):
    return None if el is None or el.get(key) is None else float(el.get(key))


def _parse(text: str, path: Path):
    """(robot name, {link name: element}, [joints]) from the URDF text."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ValueError(f"{path} is not valid XML: {e}.") from None
    if any(
        (el.tag.startswith("{") and "xacro" in el.tag) or any("${" in v for v in el.attrib.values())
        for el in root.iter()
    ):
        raise ValueError(
            f"{path} is a xacro file; expand it first: `xacro {path.name} > robot.urdf`."
        )
    if root.tag != "robot":
        raise ValueError(f"{path} has root element <{root.tag}>, not <robot>; is it a URDF?")
    links = {}
    for el in root.findall("link"):  # direct children: <gazebo>/<transmission> hold others
        if not el.get("name"):
            raise ValueError(f"{path} has a <link> without a name; fix the URDF.")
        links[el.get("name")] = el
    joints = []
    for el in root.findall("joint"):
        name, kind = el.get("name"), el.get("type")
        if not name:
            raise ValueError(f"{path} has a <joint> without a name; fix the URDF.")
        if kind not in _KINDS:
            raise ValueError(
                f"joint {name!r} has type {kind!r}; URDF joint types are {', '.join(_KINDS)}."
            )
        par, chi = el.find("parent"), el.find("child")
        if par is None or chi is None or not par.get("link") or not chi.get("link"):
            raise ValueError(f"joint {name!r} needs <parent link=...> and <child link=...>.")
        for end in (par.get("link"), chi.get("link")):
            if end not in links:
                raise ValueError(f"joint {name!r} refers to link {end!r}, which {path} lacks.")
        ax = el.find("axis")
        axis = np.array(
            _floats(ax.get("xyz", "1 0 0"), 3, f"<axis> of joint {name!r}")
            if ax is not None
            else [1.0, 0.0, 0.0]
        )
        if kind in _MOVABLE:
            n = np.linalg.norm(axis)
            if not n > 0:
                raise ValueError(f"joint {name!r} has a zero <axis>; give it a direction.")
            axis = axis / n
        lim, mim = el.find("limit"), el.find("mimic")
        mimic = None
        if mim is not None:
            if not mim.get("joint"):
                raise ValueError(f"the <mimic> of joint {name!r} names no joint.")
            mimic = (
                mim.get("joint"),
                float(mim.get("multiplier", 1.0)),
                float(mim.get("offset", 0.0)),
            )
        joints.append(
            _Joint(
                name,
                kind,
                par.get("link"),
                chi.get("link"),
                _origin(el, f"joint {name!r}"),
                axis,
                _opt_float(lim, "lower"),
                _opt_float(lim, "upper"),
                _opt_float(lim, "velocity"),
                mimic,
            )
        )
    return root.get("name") or path.stem, links, joints


def _motion(j: _Joint, value: float) -> np.ndarray:
    """(4, 4) joint motion at a joint value (rad or m), in the child frame."""
    T = np.eye(4)
    if j.kind == "prismatic":
        T[:3, 3] = j.axis * value
    elif j.kind in ("revolute", "continuous"):
        x, y, z = j.axis
        c, s, C = np.cos(value), np.sin(value), 1 - np.cos(value)
        T[:3, :3] = [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    return T


def _limits(j: _Joint, notes: list[str]) -> tuple[float, float]:
    """Position limits (rad or m) of a movable joint."""
    if j.kind == "continuous":
        return -CONTINUOUS_LIMIT, CONTINUOUS_LIMIT
    if j.lower is None and j.upper is None:
        if j.kind == "prismatic":
            raise ValueError(
                f"prismatic joint {j.name!r} has no <limit lower upper>; add one (m) or hold "
                f"it with locked={{{j.name!r}: value}}."
            )
        notes.append(f"revolute joint {j.name!r} has no position limits: using +-2 pi")
        return -CONTINUOUS_LIMIT, CONTINUOUS_LIMIT
    lo, hi = j.lower or 0.0, j.upper or 0.0  # URDF: a missing lower / upper is 0
    if lo > hi:
        raise ValueError(f"joint {j.name!r} has lower limit {lo} > upper {hi}; fix the URDF.")
    return lo, hi


def _range(j: _Joint) -> tuple[float, float]:
    """Position range of a joint that is held (a prismatic joint without limits may take
    any value; no warnings)."""
    if j.kind == "prismatic" and j.lower is None and j.upper is None:
        return -np.inf, np.inf
    lo, hi = _limits(j, [])
    return lo, max(lo, hi)


class _Tree:
    """The URDF's links and joints, with the held value of every joint."""

    def __init__(self, text: str, path: Path, locked):
        self.path = path
        self.name, self.links, joints = _parse(text, path)
        self.joints = {j.name: j for j in joints}
        self.parent_joint: dict[str, _Joint] = {}
        self.children: dict[str, list[_Joint]] = {n: [] for n in self.links}
        for j in joints:
            if j.child in self.parent_joint:
                raise ValueError(
                    f"link {j.child!r} is the child of joints {self.parent_joint[j.child].name!r}"
                    f" and {j.name!r}; a URDF must be a tree."
                )
            self.parent_joint[j.child] = j
            self.children[j.parent].append(j)
        self.locked = {} if locked is None else dict(locked)
        self.notes: list[str] = []

    def above(self, link: str) -> list[str]:
        """Links from ``link`` up to the root, inclusive."""
        out, seen = [link], {link}
        while out[-1] in self.parent_joint:
            up = self.parent_joint[out[-1]].parent
            if up in seen:
                raise ValueError(f"the joints of {self.path} form a loop through {up!r}.")
            out.append(up)
            seen.add(up)
        return out

    def below(self, link: str) -> list[str]:
        """Links of the subtree under ``link`` (inclusive), parents first."""
        out = [link]
        for name in out:
            out += [j.child for j in self.children[name]]
        return out

    def movable_depth(self, link: str) -> int:
        """Most movable joints on a path from ``link`` down to a leaf."""
        return max(
            (int(j.kind in _MOVABLE) + self.movable_depth(j.child) for j in self.children[link]),
            default=0,
        )

    def held_value(self, j: _Joint, free: set[str], stack=()) -> float | None:
        """Value a joint is held at (None: a free robot joint)."""
        if j.name in self.locked:
            return float(self.locked[j.name])
        if j.mimic is not None and j.name not in stack:
            lead = self.joints.get(j.mimic[0])
            if lead is None:
                raise ValueError(f"joint {j.name!r} mimics {j.mimic[0]!r}, which is no joint.")
            v = self.held_value(lead, free, (*stack, j.name))
            if v is None:
                return None
            return j.mimic[1] * v + j.mimic[2]
        if j.name in free:
            return None
        if j.kind not in _MOVABLE:
            return 0.0
        lo, hi = _range(j)
        return float(np.clip(0.0, lo, hi))

    def transform(self, j: _Joint, free: set[str]) -> np.ndarray:
        """(4, 4) child in parent for a held joint."""
        v = self.held_value(j, free)
        if v is None:  # off the chain, mimicking a free joint: shown at the leader's 0
            v = j.mimic[2]
            self.notes.append(
                f"joint {j.name!r} off the chain mimics free joint {j.mimic[0]!r}: held at "
                f"{v:g} (its value at {j.mimic[0]!r} = 0)"
            )
        return j.origin @ _motion(j, v)


def _resolve_mesh(filename: str, urdf: Path, package_dirs) -> Path | None:
    """The mesh file a URDF ``filename`` points to, or None."""
    if filename.startswith("file://"):
        p = Path(filename[len("file://") :])
        return p if p.is_file() else None
    candidates = []
    if filename.startswith("package://"):
        pkg, _, rel = filename[len("package://") :].partition("/")
        if pkg in package_dirs:
            candidates.append(Path(package_dirs[pkg]) / rel)
        for root in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
            candidates.append(Path(root) / pkg / rel)
        tails = [rel, f"{pkg}/{rel}"]
    else:
        if Path(filename).is_absolute():
            return Path(filename) if Path(filename).is_file() else None
        tails = [filename]
    for folder in [urdf.parent, *urdf.parent.parents]:
        candidates += [folder / t for t in tails]
    return next((c for c in candidates if c.is_file()), None)


def _load_mesh(file: Path):
    try:
        import trimesh
    except ImportError:
        raise ValueError(
            "reading URDF collision meshes needs trimesh: pip install 'iamp-jax[urdf]'."
        ) from None
    try:
        mesh = trimesh.load(str(file), force="mesh")
        v, f = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)
    except Exception:
        return None
    return (v, f) if len(v) and len(f) else None


def _scale(g) -> np.ndarray:
    return np.array(_floats(g.get("scale", "1 1 1"), 3, "<mesh scale>"))


def _primitive(g, T, name) -> Shape | None:
    """A Shape for a primitive geometry element (None for meshes)."""
    if g.tag == "box":
        size = _floats(g.get("size", ""), 3, f"<box size> of {name}")
        return Shape("box", tuple(0.5 * s for s in size), T, name=name)
    if g.tag in ("cylinder", "capsule"):
        r, length = float(g.get("radius")), float(g.get("length"))
        return Shape(g.tag, (r, 0.5 * length), T, name=name)
    if g.tag == "sphere":
        return Shape("sphere", (float(g.get("radius")),), T, name=name)
    if g.tag == "mesh":
        return None
    raise ValueError(
        f"unsupported URDF geometry <{g.tag}> in {name}; use box, cylinder, sphere or mesh."
    )


def _geometry(el):
    geo = el.find("geometry")
    return geo[0] if geo is not None and len(geo) else None


def _stand_in(link, urdf: Path, package_dirs, T_col, name) -> tuple[Shape, str]:
    """The primitive replacing a missing collision mesh, and what it is (for the warning)."""
    for vis in link.findall("visual"):
        g = _geometry(vis)
        if g is not None and g.tag != "mesh":
            return _primitive(g, _origin(vis, name), name), f"its <visual> {g.tag}"
    for vis in link.findall("visual"):
        g = _geometry(vis)
        if g is None or g.tag != "mesh":
            continue
        file = _resolve_mesh(g.get("filename", ""), urdf, package_dirs)
        vf = None if file is None else _load_mesh(file)
        if vf is None:
            continue
        v = vf[0] * _scale(g)
        lo, hi = v.min(0), v.max(0)
        T = _origin(vis, name).copy()
        T[:3, 3] += T[:3, :3] @ (0.5 * (lo + hi))
        half = tuple(max(float(h), 1e-3) for h in 0.5 * (hi - lo))
        return Shape("box", half, T, name=name), "the bounding box of its <visual> mesh"
    T = np.eye(4)
    T[:3, 3] = T_col[:3, 3]
    what = f"a {100 * FALLBACK_RADIUS:.0f} cm sphere at the collision origin"
    return Shape("sphere", (FALLBACK_RADIUS,), T, name=name), what


def _link_shapes(link, urdf: Path, package_dirs, missing: list[str]) -> list[Shape]:
    """Collision shapes of one ``<link>`` element, in the link frame. Appends to
    ``missing`` a line per replaced mesh ("mesh ...") and the link's name if it has no
    ``<collision>``."""
    out = []
    lname = link.get("name")
    elements, tag = link.findall("collision"), "collision"
    if not elements and link.findall("visual"):
        elements, tag = link.findall("visual"), "visual"
        missing.append(lname)  # a bare link name: no <collision>, visual used
    for k, col in enumerate(elements):
        g = _geometry(col)
        name = f"{lname}/{tag}{k}"
        if g is None:
            continue
        T = _origin(col, name)
        shape = _primitive(g, T, name)
        if shape is None:
            filename = g.get("filename", "")
            file = _resolve_mesh(filename, urdf, package_dirs)
            vf = None if file is None else _load_mesh(file)
            if vf is None:
                shape, what = _stand_in(link, urdf, package_dirs, T, name)
                why = "not found" if file is None else f"unreadable ({file})"
                missing.append(f"mesh {filename!r} of link {lname!r} is {why}: using {what}")
            else:
                shape = Shape("mesh", (0.0,), T, vf[0] * _scale(g), vf[1], name)
        out.append(shape)
    return out


def _urdf_collisions(text: str, urdf: Path, package_dirs) -> dict[str, list[Shape]]:
    """Collision shapes per link name, in the link frames (every link of the URDF)."""
    _, links, _ = _parse(text, Path(urdf))
    missing: list[str] = []
    out = {n: _link_shapes(el, Path(urdf), package_dirs or {}, missing) for n, el in links.items()}
    _warn_missing(Path(urdf), missing, stacklevel=2)
    return {n: s for n, s in out.items() if s}


def _warn_missing(urdf: Path, missing: list[str], stacklevel: int) -> None:
    visual = [m for m in missing if not m.startswith("mesh ")]
    missing = [m for m in missing if m.startswith("mesh ")]
    if visual:
        missing.append(f"links {visual} have no <collision>: using their <visual> geometry")
    if missing:
        warnings.warn(
            f"{urdf.name}: collision geometry substituted (pass "
            "package_dirs={package: folder} if meshes are missing): " + "; ".join(missing) + ".",
            stacklevel=stacklevel + 1,
        )


def _names(names, limit=40) -> str:
    names = list(names)
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def _pick_chain(tree: _Tree, base_link, end_link) -> list[str]:
    """Links from ``base_link`` to ``end_link`` (defaults resolved, names checked)."""
    name = tree.path.name
    roots = [n for n in tree.links if n not in tree.parent_joint]
    if base_link is None:
        if len(roots) != 1:
            raise ValueError(
                f"{name} has {len(roots)} root links ({_names(roots)}); pass base_link=."
            )
        base_link = roots[0]
    elif base_link not in tree.links:
        raise ValueError(
            f"base_link {base_link!r} is not a link of {name}; links: {_names(tree.links)}."
        )
    tree.above(base_link)  # loop check
    if end_link is None:
        end_link = base_link
        while tree.children[end_link]:
            end_link = max(
                tree.children[end_link],
                key=lambda j: int(j.kind in _MOVABLE) + tree.movable_depth(j.child),
            ).child
    elif end_link not in tree.links:
        raise ValueError(
            f"end_link {end_link!r} is not a link of {name}; links: {_names(tree.links)}."
        )
    up = tree.above(end_link)
    if base_link not in up:
        raise ValueError(
            f"end_link {end_link!r} does not hang below base_link {base_link!r} (its root is "
            f"{up[-1]!r}); pick links on one branch of the tree."
        )
    return up[: up.index(base_link) + 1][::-1]


def _check_locked(tree: _Tree, chain: list[str], sub: list[str]) -> None:
    """Locked names are movable joints below the base link; values are numbers inside
    the limits (converted to float in place)."""
    in_sub = {tree.parent_joint[n].name: tree.parent_joint[n] for n in sub[1:]}
    bad = [n for n in tree.locked if n not in in_sub or in_sub[n].kind not in _MOVABLE]
    if bad:
        movable = [
            tree.parent_joint[n].name for n in chain[1:] if tree.parent_joint[n].kind in _MOVABLE
        ]
        raise ValueError(
            f"locked names {bad} are not movable joints below {chain[0]!r} in "
            f"{tree.path.name}; the chain's joints are {movable} (joints off the chain may be "
            "held too)."
        )
    for n, v in tree.locked.items():
        lo, hi = _range(in_sub[n])
        try:
            v = tree.locked[n] = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"locked[{n!r}] must be a number (rad or m), got {v!r}.") from None
        if not (np.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
            raise ValueError(
                f"locked[{n!r}] = {v} is outside the joint's limits [{lo:g}, {hi:g}]; pick a "
                "value inside them."
            )


def _free_joints(tree: _Tree, chain: list[str]) -> set[str]:
    """Names of the robot's joints: movable chain joints neither locked nor mimicking
    (joints with ``lower == upper`` are added to ``tree.locked``)."""
    joints = [tree.parent_joint[n] for n in chain[1:]]
    free = set()
    for j in joints:
        if j.kind in ("floating", "planar"):
            raise ValueError(
                f"joint {j.name!r} ({j.kind}) lies between base_link {chain[0]!r} and end_link "
                f"{chain[-1]!r}; pass a base_link below it (e.g. base_link={j.child!r})."
            )
        if j.kind in _MOVABLE and j.name not in tree.locked and j.mimic is None:
            lo, hi = _limits(j, tree.notes)
            if lo == hi:
                tree.notes.append(f"joint {j.name!r} has lower == upper: held at {lo:g}")
                tree.locked[j.name] = lo
            else:
                free.add(j.name)
    for j in joints:
        if j.mimic is not None and j.name not in tree.locked:
            if tree.held_value(j, free) is None:
                raise ValueError(
                    f"joint {j.name!r} mimics {j.mimic[0]!r} ({j.mimic[1]:g} x + {j.mimic[2]:g})"
                    "; iamp-jax robot joints are independent: hold one of them, e.g. "
                    f"locked={{{j.mimic[0]!r}: 0.0}}."
                )
    return free


def _chain_shapes(tree: _Tree, chain, sub, free, package_dirs) -> list[list[Shape]]:
    """Per chain link: its own collision shapes plus those of the off-chain links that
    hang from it, posed at their held joint values."""
    missing: list[str] = []
    on_chain = set(chain)
    shapes = {n: _link_shapes(tree.links[n], tree.path, package_dirs, missing) for n in chain}
    for link in sub:
        if link in on_chain:
            continue
        own = _link_shapes(tree.links[link], tree.path, package_dirs, missing)
        if not own:
            continue
        T, k = np.eye(4), link
        while k not in on_chain:
            j = tree.parent_joint[k]
            T = tree.transform(j, free) @ T
            k = j.parent
        shapes[k] += [Shape(s.kind, s.size, T @ s.pose, s.vertices, s.faces, s.name) for s in own]
    _warn_missing(tree.path, missing, stacklevel=4)
    return [shapes[n] for n in chain]


def load_urdf(path: Path, *, base_link=None, end_link=None, locked=None, package_dirs=None):
    """Parse a URDF into the keyword arguments of ``Robot._build`` (module docstring).

    Args:
      path: the .urdf file.
      base_link: the link fixed to the robot base (default: the URDF's root).
      end_link: the flange / tool link (default: the leaf below ``base_link`` with the
        most movable joints above it); it is the last link.
      locked: optional {joint name: value (rad or m)} of joints held fixed.
      package_dirs: optional {package name: folder} for ``package://`` meshes.

    Returns:
      dict of kinematic lists, joint data, per-link shapes and the model name.
    """
    tree = _Tree(path.read_text(), path, locked)
    chain = _pick_chain(tree, base_link, end_link)
    sub = tree.below(chain[0])
    _check_locked(tree, chain, sub)
    free = _free_joints(tree, chain)

    kin = dict(local=[], axis=[], anchor=[], parents=[], joint_of=[], link_names=[])
    names, types, q_lim, v_lim, no_vel = [], [], [], [], []
    for i, link in enumerate(chain):
        j = tree.parent_joint.get(link) if i > 0 else None
        kin["parents"].append(i - 1)
        kin["link_names"].append(link)
        kin["anchor"].append(np.zeros(3))
        if j is None or j.name not in free:
            kin["local"].append(np.eye(4) if j is None else tree.transform(j, free))
            kin["axis"].append(np.zeros(3))
            kin["joint_of"].append(-1)
            continue
        kin["local"].append(j.origin)
        kin["axis"].append(j.axis)
        kin["joint_of"].append(len(names))
        names.append(j.name)
        types.append(j.kind)
        q_lim.append(_limits(j, []))
        vel = j.velocity if j.velocity is not None and j.velocity > 0 else np.inf
        if vel == np.inf:
            no_vel.append(j.name)
        v_lim.append(vel)
    if not names:
        raise ValueError(
            f"the chain {chain[0]!r} -> {chain[-1]!r} of {path.name} has no free joints "
            f"(locked or held: {sorted(tree.locked)}); pick another end_link or lock less."
        )
    if no_vel:
        tree.notes.append(f"joints {no_vel} have no positive velocity limit: using inf")
    shapes = _chain_shapes(tree, chain, sub, free, package_dirs or {})
    if tree.notes:
        warnings.warn(f"{path.name}: " + "; ".join(tree.notes) + ".", stacklevel=3)
    return dict(
        **kin,
        q_limits=q_lim,
        v_limits=v_lim,
        a_limits=np.full(len(names), np.inf),
        joint_names=names,
        joint_types=types,
        shapes=shapes,
        name=path.stem,
    )
