"""Bounding spheres for link geometry (paper III.B, "generated using the medial axis").

Every link's collision geometry ``R_i`` is covered by spheres ``B_ij`` with
``R_i subset of union_j B_ij``:

- capsules, cylinders and spheres get an exact chain along their axis. Equal spheres of
  radius ``rho = sqrt(r^2 + (s/2)^2)`` spaced ``s`` apart on the axis contain every point
  within ``r`` of the axis segment (the worst point is midway between two centres);
- boxes, ellipsoids and meshes get a medial-axis cover: interior voxel centres carry their
  distance to the surface (a discrete medial-axis transform); a greedy set cover picks the
  centre that covers the most uncovered surface samples with radius ``d + tau``, then each
  chosen sphere shrinks to the farthest sample it was assigned. With ``tau >= sqrt(3) h``
  (h: voxel size) every surface sample is coverable, so the cover always terminates.

All of it is numpy, run once at load time. Geometry frames are link frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Shape",
    "chain_cover",
    "medial_cover",
    "cover_shape",
    "coverage_report",
]


@dataclass(frozen=True)
class Shape:
    """One piece of collision geometry in its link frame.

    kind is "sphere", "capsule", "cylinder", "box", "ellipsoid" or "mesh". ``size``
    follows MuJoCo: sphere (r,), capsule / cylinder (r, half_length), box (half extents),
    ellipsoid (semi-axes). ``pose`` is the (4, 4) geometry frame in the link frame; capsule
    and cylinder axes are its z axis. Meshes carry ``vertices`` (V, 3) and ``faces`` (F, 3)
    in the geometry frame.
    """

    kind: str
    size: tuple[float, ...]
    pose: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    name: str = ""

    # ---- sampling (geometry frame) ----------------------------------------------------

    def surface(self, n: int, seed: int = 0) -> np.ndarray:
        """(n', 3) points on the surface, in the link frame (random plus structured)."""
        rng = np.random.default_rng(seed)
        k = self.kind
        if k in ("sphere", "ellipsoid"):
            d = rng.normal(size=(n, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            semi = np.full(3, self.size[0]) if k == "sphere" else np.asarray(self.size[:3])
            p = d * semi
        elif k == "capsule":
            r, h = self.size[:2]
            d = rng.normal(size=(n, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            z = rng.uniform(-h, h, n)
            side = np.c_[r * d[:, :2] / np.linalg.norm(d[:, :2], axis=1, keepdims=True), z]
            cap = r * d + np.c_[np.zeros((n, 2)), np.where(d[:, 2] >= 0, h, -h)]
            p = np.where(rng.uniform(size=(n, 1)) < h / (h + r), side, cap)
        elif k == "cylinder":
            r, h = self.size[:2]
            a = rng.uniform(0, 2 * np.pi, n)
            side = np.c_[r * np.cos(a), r * np.sin(a), rng.uniform(-h, h, n)]
            rr = r * np.sqrt(rng.uniform(size=n))
            disk = np.c_[rr * np.cos(a), rr * np.sin(a), np.where(rng.uniform(size=n) < 0.5, h, -h)]
            rim = np.c_[r * np.cos(a), r * np.sin(a), np.where(a < np.pi, h, -h)]
            p = np.concatenate([side, disk, rim])
        elif k == "box":
            e = np.asarray(self.size[:3])
            u = rng.uniform(-1, 1, (n, 3))
            ax = rng.integers(0, 3, n)
            u[np.arange(n), ax] = np.sign(u[np.arange(n), ax])
            corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T
            p = np.concatenate([u, corners]) * e
        elif k == "mesh":
            v, f = self.vertices, self.faces
            tri = v[f]  # (F, 3, 3)
            area = 0.5 * np.linalg.norm(
                np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1
            )
            i = rng.choice(len(f), n, p=area / area.sum())
            a, b = rng.uniform(size=(2, n))
            flip = a + b > 1
            a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
            t = tri[i]
            p = t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])
            p = np.concatenate([p, v])
        else:
            raise ValueError(f"unsupported geometry kind {k!r} for {self.name!r}.")
        return _apply(self.pose, p)

    def contains(self, p_link: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, 3) in the link frame that lie inside the solid."""
        p = _apply(np.linalg.inv(self.pose), p_link)
        k = self.kind
        if k == "box":
            return np.all(np.abs(p) <= np.asarray(self.size[:3]), axis=1)
        if k == "ellipsoid":
            return np.sum((p / np.asarray(self.size[:3])) ** 2, axis=1) <= 1
        if k == "sphere":
            return np.linalg.norm(p, axis=1) <= self.size[0]
        if k == "capsule":
            z = np.clip(p[:, 2], -self.size[1], self.size[1])
            return np.linalg.norm(p - np.c_[0 * z, 0 * z, z], axis=1) <= self.size[0]
        if k == "cylinder":
            r, h = self.size[:2]
            return (np.linalg.norm(p[:, :2], axis=1) <= r) & (np.abs(p[:, 2]) <= h)
        if k == "mesh":
            return _winding_number(p, self.vertices[self.faces]) > 0.5
        raise ValueError(f"unsupported geometry kind {k!r}.")

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo, hi) in the link frame."""
        s = self.surface(2000, seed=1)
        return s.min(0), s.max(0)


def _apply(T, p):
    return p @ T[:3, :3].T + T[:3, 3]


def _winding_number(p, tri):
    """Generalised winding number (Jacobson et al. 2013) of points (N, 3) w.r.t. triangles."""
    out = np.zeros(len(p))
    for s in range(0, len(p), 512):
        a, b, c = (tri[None, :, k] - p[s : s + 512, None] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("nfi,nfi->nf", a, b) * lc
            + np.einsum("nfi,nfi->nf", b, c) * la
            + np.einsum("nfi,nfi->nf", c, a) * lb
        )
        out[s : s + 512] = np.sum(np.arctan2(det, den), axis=1) / (2 * np.pi)
    return np.abs(out)


def chain_cover(p0, p1, radius: float, spacing_ratio: float = 1.0):
    """Exact sphere chain for the swept sphere (capsule) between p0 and p1.

    Spheres are centred on the segment, ``s <= spacing_ratio * radius`` apart, with radius
    ``sqrt(r^2 + (s/2)^2)``. For a cylinder pass its end-cap centres: the chain then also
    covers the rims, which lie within ``r`` of the axis.

    Returns:
      centres (n, 3), radii (n,).
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    if not radius > 0 or not spacing_ratio > 0 or p0.shape != (3,) or p1.shape != (3,):
        raise ValueError("chain_cover needs (3,) end points, radius > 0 and spacing_ratio > 0.")
    L = float(np.linalg.norm(p1 - p0))
    n = max(1, int(np.ceil(L / (spacing_ratio * radius)))) + 1 if L > 0 else 1
    t = np.linspace(0.0, 1.0, n)
    s = L / (n - 1) if n > 1 else 0.0
    centres = p0 + t[:, None] * (p1 - p0)
    return centres, np.full(n, np.sqrt(radius**2 + (s / 2) ** 2))


def medial_cover(shape: Shape, voxel: float | None = None, n_surface: int = 3000, seed: int = 0):
    """Medial-axis sphere cover of a solid (boxes, ellipsoids, meshes).

    Args:
      shape: the geometry.
      voxel: voxel size h (default: 1/12 of the largest extent).
      n_surface: surface samples to cover.

    Returns:
      centres (n, 3), radii (n,) in the link frame, covering every surface sample.
    """
    surf = shape.surface(n_surface, seed)
    lo, hi = surf.min(0), surf.max(0)
    h = voxel or float((hi - lo).max()) / 12
    axes = [
        np.arange(a + h / 2, b, h) if b - a > h else np.array([(a + b) / 2]) for a, b in zip(lo, hi)
    ]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inside = grid[shape.contains(grid)]
    if len(inside) == 0:  # thinner than one voxel: fall back to the sample centroid
        inside = surf.mean(0, keepdims=True)
    # distance of each candidate to the (sampled) surface: the discrete medial radius
    d = np.min(np.linalg.norm(inside[:, None] - surf[None, ::4], axis=-1), axis=1)
    dist = np.linalg.norm(inside[:, None] - surf[None], axis=-1)  # (C, N)
    tau = np.sqrt(3.0) * h
    reach = dist <= (d + tau)[:, None]
    # guarantee: every sample is within d + tau of some candidate (the nearest one)
    nearest = np.argmin(dist - d[:, None], axis=0)
    reach[nearest, np.arange(len(surf))] = True
    uncovered = np.ones(len(surf), bool)
    chosen = []
    while uncovered.any():
        gain = (reach & uncovered).sum(1)
        c = int(np.argmax(gain))
        chosen.append(c)
        uncovered &= ~reach[c]
    chosen = np.array(chosen)
    centres = inside[chosen]
    owner = chosen[np.argmin(np.where(reach[chosen], dist[chosen], np.inf), axis=0)]
    radii = np.array([dist[c, owner == c].max(initial=0.0) for c in chosen])
    radii = np.maximum(radii, d[chosen])
    # between samples the surface may poke out: grow the nearest sphere to cover fresh,
    # denser samples until a whole round finds nothing uncovered
    for k in range(1, 11):
        fresh = shape.surface(4 * n_surface, seed + 1000 * k)
        gap = np.linalg.norm(fresh[:, None] - centres[None], axis=-1) - radii[None]
        out = np.min(gap, axis=1) > 0
        if not out.any():
            break
        j = np.argmin(gap[out], axis=1)
        np.maximum.at(radii, j, radii[j] + gap[out][np.arange(out.sum()), j])
    return centres, radii * 1.01 + 1e-3  # margin (1%, 1 mm) for what the samples missed


def cover_shape(shape: Shape, spacing_ratio: float = 1.0):
    """Spheres covering one shape: exact chains for round primitives, medial cover else."""
    T = shape.pose
    if shape.kind == "sphere":
        return T[None, :3, 3].copy(), np.array([shape.size[0]])
    if shape.kind in ("capsule", "cylinder"):
        r, h = shape.size[:2]
        ends = _apply(T, np.array([[0, 0, -h], [0, 0, h]]))
        return chain_cover(ends[0], ends[1], r, spacing_ratio)
    return medial_cover(shape)


def coverage_report(shape: Shape, centres, radii, n: int = 20000, seed: int = 3) -> dict:
    """Coverage check and excess volume of a sphere cover.

    Returns:
      dict with ``n_spheres``, ``uncovered`` (surface samples outside every sphere),
      ``shape_volume`` and ``excess_volume`` (volume of the union outside the shape), m^3,
      both by Monte Carlo over the cover's bounding box.
    """
    centres, radii = np.asarray(centres), np.asarray(radii)
    surf = shape.surface(n // 4, seed)
    dist = np.linalg.norm(surf[:, None] - centres[None], axis=-1)
    uncovered = int(np.sum(~np.any(dist <= radii[None] + 1e-9, axis=1)))
    lo, hi = (centres - radii[:, None]).min(0), (centres + radii[:, None]).max(0)
    rng = np.random.default_rng(seed)
    pts = rng.uniform(lo, hi, (n, 3))
    in_union = np.any(np.linalg.norm(pts[:, None] - centres[None], axis=-1) <= radii, axis=1)
    in_shape = shape.contains(pts)
    box = float(np.prod(hi - lo))
    return dict(
        n_spheres=len(radii),
        uncovered=uncovered,
        shape_volume=box * float(in_shape.mean()),
        excess_volume=box * float((in_union & ~in_shape).mean()),
    )
