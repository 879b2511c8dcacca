"""Robot.from_urdf on URDFs as they come: the arm chain of a mobile manipulator, locked,
prismatic, continuous and mimic joints, missing meshes; FK against pytorch-kinematics on
the real URDFs shipped in rtb-data (docs/design.md §7); the Fetch MoveIt limits."""

from __future__ import annotations

import functools
import shutil
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import DATA
from iamp_jax import robot
from iamp_jax.robot._urdf import CONTINUOUS_LIMIT, FALLBACK_RADIUS, _urdf_collisions

pk = pytest.importorskip("pytorch_kinematics", reason="needs the [urdf] extra")
torch = pytest.importorskip("torch")

MM = DATA / "mobile_manipulator.urdf"
ARM = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upperarm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
]


def load(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return robot.Robot.from_urdf(path, **kw)


@functools.cache
def mm(end_link="gripper_link", locked=()):
    """The mobile manipulator's arm, loaded once per argument set."""
    return load(MM, end_link=end_link, locked=dict(locked))


def random_q(r, n, seed=0):
    lo, hi = np.asarray(r.q_limits, np.float64).T
    return np.random.default_rng(seed).uniform(lo, hi, (n, r.dof))


def pk_frames(text, end_link, Q, base_link=""):
    """pytorch-kinematics' world frames {link: (N, 4, 4)} of a serial chain, float64."""
    chain = pk.build_serial_chain_from_urdf(text, end_link, base_link).to(dtype=torch.float64)
    out = chain.forward_kinematics(torch.tensor(Q), end_only=False)
    return chain.get_joint_parameter_names(), {k: v.get_matrix().numpy() for k, v in out.items()}


def assert_fk_matches(r, text, Q_ref, Q_ours=None, base_link=""):
    names, ref = pk_frames(text, r.link_names[-1], Q_ref, base_link)
    ours = np.asarray(jax.jit(jax.vmap(r.fk))(jnp.asarray(Q_ref if Q_ours is None else Q_ours)))
    shared = [n for n in r.link_names if n in ref]
    assert len(shared) == r.n_links  # every link of ours is a link of the chain
    for i, n in enumerate(r.link_names):
        np.testing.assert_allclose(ours[:, i], ref[n], atol=2e-5, err_msg=n)
    return names


# ---- real URDFs (rtb-data) ---------------------------------------------------------------

rtbdata = pytest.importorskip("rtbdata")
RTB = Path(rtbdata.__file__).parent / "xacro"
RTB_URDFS = [
    "abb_irb140_description/urdf/irb140.urdf",
    "kuka_description/kuka_kr16/urdf/kr16_2.urdf",
    "kuka_description/kuka_kr210/urdf/kr210l150.urdf",
    "kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf",
    "unimation_puma560_description/urdf/puma560_robot.urdf",
    "lynxmotion_al5d_description/urdf/al5d_robot.urdf",
]


@pytest.mark.parametrize("rel", RTB_URDFS, ids=lambda p: Path(p).stem)
def test_rtb_urdf_fk_matches_pytorch_kinematics(rel, tmp_path):
    """Copied away from their meshes (so loading is quick: primitives stand in, with a
    warning); FK of every link on 20 random configurations."""
    src = RTB / rel
    dst = tmp_path / src.name
    shutil.copy(src, dst)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        r = robot.Robot.from_urdf(dst)
    assert any("collision geometry substituted" in str(w.message) for w in rec)
    Q = random_q(r, 20, seed=1)
    names = assert_fk_matches(r, src.read_text(), Q)
    assert list(names) == list(r.joint_names)
    assert r.n_spheres >= r.dof  # every moving link has some geometry


def test_rtb_urdf_with_meshes():
    """The iiwa as shipped: its package:// meshes resolve next to the URDF, end_link tool0."""
    urdf = RTB / "kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is substituted
        r = robot.Robot.from_urdf(urdf, end_link="tool0")
    assert r.dof == 7 and r.link_names[-1] == "tool0" and r.n_spheres > 40
    assert r.joint_types == ("revolute",) * 7
    assert_fk_matches(r, urdf.read_text(), random_q(r, 20, seed=2))


# ---- the mobile manipulator ------------------------------------------------------------


def test_arm_chain_only():
    r = mm()
    assert r.joint_names == ("torso_lift_joint", *ARM)  # no wheels, no head
    assert r.joint_types == ("prismatic", "revolute", "revolute", "continuous") + (
        "revolute",
        "continuous",
        "revolute",
        "continuous",
    )
    assert r.link_names[0] == "base_link" and r.link_names[-1] == "gripper_link"
    assert r.n_links == 10
    lim = np.asarray(r.q_limits)
    np.testing.assert_allclose(lim[0], [0.0, 0.38615], atol=1e-6)  # m
    np.testing.assert_allclose(lim[[3, 5, 7]], [[-CONTINUOUS_LIMIT, CONTINUOUS_LIMIT]] * 3)
    np.testing.assert_allclose(np.asarray(r.v_limits)[:3], [0.1, 1.256, 1.454], rtol=1e-6)
    assert r.prismatic == (True,) + (False,) * 7
    # FK of every chain link (prismatic torso, continuous rolls) == pytorch-kinematics
    assert_fk_matches(r, MM.read_text(), random_q(r, 20, seed=3))


def test_off_chain_geometry_is_static_on_its_chain_link():
    """Wheels stay with the base, the head rides on the torso, the fingers on the
    gripper: their spheres sit where pytorch-kinematics puts those links at the default
    head / finger pose."""
    r = mm()
    link_of = np.asarray(r.sphere_link)
    torso = r.link_names.index("torso_lift_link")
    grip = r.link_names.index("gripper_link")
    q = random_q(r, 1, seed=4)[0]
    S = np.asarray(r.spheres(jnp.asarray(q, jnp.float32)))
    # the full tree in pytorch-kinematics: head and finger joints at 0
    chain = pk.build_chain_from_urdf(MM.read_text()).to(dtype=torch.float64)
    full = dict.fromkeys(chain.get_joint_parameter_names(), 0.0)
    full.update(zip(r.joint_names, q))
    F = {k: v.get_matrix().numpy()[0] for k, v in chain.forward_kinematics(full).items()}
    # the head tilt link's box centre (0.08, 0, 0.02): inside some torso-link sphere
    head = F["head_tilt_link"] @ np.array([0.08, 0.0, 0.02, 1.0])
    on_torso = S[link_of == torso]
    assert np.any(np.linalg.norm(on_torso[:, :3] - head[:3], axis=1) <= on_torso[:, 3])
    finger = F["l_gripper_finger_link"][:3, 3]
    on_grip = S[link_of == grip]
    assert np.any(np.linalg.norm(on_grip[:, :3] - finger, axis=1) <= on_grip[:, 3])
    wheel = F["r_wheel_link"][:3, 3]
    on_base = S[link_of == 0]
    assert np.any(np.linalg.norm(on_base[:, :3] - wheel, axis=1) <= on_base[:, 3])
    # the head moves with the torso lift: its spheres are moving ones
    assert all(r.sphere_moving[i] for i in np.flatnonzero(link_of == torso))
    assert not any(r.sphere_moving[i] for i in np.flatnonzero(link_of == 0))


def test_locked_torso_matches_pk_at_that_height():
    r = mm(locked=(("torso_lift_joint", 0.2),))
    assert r.joint_names == tuple(ARM)
    Q = random_q(r, 20, seed=5)
    Q_ref = np.concatenate([np.full((20, 1), 0.2), Q], axis=1)  # pk: torso as a joint
    assert_fk_matches(r, MM.read_text(), Q_ref, Q_ours=Q)
    # the locked height is folded in: 0.2 m above the unlocked model at torso = 0
    free = mm()
    up = np.asarray(r.flange(jnp.asarray(Q[0], jnp.float32)))[:3, 3]
    low = np.asarray(free.flange(jnp.asarray(np.r_[0.0, Q[0]], jnp.float32)))[:3, 3]
    np.testing.assert_allclose(up - low, [0, 0, 0.2], atol=1e-5)


def test_skewed_prismatic_axis_fk_and_jacobian(tmp_path):
    """A prismatic joint along a non-coordinate axis (the general FK branch): FK == pk and
    the flange Jacobian's torso column is the world axis (a pure translation)."""
    text = MM.read_text().replace(
        '<axis xyz="0 0 1"/><limit lower="0" upper="0.38615"',
        '<axis xyz="0.6 0 0.8"/><limit lower="-0.1" upper="0.38615"',
    )
    assert text != MM.read_text()
    path = tmp_path / "skew.urdf"
    path.write_text(text)
    r = load(path, end_link="gripper_link")
    assert r.axis_code[1] == -1
    assert_fk_matches(r, text, random_q(r, 20, seed=6))
    q = jnp.asarray(random_q(r, 1, seed=7)[0], jnp.float32)
    J = jax.jacfwd(lambda x: r.flange(x)[:3, 3])(q)
    R0 = np.asarray(r.fk(q))[1, :3, :3]  # the torso link's frame
    np.testing.assert_allclose(np.asarray(J[:, 0]), R0 @ [0.6, 0, 0.8], atol=1e-5)


def test_prismatic_sweep_bound_covers_dense_sampling():
    """The swept-sphere radius covers the centre's travel on segments that move the torso
    lift (its term is |dq| itself) together with the arm."""
    r = mm()
    L = np.asarray(r.lever_arms())
    moved = np.asarray([r.link_names[i] != "base_link" for i in r.sphere_link])
    np.testing.assert_array_equal(L[:, 0], moved.astype(np.float32))  # torso column: 1 or 0
    f = jax.jit(jax.vmap(r.spheres))
    sw = jax.jit(r.swept_spheres)
    rng = np.random.default_rng(8)
    taus = np.linspace(-1, 1, 101)
    for it in range(6):
        q = random_q(r, 1, seed=20 + it)[0]
        dq = rng.normal(0, 0.2 if it % 2 else 0.03, r.dof)
        dq[0] = 0.1 if it < 3 else 0.01  # m
        S = np.asarray(f(jnp.asarray(q + taus[:, None] * dq, jnp.float32)))
        travel = np.max(np.linalg.norm(S[:, :, :3] - S[50, :, :3], axis=-1), axis=0)
        grown = np.asarray(sw(jnp.asarray(q, jnp.float32), jnp.asarray(dq, jnp.float32)))
        bound = grown[:, 3] - np.asarray(r.sphere_radius)
        assert np.all(travel <= bound + 1e-5)
    # a pure torso move: every moving sphere travels exactly |dq|, and the bound is tight
    q = random_q(r, 1, seed=9)[0]
    dq = np.zeros(r.dof)
    dq[0] = 0.05
    grown = np.asarray(sw(jnp.asarray(q, jnp.float32), jnp.asarray(dq, jnp.float32)))
    np.testing.assert_allclose((grown[:, 3] - np.asarray(r.sphere_radius))[moved], 0.05, atol=1e-6)


def test_lever_arms_include_prismatic_travel(tmp_path):
    """A turntable with a radial slide: the sphere's distance to the turntable axis is the
    slide's extension, up to 0.8 m, though every link offset is 0."""
    (tmp_path / "slide.urdf").write_text(
        '<robot name="slide"><link name="b"/><link name="t"/>'
        '<link name="s"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>'
        '<joint name="turn" type="revolute"><parent link="b"/><child link="t"/>'
        '<axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>'
        '<joint name="slide" type="prismatic"><parent link="t"/><child link="s"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="0.8" velocity="0.2"/></joint></robot>'
    )
    r = load(tmp_path / "slide.urdf")
    assert r.joint_types == ("revolute", "prismatic")
    np.testing.assert_allclose(np.asarray(r.lever_arms()), [[0.8, 1.0]], atol=1e-6)
    q, dq = jnp.array([0.3, 0.7]), jnp.array([0.5, 0.05])
    taus = jnp.linspace(-1, 1, 201)[:, None]
    S = np.asarray(jax.vmap(r.spheres)(q + taus * dq))
    travel = np.linalg.norm(S[:, 0, :3] - S[100, 0, :3], axis=-1).max()
    bound = float(r.swept_spheres(q, dq)[0, 3]) - 0.05
    assert travel <= bound + 1e-6 and bound <= 0.5 * 0.75 + 0.05 + 1e-6


def test_ik_moves_the_prismatic_torso():
    r = mm()
    Q = random_q(r, 6, seed=10) * np.r_[1.0, [0.7] * 7]
    F = np.asarray(jax.vmap(r.flange)(jnp.asarray(Q, jnp.float32)))
    res = robot.ik(r, F[:, :3, 3])
    assert bool(jnp.all(res.success))
    lo, hi = np.asarray(r.q_limits).T
    assert np.all(np.asarray(res.q) >= lo - 1e-6) and np.all(np.asarray(res.q) <= hi + 1e-6)


def test_missing_meshes_warn_and_get_primitives():
    with pytest.warns(UserWarning, match="collision geometry substituted") as rec:
        robot.Robot.from_urdf(MM, end_link="gripper_link")
    msg = " ".join(str(w.message) for w in rec)
    assert "upperarm_roll_link_collision.STL" in msg and "using its <visual> box" in msg
    assert f"a {100 * FALLBACK_RADIUS:.0f} cm sphere" in msg and "forearm_roll_link" in msg
    assert "r_wheel_link" in msg and "<visual> cylinder" in msg
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cols = _urdf_collisions(MM.read_text(), MM, {})
    (box,) = cols["upperarm_roll_link"]  # the visual box, at the visual origin
    assert box.kind == "box" and np.allclose(box.size, [0.065, 0.055, 0.055])
    np.testing.assert_allclose(box.pose[:3, 3], [0.066, 0, 0])
    (ball,) = cols["forearm_roll_link"]
    assert ball.kind == "sphere" and ball.size == (FALLBACK_RADIUS,)


def test_mesh_resolves_through_package_dirs(tmp_path):
    stl = RTB / "kuka_description/kuka_lbr_iiwa/meshes/lbr_iiwa_14_r820/collision/link_4.stl"
    pkg = tmp_path / "pkg" / "meshes"
    pkg.mkdir(parents=True)
    shutil.copy(stl, pkg / "r_wheel_link_collision.STL")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cols = _urdf_collisions(MM.read_text(), MM, {"mm_description": tmp_path / "pkg"})
    (wheel,) = cols["r_wheel_link"]
    assert wheel.kind == "mesh" and len(wheel.faces) > 100


def test_bad_names_give_clear_messages(tmp_path):
    with pytest.raises(ValueError, match=r"end_link 'hand' is not a link of .*links: base_link"):
        load(MM, end_link="hand")
    with pytest.raises(ValueError, match="base_link 'chassis' is not a link"):
        load(MM, base_link="chassis")
    with pytest.raises(ValueError, match="end_link 'head_tilt_link' does not hang below base_link"):
        load(MM, base_link="shoulder_pan_link", end_link="head_tilt_link")
    with pytest.raises(
        ValueError, match=r"locked names \['torso'\] are not movable joints.*'torso_lift_joint'"
    ):
        load(MM, end_link="gripper_link", locked={"torso": 0.2})
    with pytest.raises(ValueError, match=r"\['gripper_axis'\] are not movable"):
        load(MM, end_link="gripper_link", locked={"gripper_axis": 0.0})
    with pytest.raises(
        ValueError, match=r"locked\['torso_lift_joint'\] = 0.5 is outside .*0.38615"
    ):
        load(MM, end_link="gripper_link", locked={"torso_lift_joint": 0.5})
    with pytest.raises(ValueError, match="no free joints"):
        load(MM, end_link="torso_lift_link", locked={"torso_lift_joint": 0.1})


def test_base_link_and_off_chain_locks():
    """base_link re-roots the model at the torso; a locked head joint poses the head's
    static geometry."""
    r = load(MM, base_link="torso_lift_link", end_link="gripper_link")
    assert r.joint_names == tuple(ARM) and r.link_names[0] == "torso_lift_link"
    assert_fk_matches(r, MM.read_text(), random_q(r, 5, seed=11), base_link="torso_lift_link")
    a = mm()
    b = load(MM, end_link="gripper_link", locked={"head_pan_joint": 1.0})
    assert a.joint_names == b.joint_names
    torso = a.link_names.index("torso_lift_link")
    on_a, on_b = (np.asarray(x.sphere_link) == torso for x in (a, b))
    # the head's box turned by 1 rad about the pan axis, on the torso link at q = 0
    chain = pk.build_chain_from_urdf(MM.read_text()).to(dtype=torch.float64)
    th = dict.fromkeys(chain.get_joint_parameter_names(), 0.0)
    for pan in (0.0, 1.0):
        th["head_pan_joint"] = pan
        F = {k: v.get_matrix().numpy()[0] for k, v in chain.forward_kinematics(th).items()}
        head = (F["head_tilt_link"] @ [0.08, 0.0, 0.02, 1.0])[:3]
        S = np.asarray((a if pan == 0 else b).spheres(jnp.zeros(a.dof)))
        S = S[on_a if pan == 0 else on_b]
        assert np.any(np.linalg.norm(S[:, :3] - head, axis=1) <= S[:, 3]), pan
    # nothing else moved
    np.testing.assert_array_equal(
        np.asarray(a.sphere_local)[~on_a], np.asarray(b.sphere_local)[~on_b]
    )
    assert not np.array_equal(np.asarray(a.sphere_local)[on_a], np.asarray(b.sphere_local)[on_b])


def test_mimic_continuous_and_unlimited_joints(tmp_path):
    text = MM.read_text()
    # a finger as end_link: its mimic partner is off the chain; the left finger is a joint
    r = load(MM, end_link="r_gripper_finger_link")
    assert r.joint_names[-1] == ARM[-1] and "r_gripper_finger_joint" not in r.joint_names
    # ... a mimic joint on the chain follows its held leader
    r = load(MM, end_link="r_gripper_finger_link", locked={"l_gripper_finger_joint": 0.03})
    q = jnp.zeros(r.dof)
    F = np.asarray(r.fk(q))
    np.testing.assert_allclose(
        F[-1, :3, 3] - F[-2, :3, 3], F[-2, :3, :3] @ [0, -0.045425, 0], atol=1e-6
    )
    # a mimic on the chain whose leader is a free chain joint: an error saying what to do
    chained = text.replace(
        '<parent link="gripper_link"/><child link="r_gripper_finger_link"/>',
        '<parent link="l_gripper_finger_link"/><child link="r_gripper_finger_link"/>',
    )
    (tmp_path / "m.urdf").write_text(chained)
    with pytest.raises(ValueError, match=r"mimics 'l_gripper_finger_joint'.*locked="):
        load(tmp_path / "m.urdf", end_link="r_gripper_finger_link")
    # a revolute joint without <limit>: +-2 pi with a warning; no velocity: inf
    nolim = text.replace(
        '<axis xyz="0 1 0"/><limit lower="-2.251" upper="2.251" effort="66.18" velocity="1.521"/>',
        '<axis xyz="0 1 0"/>',
    )
    (tmp_path / "n.urdf").write_text(nolim)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        r = robot.Robot.from_urdf(tmp_path / "n.urdf", end_link="gripper_link")
    assert any("'elbow_flex_joint' has no position limits" in str(w.message) for w in rec)
    i = r.joint_names.index("elbow_flex_joint")
    np.testing.assert_allclose(np.asarray(r.q_limits[i]), [-CONTINUOUS_LIMIT, CONTINUOUS_LIMIT])
    assert np.isinf(float(r.v_limits[i]))
    # a floating joint on the chain, a prismatic joint without limits
    fl = text.replace(
        'name="torso_lift_joint" type="prismatic"', 'name="torso_lift_joint" type="floating"'
    )
    (tmp_path / "f.urdf").write_text(fl)
    with pytest.raises(
        ValueError, match=r"'torso_lift_joint' \(floating\).*base_link='torso_lift_link'"
    ):
        load(tmp_path / "f.urdf", end_link="gripper_link")
    pl = text.replace('<limit lower="0" upper="0.38615" effort="450" velocity="0.1"/>', "")
    (tmp_path / "p.urdf").write_text(pl)
    with pytest.raises(ValueError, match="prismatic joint 'torso_lift_joint' has no <limit"):
        load(tmp_path / "p.urdf", end_link="gripper_link")
    # ... which a lock fixes
    assert (
        load(tmp_path / "p.urdf", end_link="gripper_link", locked={"torso_lift_joint": 0.1}).dof
        == 7
    )


def test_xacro_is_refused(tmp_path):
    x = tmp_path / "arm.urdf.xacro"
    x.write_text(
        '<robot name="a" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:property name="l" value="0.3"/><link name="b"/></robot>'
    )
    with pytest.raises(ValueError, match="xacro file; expand it first"):
        robot.Robot.from_urdf(x)


# ---- Fetch -----------------------------------------------------------------------------


def test_fetch_moveit_limits():
    f = robot.fetch_arm()
    assert f.joint_names == (
        "shoulder_pan",
        "shoulder_lift",
        "upperarm_roll",
        "elbow_flex",
        "forearm_roll",
        "wrist_flex",
        "wrist_roll",
    )
    # fetch_moveit_config/config/joint_limits.yaml
    np.testing.assert_allclose(np.asarray(f.a_limits), [1.5, 1.0, 1.5, 1.5, 1.5, 2.5, 2.5])
    np.testing.assert_allclose(
        np.asarray(f.v_limits), [1.256, 1.0, 1.57, 1.5, 1.57, 2.26, 2.26], rtol=1e-6
    )
