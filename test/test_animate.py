"""Stick-figure GIFs: from a simulator log, from bags with and without the robot's transforms,
and through ebert-analyze --animate and ebert-sim excite|step --animate."""
import json

import numpy as np
import pytest
from PIL import Image

from ebert_control.analysis import animate
from ebert_control.model.kinematics import leg_fk
from ebert_control.robot import N_JOINTS

rclpy = pytest.importorskip("rclpy")


def test_stick_figure_points_are_the_kinematics(robot):
    q = np.random.default_rng(1).uniform(-0.6, 0.6, N_JOINTS)
    pts = animate.leg_points(robot, q)
    shoulders = np.array([leg.shoulder for leg in robot.legs])
    np.testing.assert_allclose(pts[:, 0], shoulders, atol=1e-15)
    np.testing.assert_allclose(pts[:, 3], shoulders + leg_fk(robot, q)[0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1), robot.hip_offset, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 2] - pts[:, 1], axis=1), robot.thigh, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 3] - pts[:, 2], axis=1), robot.shank, atol=1e-12)


def _motion(robot, seconds=1.0, rate=1000):
    t = np.arange(0.0, seconds, 1.0 / rate)
    q = np.tile(robot.theta0("standing"), (len(t), 1))
    q[:, 1::3] += 0.2 * np.sin(2 * np.pi * 2.0 * t)[:, None]
    x = np.zeros((len(t), 6))
    x[:, 2] = robot.standing_height
    x[:, 0] = 0.1 * t
    return animate.from_sim_log({"t": t, "q": q, "x": x})


def test_gif_frames_speed_and_caption(robot, tmp_path):
    labels = []
    gif = animate.write_gif(tmp_path / "a.gif", robot, _motion(robot, 0.5), slow=4.0, title="test", labels=labels)
    im = Image.open(gif)
    assert im.n_frames == len(labels) == 2 * animate.FPS          # 0.5 s of motion, slowed 4x, 20 frames/s
    assert im.info["duration"] == 1000 // animate.FPS
    assert all("slowed 4x" in s for s in labels) and labels[-1].startswith("test  t = 0.49")
    frames = []
    for k in (0, im.n_frames // 4):
        im.seek(k)
        frames.append(np.asarray(im.convert("RGB")))
    assert np.abs(frames[0].astype(int) - frames[1]).sum() > 0, "the legs did not move between frames"
    labels = []
    animate.write_gif(tmp_path / "b.gif", robot, _motion(robot, 0.5), slow=1.0, labels=labels)
    assert len(labels) == animate.FPS // 2 and "(real time)" in labels[0]
    with pytest.raises(ValueError, match="slow"):
        animate.write_gif(tmp_path / "c.gif", robot, _motion(robot), slow=0.5)


def _bag(path, robot, with_tf: bool, with_links: bool = True):
    """A bag written through rosbags' own serializer (the recorder's writer)."""
    from ebert_control.recording.bag import BagRecorder, typestore

    store = typestore()
    T = store.types
    topics = {"/mode_projection": "ebert_msgs/msg/ModeProjection", "/trunk/pose": "geometry_msgs/msg/PoseStamped"}
    if with_links:
        topics["/link_states"] = "sensor_msgs/msg/JointState"
    if with_tf:
        topics["/tf"] = "tf2_msgs/msg/TFMessage"
    bag = BagRecorder(path, topics, store=store)
    theta0 = robot.theta0("standing")
    v3 = T["geometry_msgs/msg/Vector3"]
    quat = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    for i in range(500):                                   # 0.5 s at 1 kHz
        t_ns = 1_000_000_000 + i * 1_000_000
        sec, ns = divmod(t_ns, 1_000_000_000)
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns), frame_id="odom")
        if with_links:
            js = T["sensor_msgs/msg/JointState"](header, list(robot.joint_names), theta0 + 0.1 * np.sin(i / 50),
                                                 np.zeros(N_JOINTS), np.zeros(0))
            bag.write("/link_states", t_ns, store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
        if i % 10 == 0:
            pose = T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=0.2), quat)
            bag.write("/trunk/pose", t_ns, store.serialize_cdr(T["geometry_msgs/msg/PoseStamped"](header, pose),
                                                               "geometry_msgs/msg/PoseStamped"))
            if with_tf:
                tf = T["geometry_msgs/msg/TransformStamped"](
                    header, "base_link", T["geometry_msgs/msg/Transform"](v3(x=1.0, y=0.0, z=0.21), quat))
                bag.write("/tf", t_ns, store.serialize_cdr(T["tf2_msgs/msg/TFMessage"]([tf]), "tf2_msgs/msg/TFMessage"))
    bag.close()
    return path


def test_from_bag_takes_the_trunk_from_tf_else_trunk_pose(robot, tmp_path):
    with_tf = animate.from_bag(_bag(tmp_path / "tf", robot, with_tf=True))
    assert len(with_tf.t) == 500 and with_tf.notes == []
    np.testing.assert_allclose(with_tf.position[-1], [1.0, 0.0, 0.21])
    without = animate.from_bag(_bag(tmp_path / "no_tf", robot, with_tf=False))
    np.testing.assert_allclose(without.position[-1], [0.5, 0.0, 0.2])
    assert without.notes == ["no /tf in the bag", "trunk from trunk/pose"]


def test_analyze_animate_on_a_bag_without_transforms(robot, tmp_path, capsys):
    from ebert_control.cli import analyze

    bag = _bag(tmp_path / "old", robot, with_tf=False)
    # 0.5 s without mode_projection is no valid result (status 1); the report and the GIF are written all the same
    assert analyze.main([str(bag), "--animate", "--slow", "2", "--json"]) == 1
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["robot_topics_missing"] == ["/tf", "/tf_static", "/robot_description", "/joint_states"]
    assert "the bag has no /tf, /tf_static, /robot_description, /joint_states" in err
    assert result["animation_notes"] == ["no /tf in the bag", "trunk from trunk/pose"]
    assert Image.open(result["animation"]).n_frames == pytest.approx(0.5 * 2 * animate.FPS, abs=1)
    # no legs at all: the analysis still reports, and says why there is no animation
    legless = _bag(tmp_path / "legless", robot, with_tf=False, with_links=False)
    assert analyze.main([str(legless), "--animate", "--json"]) == 1
    out, err = capsys.readouterr()
    assert json.loads(out)["animation"] is None
    assert "no animation: no link_states or /joint_states" in err


def test_slow_below_real_time_is_refused(capsys):
    import argparse

    parser = argparse.ArgumentParser()
    animate.add_arguments(parser)
    assert parser.parse_args(["--animate", "--slow", "2.5"]).slow == 2.5
    for bad in ("0.5", "nan", "fast"):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(["--slow", bad])
        assert exc.value.code == 2 and "--slow" in capsys.readouterr().err


def test_sim_excite_and_step_animate(tmp_path, capsys):
    from ebert_control.cli import sim

    # runs this short are no valid results (status 1, "valid": false); the GIF is written all the same
    assert sim.main(["excite", "--mode", "3", "--seconds", "0.5", "--animate", "--slow", "1.5", "--out", str(tmp_path),
                     "--json"]) == 1
    gif = json.loads(capsys.readouterr().out)["animation"]
    assert Image.open(gif).n_frames == pytest.approx(0.5 * 1.5 * animate.FPS, abs=2)
    assert sim.main(["step", "--mode", "3", "--excite", "0.2", "--seconds", "0.4", "--animate", "--out", str(tmp_path),
                     "--json"]) == 1
    record = json.loads(capsys.readouterr().out)
    assert "_log" not in record and Image.open(record["animation"]).n_frames == pytest.approx(0.4 * animate.FPS, abs=2)
