"""Bounding spheres: coverage of every bundled link and of mesh links (paper III.B)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iamp_jax import robot
from iamp_jax.robot import Shape, chain_cover, coverage_report, medial_cover
from iamp_jax.robot._robot import _bundled, _mj_shapes
from iamp_jax.robot._spheres import cover_shape


@pytest.mark.parametrize("name", ["iiwa14", "fetch_arm"])
def test_every_bundled_link_is_covered(name):
    m = mujoco.MjModel.from_xml_path(str(_bundled(f"{name}.xml")))
    n_shapes = 0
    for b in range(1, m.nbody):
        for sh in _mj_shapes(m, b):
            c, r = cover_shape(sh)
            rep = coverage_report(sh, c, r, n=8000)
            assert rep["uncovered"] == 0, (sh.name, rep)
            assert rep["excess_volume"] < 3 * rep["shape_volume"], (sh.name, rep)
            n_shapes += 1
    assert n_shapes >= 8


@pytest.mark.parametrize(
    "shape",
    [
        Shape("box", (0.2, 0.05, 0.03), np.eye(4), name="box"),
        Shape("ellipsoid", (0.12, 0.06, 0.04), np.eye(4), name="ellipsoid"),
    ],
    ids=lambda s: s.name,
)
def test_medial_cover_primitives(shape):
    c, r = medial_cover(shape)
    for seed in range(3):
        assert coverage_report(shape, c, r, seed=seed)["uncovered"] == 0


def test_medial_cover_mesh_link():
    trimesh = pytest.importorskip("trimesh")
    ring = trimesh.creation.annulus(r_min=0.03, r_max=0.06, height=0.1)  # non-convex
    T = np.eye(4)
    T[:3, 3] = [0.1, 0, 0.2]
    sh = Shape("mesh", (0.0,), T, np.asarray(ring.vertices), np.asarray(ring.faces), name="ring")
    c, r = medial_cover(sh)
    rep = coverage_report(sh, c, r)
    assert rep["uncovered"] == 0
    assert abs(rep["shape_volume"] - ring.volume) < 0.1 * ring.volume  # winding number works
    # the hole stays mostly free: a single bounding sphere would fill it
    assert not np.any(np.linalg.norm(c - T[:3, 3], axis=1) + 0 < r - 0.03)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0.02, 0.2),
    st.lists(st.floats(-0.5, 0.5), min_size=6, max_size=6),
    st.floats(0.3, 2.0),
)
def test_chain_cover_contains_capsule(radius, ends, ratio):
    p0, p1 = np.array(ends[:3]), np.array(ends[3:])
    c, r = chain_cover(p0, p1, radius, ratio)
    rng = np.random.default_rng(0)
    t = rng.uniform(size=(2000, 1))
    d = rng.normal(size=(2000, 3))
    d = d / np.linalg.norm(d, axis=1, keepdims=True) * radius * rng.uniform(0.0, 1.0, (2000, 1))
    pts = p0 + t * (p1 - p0) + d
    dist = np.linalg.norm(pts[:, None] - c[None], axis=-1)
    assert np.all(np.any(dist <= r[None] + 1e-9, axis=1))


def test_spheres_follow_their_links():
    r = robot.iiwa14()
    q = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, 7), jnp.float32)
    F = np.asarray(r.fk(q))
    S = np.asarray(jax.jit(r.spheres)(q))
    assert S.shape == (r.n_spheres, 4)
    link = np.asarray(r.sphere_link)
    ref = np.einsum("sij,sj->si", F[link, :3, :3], np.asarray(r.sphere_local)) + F[link, :3, 3]
    np.testing.assert_allclose(S[:, :3], ref, atol=1e-5)
    np.testing.assert_allclose(S[:, 3], np.asarray(r.sphere_radius))
    Q = jnp.stack([q, -q])
    assert jax.vmap(r.spheres)(Q).shape == (2, r.n_spheres, 4)
    g = jax.grad(lambda q: r.spheres(q)[-1, 0])(q)
    eps = 1e-3
    fd = (r.spheres(q.at[0].add(eps))[-1, 0] - r.spheres(q.at[0].add(-eps))[-1, 0]) / (2 * eps)
    np.testing.assert_allclose(float(g[0]), float(fd), rtol=2e-2, atol=1e-4)


def test_self_distances_match_brute_force():
    r = robot.fetch_arm()
    q = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, 7), jnp.float32)
    S = np.asarray(r.spheres(q))
    d = np.asarray(r.self_distances(jnp.asarray(S)))
    a, b = map(np.asarray, zip(*r.self_pairs))
    ref = np.linalg.norm(S[a, :3] - S[b, :3], axis=1) - S[a, 3] - S[b, 3]
    np.testing.assert_allclose(d, ref, atol=1e-5)
    # adjacent links are never checked, and home is collision-free by construction
    assert all(r.sphere_link[i] != r.sphere_link[j] for i, j in r.self_pairs)
    assert float(r.self_distances(r.spheres(jnp.zeros(7))).min()) > 0


def test_bad_geometry_is_refused():
    with pytest.raises(ValueError, match="radius > 0"):
        chain_cover(np.zeros(3), np.ones(3), 0.0)
    with pytest.raises(ValueError, match="unsupported geometry"):
        Shape("plane", (1.0,), np.eye(4), name="floor").surface(10)
