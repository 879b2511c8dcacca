"""Robot.from_urdf (pytorch-kinematics + trimesh) and batched IK."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import DATA
from iamp_jax import robot

needs_pk = pytest.mark.skipif(
    importlib.util.find_spec("pytorch_kinematics") is None, reason="needs the [urdf] extra"
)


def random_q(r, n, seed=0):
    lo, hi = np.asarray(r.q_limits[:, 0]), np.asarray(r.q_limits[:, 1])
    return np.random.default_rng(seed).uniform(lo, hi, (n, r.dof)).astype(np.float32)


@needs_pk
def test_from_urdf_agrees_with_from_mjcf():
    u = robot.Robot.from_urdf(DATA / "iiwa14.urdf")
    m = robot.iiwa14()
    assert u.dof == m.dof == 7 and u.link_names[-1] == "flange"
    np.testing.assert_allclose(np.asarray(u.q_limits), np.asarray(m.q_limits), atol=2e-4)
    np.testing.assert_allclose(np.asarray(u.v_limits), np.asarray(m.v_limits), atol=1e-4)
    Q = random_q(m, 200, seed=3)
    Fu = np.asarray(jax.vmap(u.flange)(Q))
    Fm = np.asarray(jax.vmap(m.flange)(Q))
    np.testing.assert_allclose(Fu, Fm, atol=1e-5)
    # every link frame agrees, not only the flange
    iu = [u.link_names.index(n) for n in m.link_names]
    np.testing.assert_allclose(
        np.asarray(jax.vmap(u.fk)(Q[:20]))[:, iu], np.asarray(jax.vmap(m.fk)(Q[:20])), atol=1e-5
    )
    assert u.n_spheres > 10 and np.all(np.asarray(u.sphere_radius) > 0)


@needs_pk
def test_from_urdf_mesh_links_are_covered():
    rtbdata = pytest.importorskip("rtbdata")
    from iamp_jax.robot import coverage_report, medial_cover
    from iamp_jax.robot._urdf import _urdf_collisions

    urdf = (
        Path(rtbdata.__file__).parent
        / "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
    )
    cols = _urdf_collisions(urdf.read_text(), urdf, {})
    sh = cols["link_4"][0]
    assert sh.kind == "mesh" and len(sh.faces) > 100
    c, r = medial_cover(sh)
    rep = coverage_report(sh, c, r, n=8000)
    assert rep["uncovered"] == 0 and rep["n_spheres"] < 40


@needs_pk
def test_from_urdf_errors(tmp_path):
    with pytest.raises(ValueError, match="no such URDF"):
        robot.Robot.from_urdf(tmp_path / "missing.urdf")
    text = (DATA / "iiwa14.urdf").read_text()
    bad = text.replace('<joint name="a3" type="revolute">', '<joint name="a3" type="planar">')
    (tmp_path / "p.urdf").write_text(bad)
    with pytest.raises(ValueError, match=r"joint 'a3' \(planar\) lies between base_link"):
        robot.Robot.from_urdf(tmp_path / "p.urdf")
    bad = text.replace('<joint name="a3" type="revolute">', '<joint name="a3" type="ball">')
    (tmp_path / "b.urdf").write_text(bad)
    with pytest.raises(ValueError, match="joint 'a3' has type 'ball'; URDF joint types are"):
        robot.Robot.from_urdf(tmp_path / "b.urdf")
    (tmp_path / "x.urdf").write_text(text.replace("</robot>", ""))
    with pytest.raises(ValueError, match="is not valid XML"):
        robot.Robot.from_urdf(tmp_path / "x.urdf")


def test_ik_reaches_reachable_targets():
    r = robot.iiwa14()
    Q = random_q(r, 24, seed=5) * 0.8
    F = np.asarray(jax.vmap(r.flange)(Q))
    res = robot.ik(r, F[:, :3, 3])
    assert bool(jnp.all(res.success))
    got = np.asarray(jax.vmap(r.flange)(res.q))[:, :3, 3]
    assert np.abs(got - F[:, :3, 3]).max() < 1e-3
    lo, hi = np.asarray(r.q_limits[:, 0]), np.asarray(r.q_limits[:, 1])
    assert np.all(np.asarray(res.q) >= lo - 1e-6) and np.all(np.asarray(res.q) <= hi + 1e-6)
    # with orientations, 16 seeds leave one of these four unsolved (it used to be reported
    # solved: the small-angle error vanishes at a half turn too)
    pose = robot.ik(r, F[:4, :3, 3], F[:4, :3, :3], n_seeds=64)
    assert bool(jnp.all(pose.success)) and float(pose.rotation_error.max()) < 1e-2
    got = np.asarray(jax.vmap(r.flange)(pose.q))[:, :3, :3]
    angle = np.arccos(np.clip((np.einsum("nij,nij->n", got, F[:4, :3, :3]) - 1) / 2, -1, 1))
    assert angle.max() < 1e-2


def test_ik_does_not_report_a_half_turn_as_solved():
    """A seed whose flange is a half turn about its axis from the target orientation is a
    stationary point of the small-angle orientation error: the steps stall there, and
    the result must say so."""
    r = robot.iiwa14()
    q = jnp.asarray([0.3, 0.6, -0.2, -1.2, 0.4, 0.9, 0.0], jnp.float32)
    F = np.asarray(r.flange(q))
    flip = F[:3, :3] @ np.diag([-1.0, -1.0, 1.0])  # a half turn about the flange's z
    res = robot.ik(r, F[:3, 3], flip, q_init=q, n_seeds=1, iters=30)
    assert not bool(res.success)
    assert float(res.rotation_error) > 3.0  # rad: the true angle, about pi
    ok = robot.ik(r, F[:3, 3], F[:3, :3], q_init=q, n_seeds=1)
    assert bool(ok.success) and float(ok.rotation_error) < 1e-2


def test_ik_flags_unreachable_targets():
    r = robot.iiwa14()
    res = robot.ik(r, jnp.array([[1.5, 0.0, 0.5], [0.0, 0.0, 2.0]]))
    assert not bool(jnp.any(res.success))
    assert float(res.position_error.min()) > 0.1
    with pytest.raises(ValueError, match="finite"):
        robot.ik(r, jnp.array([jnp.nan, 0, 0]))


def test_ik_rejects_bad_rotation_shape():
    r = robot.iiwa14()
    with pytest.raises(ValueError, match="rotation must be"):
        robot.ik(r, jnp.array([0.5, 0.1, 0.6]), jnp.eye(4))
