"""ROS export: JointTrajectory from a plan, its JSON and rosbag2 round trips, and skeleton
frames in a rosbag2 read back as a demonstration (and by ``load_database``)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from iamp_jax import human, planner, robot, ros
from iamp_jax.sim._track import quintic_spline

pytest.importorskip("rosbags")


@pytest.fixture(scope="module")
def arm():
    return robot.iiwa14()


def _result(arm, T=6, t0=12.25, seed=0):
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(0, 0.05, (T, arm.dof)), 0).astype(np.float32)
    times = (t0 + 0.3 * np.arange(T)).astype(np.float32)
    z = jnp.zeros(())
    return planner.PlanResult(
        trajectory=jnp.asarray(q), times=jnp.asarray(times), status=jnp.int32(0),
        max_bound=z, bound=jnp.zeros(T), bound_checks=jnp.zeros(4), clearance=z,
        self_clearance=z, cost=z, costs=jnp.zeros(2), feasible=jnp.ones(2, bool), best=z,
    )  # fmt: skip


def _demo(T=9, J=None, seed=1):
    J = J or human.KINECT_UPPER_10.n_joints
    rng = np.random.default_rng(seed)
    pos = rng.normal(0, 0.3, (T, J, 3))
    valid = rng.random((T, J)) > 0.15
    labels = np.repeat(np.arange(3), -(-T // 3))[:T]
    return human.Demonstration(pos, labels, fps=30.0, valid=valid, subject="bagged")


def test_joint_trajectory_fields_follow_the_executed_spline(arm):
    res = _result(arm)
    jt = res.to_joint_trajectory(arm, frame_id="base")
    assert jt.joint_names == arm.joint_names and len(jt.points) == 6
    assert (jt.stamp_sec, jt.stamp_nanosec) == (12, 250_000_000)
    assert jt.points[0].time_from_start == 0.0
    np.testing.assert_allclose(jt.times, 0.3 * np.arange(6), atol=1e-6)
    np.testing.assert_array_equal(jt.array("positions"), np.asarray(res.trajectory, np.float64))
    t, q = np.asarray(res.times, np.float64), np.asarray(res.trajectory, np.float64)
    spline = quintic_spline(t, q, np.zeros(arm.dof), np.zeros(arm.dof))
    np.testing.assert_allclose(jt.array("velocities"), spline(t, 1), atol=1e-9)
    np.testing.assert_allclose(jt.array("accelerations"), spline(t, 2), atol=1e-9)
    assert not np.any(jt.array("velocities")[[0, -1]])  # from rest, to rest


def test_joint_trajectory_json_round_trip_is_exact(arm, tmp_path):
    jt = _result(arm).to_joint_trajectory(arm, start_velocity=np.full(arm.dof, 0.1))
    back = ros.JointTrajectory.load(jt.save(tmp_path / "plan.json"))
    assert back == jt
    assert back.to_json()["points"][0]["time_from_start"] == {"sec": 0, "nanosec": 0}


def test_bag_round_trip_of_trajectories_and_skeleton_frames(arm, tmp_path):
    trajs = [_result(arm, t0=t0, seed=i).to_joint_trajectory(arm) for i, t0 in enumerate((0, 2.5))]
    demo = _demo()
    bag = ros.write_bag(tmp_path / "run", trajs, demo, start_s=100.0)
    assert ros.is_bag(bag)
    assert ros.bag_topics(bag) == {
        "/planned_trajectory": "trajectory_msgs/msg/JointTrajectory",
        "/skeleton": "geometry_msgs/msg/PoseArray",
        "/skeleton/action": "std_msgs/msg/Int32",
    }
    assert ros.read_trajectories(bag) == trajs
    back = ros.read_skeleton(bag, human.KINECT_UPPER_10)
    assert back.fps == demo.fps and back.subject == "run"
    np.testing.assert_array_equal(back.labels, demo.labels)
    np.testing.assert_array_equal(back.valid, demo.valid)
    np.testing.assert_array_equal(back.positions[back.valid], demo.positions[demo.valid])


def test_load_database_reads_a_bag_in_another_joint_order(tmp_path):
    sk = human.KINECT_UPPER_10
    demo = _demo(T=6)
    perm = np.random.default_rng(0).permutation(sk.n_joints)
    shuffled = dataclasses.replace(
        demo, positions=demo.positions[:, perm], valid=demo.valid[:, perm]
    )
    bag = ros.write_bag(tmp_path / "rec", demonstration=shuffled, skeleton_topic="/tracker/body")
    order = [sk.joints[i] for i in perm]
    db = human.load_database([tmp_path], sk, topic="/tracker/body", joint_order=order)
    (d,) = db.demonstrations
    assert db.meta["files"] == [str(bag)]
    np.testing.assert_array_equal(d.valid, demo.valid)
    np.testing.assert_array_equal(d.positions[d.valid], demo.positions[demo.valid])
    with pytest.raises(ValueError, match="lacks the joints"):
        human.load_database([bag], sk, topic="/tracker/body", joint_order=order[1:])


def test_bad_input_is_a_clear_value_error(arm, tmp_path):
    bag = ros.write_bag(tmp_path / "b", demonstration=_demo(T=3))
    with pytest.raises(ValueError, match="no topic '/camera'.*'/skeleton'"):
        ros.read_skeleton(bag, human.KINECT_UPPER_10, topic="/camera")
    with pytest.raises(ValueError, match="holds geometry_msgs/msg/PoseArray"):
        ros.read_trajectories(bag, topic="/skeleton")
    with pytest.raises(ValueError, match="exists"):
        ros.write_bag(bag, demonstration=_demo(T=3))
    with pytest.raises(ValueError, match="not a rosbag2 folder"):
        ros.read_trajectories(tmp_path)
    with pytest.raises(ValueError, match="nothing to write"):
        ros.write_bag(tmp_path / "c")
    res = _result(arm)
    with pytest.raises(ValueError, match="5 joints but robot"):
        dataclasses.replace(res, trajectory=res.trajectory[:, :5]).to_joint_trajectory(arm)
    batched = dataclasses.replace(res, trajectory=res.trajectory[None])
    with pytest.raises(ValueError, match="index a batched result"):
        batched.to_joint_trajectory(arm)
    with pytest.raises(ValueError, match="format"):
        ros.JointTrajectory.from_json({"points": []})


@pytest.mark.slow
def test_train_and_evaluate_read_rosbag2_recordings(tmp_path, capsys):
    """Recorded tracking replays through the predictor: ``iamp train`` on one bag per
    demonstration (a folder per person), ``iamp evaluate`` on a held-out person's bag."""
    from iamp_jax.cli import main
    from iamp_jax.human import synthetic

    db = synthetic.table_task(
        synthetic.TableTaskConfig(arrangement="1x4"), seed=0, n_subjects=3, demos_per_subject=1
    )
    for i, d in enumerate(db.demonstrations):
        ros.write_bag(tmp_path / "rec" / f"person{i}" / "take", demonstration=d,
                      skeleton_topic="/body")  # fmt: skip
    model = tmp_path / "model.npz"
    train = ["train", str(tmp_path / "rec" / "person0"), str(tmp_path / "rec" / "person1"),
             "--subjects", "folder", "--topic", "/body", "--quick",
             "--out", str(model)]  # fmt: skip
    assert main(train) == 0
    assert "2 demonstrations on KINECT_UPPER_10, 2 subjects" in capsys.readouterr().out
    held_out = ["evaluate", str(model), str(tmp_path / "rec" / "person2"), "--topic", "/body"]
    assert main(held_out) == 0
    assert main([*held_out[:-1], "/camera"]) == 2
    assert "no topic '/camera'" in capsys.readouterr().err
