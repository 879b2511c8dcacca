"""The MuJoCo scene: robot-human contacts and distances, FK agreement, filtering, inputs,
position control and offscreen rendering."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax import sim
from iamp_jax.human import KINECT_UPPER_10

J = {name: i for i, name in enumerate(KINECT_UPPER_10.joints)}
Q = np.array([0.3, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
LINK5_RADIUS, HAND_RADIUS = 0.065, 0.05  # iiwa14.xml link5_geom, KINECT_UPPER_10 hand


@pytest.fixture(scope="module")
def scene():
    return sim.Scene.build("iiwa14")


def far_pose():
    """Every joint 3 m away from the robot, 5 cm apart."""
    return np.array([3.0, 0.0, 0.3]) + np.arange(10)[:, None] * [0.0, 0.05, 0.0]


def forearm(scene, q=Q):
    """A point on the iiwa forearm axis (link5, z = 0.2 m in its frame), the axis, and a
    unit normal to it, from the project FK."""
    T = np.asarray(scene.robot.fk(q), np.float64)[scene.robot.link_names.index("link5")]
    axis = T[:3, 2]
    n = np.cross(axis, [0.0, 0.0, 1.0])
    return T[:3, :3] @ [0.0, 0.0, 0.2] + T[:3, 3], axis, n / np.linalg.norm(n)


def arm_pose(wrist, hand, elbow):
    pose = far_pose()
    pose[J["wrist_right"]], pose[J["hand_right"]], pose[J["elbow_right"]] = wrist, hand, elbow
    return pose


def test_hand_through_forearm_touches_and_20cm_away_does_not(scene):
    scene.set_robot(Q)
    p, axis, n = forearm(scene)
    # the hand capsule crosses the forearm axis at right angles
    scene.set_human(arm_pose(p - 0.05 * n, p + 0.05 * n, p - 0.30 * n))
    c, d = scene.contacts(), scene.min_distance()
    assert c.collision and c.n_human > 0
    assert ("robot/link5_geom", "human/wrist_right-hand_right") in c.pairs
    assert c.penetration == pytest.approx(LINK5_RADIUS + HAND_RADIUS, abs=2e-3)
    assert d.distance == pytest.approx(-(LINK5_RADIUS + HAND_RADIUS), abs=2e-3)
    assert d.robot_geom == "robot/link5_geom"
    # 20 cm off the axis, parallel to it: the analytic gap is 0.20 - r_link - r_hand
    q = p + 0.20 * n
    scene.set_human(arm_pose(q - 0.05 * axis, q + 0.05 * axis, q + 0.25 * n))
    c, d = scene.contacts(), scene.min_distance()
    assert not c.collision and c.n_human == 0 and c.pairs == () and c.penetration == 0.0
    assert d.distance == pytest.approx(0.20 - LINK5_RADIUS - HAND_RADIUS, abs=0.01)
    assert d.robot_geom == "robot/link5_geom" and d.human_geom.startswith("human/")
    # the nearest points are on the two surfaces
    assert np.linalg.norm(d.points[1] - d.points[0]) == pytest.approx(d.distance, abs=1e-6)


def test_contacts_agree_with_distance_sign(scene):
    scene.set_robot(Q)
    p, axis, n = forearm(scene)
    rng = np.random.default_rng(0)
    b = np.cross(axis, n)
    seen = set()
    for off in rng.uniform(0.02, 0.25, 24):
        q = p + off * n
        scene.set_human(arm_pose(q - 0.05 * b, q + 0.05 * b, q + 0.3 * n))
        d = scene.min_distance().distance
        if abs(d) > 2e-3:
            assert scene.contacts().collision == (d < 0), (off, d)
            seen.add(d < 0)
    assert seen == {True, False}


def test_segment_length_updates_reach_collision(scene):
    """The forearm capsule starts with half-length 0.1 m; it only reaches the robot if the
    new half-length (0.26 m) is what MuJoCo collides."""
    scene.set_robot(Q)
    p, axis, n = forearm(scene)
    wrist = p + 0.08 * n
    pose = arm_pose(wrist, wrist + 0.1 * n + 0.1 * axis, p + 0.60 * n)
    scene.set_human(pose)
    assert ("robot/link5_geom", "human/elbow_right-wrist_right") in scene.contacts().pairs
    g = scene.human_geoms[KINECT_UPPER_10.segments.index((J["elbow_right"], J["wrist_right"]))]
    assert scene.model.geom_size[g, 1] == pytest.approx(0.26)


def test_invalid_joints_keep_the_previous_pose(scene):
    scene.set_robot(Q)
    p, _, n = forearm(scene)
    scene.set_human(arm_pose(p - 0.05 * n, p + 0.05 * n, p - 0.30 * n))
    before = scene.data.mocap_pos.copy(), scene.model.geom_size.copy()
    moved = far_pose() + [0.5, 0.0, 0.0]
    moved[J["wrist_right"]] = np.nan
    scene.set_human(moved)  # segments through the wrist stay in the robot
    assert scene.contacts().collision
    for k, (a, b) in enumerate(KINECT_UPPER_10.segments):
        keep = J["wrist_right"] in (a, b)
        same = np.allclose(
            scene.data.mocap_pos[scene._seg_mocap[k]], before[0][scene._seg_mocap[k]]
        )
        assert same == keep, KINECT_UPPER_10.segments[k]
    # a whole-skeleton dropout changes nothing; a valid mask acts like NaN
    snapshot = scene.data.mocap_pos.copy()
    scene.set_human(np.full((10, 3), np.nan))
    scene.set_human(far_pose(), valid=np.zeros(10, bool))
    np.testing.assert_array_equal(scene.data.mocap_pos, snapshot)
    scene.set_human(far_pose())
    assert not scene.contacts().collision


@pytest.mark.parametrize("name", ["iiwa14", "fetch"])
def test_link_frames_equal_project_fk(name):
    scene = sim.Scene.build(name)
    lim = np.asarray(scene.robot.q_limits, np.float64)
    q = np.random.default_rng(1).uniform(np.maximum(lim[:, 0], -3), np.minimum(lim[:, 1], 3))
    scene.set_robot(q)
    np.testing.assert_allclose(scene.q, q)
    fk = np.asarray(scene.robot.fk(q), np.float64)
    np.testing.assert_allclose(scene.link_frames(), fk, atol=2e-6)
    # and straight from MuJoCo's data, by body name
    i = scene.robot.link_names.index(scene.robot.link_names[-1])
    b = scene.model.body("robot/" + scene.robot.link_names[-1]).id
    np.testing.assert_allclose(scene.data.xpos[b], fk[i, :3, 3], atol=2e-6)


def test_fetch_mount():
    scene = sim.Scene.build("fetch")
    np.testing.assert_allclose(scene.robot.base, sim.FETCH_BASE, atol=1e-7)
    lift = scene.link_frames()[scene.robot.link_names.index("shoulder_lift"), :3, 3]
    np.testing.assert_allclose(lift, [-0.25035, 0.0, 0.30001], atol=1e-4)
    c = scene.contacts()
    assert c.n_environment == 0 and c.n_human == 0


def test_robot_table_contacts_are_not_human_contacts(scene):
    scene.set_robot([0.0, 2.09, 0.0, 0.0, 0.0, 0.0, 0.0])  # arm down through the table
    pose = far_pose()
    pose[J["hand_right"]], pose[J["wrist_right"]] = [0.7, 0.15, 0.03], [0.75, 0.15, 0.05]
    scene.set_human(pose)  # the hand capsule sinks 2 cm into the table top
    c = scene.contacts()
    assert c.n_environment > 0 and any(o == "table" for _, o in c.environment_pairs)
    assert c.n_human == 0 and not c.collision and c.pairs == ()
    # no human-table contact is generated at all
    geoms = np.asarray(scene.data.contact.geom[: scene.data.ncon]).reshape(-1, 2)
    assert not np.isin(geoms, scene.human_geoms).any()
    scene.set_robot(Q)
    assert scene.contacts().n_environment == 0


def test_fixed_base_collides_with_the_person(scene):
    """MuJoCo skips mocap-vs-world-welded pairs; explicit pairs restore them."""
    scene.set_robot(Q)
    scene.set_human(arm_pose([0.0, -0.15, 0.05], [0.0, 0.15, 0.05], [0.0, -0.4, 0.05]))
    assert ("robot/base_geom", "human/wrist_right-hand_right") in scene.contacts().pairs


def test_min_distance_beyond_range(scene):
    scene.set_human(far_pose())
    d = scene.min_distance(max_distance=0.5)
    assert d.distance == 0.5 and d.robot_geom is None and d.points is None
    with pytest.raises(ValueError, match="max_distance must be > 0"):
        scene.min_distance(0.0)


def test_objects(scene):
    assert scene.n_objects == 4
    new = scene.objects + [0.0, 0.0, 0.1]
    scene.set_objects(new)
    np.testing.assert_allclose(scene.objects, new)
    with pytest.raises(ValueError, match=r"positions must have shape \(4, 3\)"):
        scene.set_objects(np.zeros((3, 3)))


def test_bad_inputs(scene, tmp_path):
    with pytest.raises(ValueError, match=r"q must have shape \(7,\)"):
        scene.set_robot(np.zeros(6))
    with pytest.raises(ValueError, match="q contains NaN"):
        scene.set_robot([0, 0, np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"pose must have shape \(10, 3\)"):
        scene.set_human(np.zeros((9, 3)))
    with pytest.raises(ValueError, match=r"valid must have shape \(10,\)"):
        scene.set_human(np.zeros((10, 3)), valid=np.ones(9, bool))
    with pytest.raises(ValueError, match="build the scene with"):
        scene.step_to(np.zeros(7), 10)
    with pytest.raises(ValueError, match="unknown robot 'ur5'; choose 'iiwa14' or 'fetch'"):
        sim.Scene.build("ur5")
    with pytest.raises(ValueError, match="unknown mode 'torque'"):
        sim.Scene.build(mode="torque")
    with pytest.raises(ValueError, match=r"objects must have shape \(n, 3\)"):
        sim.Scene.build(objects=np.zeros(3))
    with pytest.raises(ValueError, match="base must be a finite"):
        sim.Scene.build(base=np.eye(3))
    with pytest.raises(ValueError, match="needs at least one frame"):
        sim.write_gif([], tmp_path / "a.gif")
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        sim.write_gif([np.zeros((4, 4, 3))], tmp_path / "a.gif")


def test_position_mode_tracks_the_target():
    scene = sim.Scene.build("iiwa14", mode="position", timestep=0.01)
    target = np.array([0.3, 0.5, 0.2, -1.0, 0.1, 0.6, 0.0])
    q = scene.step_to(target, 150)
    np.testing.assert_allclose(q, target, atol=5e-3)
    scene.set_robot(np.zeros(7))  # holds where it is put
    np.testing.assert_allclose(scene.step_to(np.zeros(7), 50), 0.0, atol=1e-3)


def test_velocity_feed_forward_removes_the_lag():
    """A ramp of 1 rad/s on every joint: the plain position command lags by about
    kv / kp x 1 rad/s; with the velocity feed-forward the lag is a fraction of that."""
    lags = {}
    for ff in (False, True):
        scene = sim.Scene.build("iiwa14", mode="position", timestep=0.002)
        scene.set_robot(np.zeros(7))
        qd = np.full(7, 0.5)
        for k in range(1, 301):  # 0.6 s
            ref = qd * k * 0.002
            q = scene.step_to(ref, 1, qd_target=qd if ff else None)
        lags[ff] = float(np.max(np.abs(q - ref)))
    assert lags[False] > 0.02  # kv / kp = 0.1 s at 0.5 rad/s
    assert lags[True] < 0.25 * lags[False], lags
    with pytest.raises(ValueError, match="qd_target must have shape"):
        scene.step_to(np.zeros(7), 1, qd_target=np.zeros(3))


def test_render_and_gif(scene, tmp_path):
    try:
        sim.check_offscreen()
    except sim.OffscreenUnavailable as e:
        pytest.skip(str(e))
    from PIL import Image

    scene.set_human(far_pose())
    with scene.renderer(120, 160) as r:
        scene.set_robot(np.zeros(7))
        a = r.render()
        scene.set_robot(Q)
        b = r.render()
        # a marker sphere (drawn only, no contact) changes the frame, the next frame is clean
        n_geoms = scene.model.ngeom
        point = forearm(scene)[0]  # on the arm, in view
        marked = r.render(markers=[(point, 0.08, (1.0, 0.0, 0.0, 1.0))])
        again = r.render()
        for bad, msg in (
            ((np.zeros(2), 0.1, (1, 0, 0, 1)), "position"),
            ((np.array([np.nan, 0, 0]), 0.1, (1, 0, 0, 1)), "finite"),
            ((point, 0.1, (1, 0, 0)), "rgba"),
            ((point, 0.0, (1, 0, 0, 1)), "radius"),
        ):
            with pytest.raises(ValueError, match=msg):
                r.render(markers=[bad])
    assert a.shape == (120, 160, 3) and a.dtype == np.uint8 and a.std() > 0
    assert np.abs(a.astype(int) - b).sum() > 0  # the frame follows the state
    assert np.abs(marked.astype(int) - b).sum() > 0 and np.array_equal(again, b)
    assert scene.model.ngeom == n_geoms  # markers are not in the model
    with pytest.raises(ValueError, match="closed"):
        r.render()
    with pytest.raises(ValueError, match="unknown camera"):
        scene.renderer(camera="nope")
    path = sim.write_gif([a, b], tmp_path / "clip.gif", fps=5)
    with Image.open(path) as gif:
        assert gif.n_frames == 2 and gif.size == (160, 120)
