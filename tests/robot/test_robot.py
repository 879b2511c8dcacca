"""Robot FK against MuJoCo C and the ROS-Industrial iiwa URDF (docs/design.md §7)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from iamp_jax import robot
from iamp_jax.robot._robot import _bundled

MODELS = {"iiwa14": robot.iiwa14, "fetch_arm": robot.fetch_arm}


def random_q(r, n, seed=0):
    lo, hi = np.asarray(r.q_limits[:, 0]), np.asarray(r.q_limits[:, 1])
    return np.random.default_rng(seed).uniform(lo, hi, (n, r.dof)).astype(np.float32)


@pytest.mark.parametrize("name", MODELS)
def test_fk_matches_mujoco(name):
    r = MODELS[name]()
    m = mujoco.MjModel.from_xml_path(str(_bundled(f"{name}.xml")))
    d = mujoco.MjData(m)
    F = np.asarray(jax.jit(jax.vmap(r.fk))(random_q(r, 50)))
    for q, frames in zip(random_q(r, 50), F):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(frames[:, :3, 3], d.xpos[1:], atol=1e-5)
        np.testing.assert_allclose(frames[:, :3, :3].reshape(-1, 9), d.xmat[1:], atol=1e-5)


def test_iiwa_flange_matches_ros_industrial_urdf():
    if (
        importlib.util.find_spec("rtbdata") is None
        or importlib.util.find_spec("pytorch_kinematics") is None
    ):
        pytest.skip("rtb-data / pytorch-kinematics not installed")
    import pytorch_kinematics as pk
    import rtbdata
    import torch

    urdf = (
        Path(rtbdata.__file__).parent
        / "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
    )
    chain = pk.build_serial_chain_from_urdf(urdf.read_text(), "tool0")
    r = robot.iiwa14()
    Q = random_q(r, 200, seed=1)
    ref = chain.forward_kinematics(torch.tensor(Q)).get_matrix().numpy()
    ours = np.asarray(jax.vmap(r.flange)(Q))
    # the URDF has 0.44 mm x offsets at J2 and J4 that the published numbers round away
    assert np.abs(ref[:, :3, 3] - ours[:, :3, 3]).max() < 1e-3
    np.testing.assert_allclose(ref[:, :3, :3], ours[:, :3, :3], atol=1e-5)


def test_limits_and_structure():
    r = robot.iiwa14()
    assert r.dof == 7 and r.link_names[-1] == "flange"
    np.testing.assert_allclose(
        np.degrees(np.asarray(r.q_limits[:, 1])), [170, 120, 170, 120, 170, 120, 175], rtol=1e-5
    )
    np.testing.assert_allclose(np.asarray(r.v_limits)[:2], [1.4835, 1.4835], rtol=1e-5)
    f = robot.fetch_arm()
    assert f.dof == 7 and f.joint_names[0] == "shoulder_pan"
    # home pose: the iiwa flange is straight up at 0.36 + 0.42 + 0.40 + 0.126
    np.testing.assert_allclose(np.asarray(r.flange(jnp.zeros(7)))[:3, 3], [0, 0, 1.306], atol=1e-6)


def test_base_pose_and_transforms():
    r = robot.iiwa14()
    base = np.eye(4)
    base[:3, 3] = [0.5, -0.2, 0.1]
    rb = r.with_base(base)
    q = random_q(r, 3)
    np.testing.assert_allclose(
        np.asarray(rb.fk(q[0]))[:, :3, 3], np.asarray(r.fk(q[0]))[:, :3, 3] + base[:3, 3], atol=1e-6
    )
    # jit == eager, vmap == loop, grad == finite differences (float64)
    np.testing.assert_allclose(jax.jit(r.fk)(q[0]), r.fk(q[0]), atol=1e-6)
    np.testing.assert_allclose(jax.vmap(r.fk)(q)[1], r.fk(q[1]), atol=1e-6)
    with jax.enable_x64(True):
        q64 = q[0].astype(np.float64)
        g = jax.grad(lambda x: r.flange(x)[0, 3])(q64)
        eps = 1e-6
        for i in range(7):
            e = np.zeros(7)
            e[i] = eps
            fd = (float(r.flange(q64 + e)[0, 3]) - float(r.flange(q64 - e)[0, 3])) / (2 * eps)
            np.testing.assert_allclose(g[i], fd, atol=1e-6)
    # the robot is a pytree: base as a traced argument does not recompile
    f = jax.jit(lambda rob, x: rob.flange(x))
    f(r, q[0])
    f(rb, q[0])
    assert f._cache_size() == 1


def test_bad_input(tmp_path):
    r = robot.iiwa14()
    with pytest.raises(ValueError, match=r"q must have shape \(7,\)"):
        r.fk(np.zeros(6))
    with pytest.raises(ValueError, match="no such MJCF file"):
        robot.Robot.from_mjcf(tmp_path / "missing.xml")
    xml = tmp_path / "slider.xml"
    xml.write_text(
        '<mujoco><worldbody><body name="cart"><joint name="rail" type="slide" axis="1 0 0"/>'
        '<geom type="box" size="0.1 0.1 0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ValueError, match="joint 'rail' of body 'cart' is a slide joint"):
        robot.Robot.from_mjcf(xml)
    with pytest.raises(ValueError, match=r"base must be a \(4, 4\) pose"):
        r.with_base(np.eye(3))


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_batched_fk_and_spheres_equal_vmap(name):
    r = MODELS[name]()
    Q = random_q(r, 12, seed=2)
    for f in (r.fk, r.spheres):
        ref = jax.vmap(f)(Q)
        np.testing.assert_allclose(jax.jit(f)(Q), ref, atol=1e-6)  # batched path, jit
        np.testing.assert_allclose(f(Q), ref, atol=1e-6)  # batched path, eager
        np.testing.assert_allclose(
            f(Q.reshape(3, 4, r.dof)), ref.reshape(3, 4, *ref.shape[1:]), atol=1e-6
        )
        np.testing.assert_allclose(jax.jit(f)(Q[0]), f(Q[0]), atol=1e-6)  # one config, jit == eager
    with pytest.raises(ValueError, match=r"q must have shape \(7,\) or \(\.\.\., 7\)"):
        r.spheres(np.zeros((4, 6)))


def test_fast_cos_sin_matches_numpy():
    from iamp_jax.robot._robot import _cos_sin

    x = np.linspace(-50, 50, 200001, dtype=np.float32)
    c, s = jax.jit(_cos_sin)(x)
    np.testing.assert_allclose(c, np.cos(x.astype(np.float64)), atol=2e-7)
    np.testing.assert_allclose(s, np.sin(x.astype(np.float64)), atol=2e-7)
    dc, ds = jax.jacfwd(lambda v: jnp.stack(_cos_sin(v)))(jnp.float32(0.7))
    np.testing.assert_allclose([dc, ds], [-np.sin(0.7), np.cos(0.7)], atol=1e-6)
