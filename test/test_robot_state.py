"""The robot as RViz and Foxglove see it: robot_description, joint_states, /tf and /tf_static from
state_publisher, live and in a bag recorded by `ebert-up --record` (composed, sim plant, mode 3
excited so that the legs move). The feet rebuilt from the recorded transforms must equal the
forward kinematics (closed form) of the recorded link positions of the same sample."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from waiting import EVENT, START, communicate, wait_for

from ebert_control.model import urdf
from ebert_control.model.kinematics import leg_fk
from ebert_control.model.tf_tree import TransformTree, compose, quaternion_matrix
from ebert_control.robot import JOINT_NAMES, LEGS, N_JOINTS

rclpy = pytest.importorskip("rclpy")

MIN_SAMPLES = 50       # /tf samples a run must hold to judge the transforms by (a loaded host records fewer)


def test_transform_tree_puts_the_feet_where_the_closed_form_does(robot):
    tree = TransformTree(urdf.generate(robot))
    assert tree.names == JOINT_NAMES
    static = {child: (parent, t, q) for parent, child, t, q in tree.static()}
    assert static["imu_link"][0] == "base_link"
    rng = np.random.default_rng(3)
    shoulders = np.array([leg.shoulder for leg in robot.legs])
    for _ in range(50):
        q = rng.uniform(-1.0, 1.0, N_JOINTS)
        frames = dict(static)
        frames.update({child: (parent, t, rot) for parent, child, t, rot in tree.moving(urdf.to_urdf_joints(q))})
        feet = np.array([compose(frames, f"{leg}_foot")[0] for leg in LEGS])
        np.testing.assert_allclose(feet, shoulders + leg_fk(robot, q)[0], atol=1e-12)
    with pytest.raises(KeyError, match="fr_foot"):
        compose({}, "fr_foot")


def _topic(conn) -> str:
    return conn.topic.lstrip("/")


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """ebert-up composed with the recorder; a late-joining probe takes robot_description and
    /tf_static (transient local) and counts /tf; then the bag's messages by topic."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    bag = tmp_path_factory.mktemp("state") / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--composed", "--plant", "sim", "--mode",
                             "3", "--excite", "5", "--duration", "6", "--record", str(bag)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    rclpy.init()
    node = rclpy.create_node("state_probe")
    seen = {"tf": 0}
    try:
        node.create_subscription(TFMessage, "/tf", lambda m: seen.__setitem__("tf", seen["tf"] + 1), 100)
        wait_for(lambda: seen["tf"] >= 50 or proc.poll() is not None, START, "50 /tf messages (up and publishing)",
                 observe=lambda: (seen, proc.poll()), step=lambda: rclpy.spin_once(node, timeout_sec=0.05))
        assert proc.poll() is None, f"ebert-up ended before /tf was seen 50 times: {seen}"
        # joining late: the latched topics still arrive
        node.create_subscription(String, "robot_description", lambda m: seen.__setitem__("description", m.data),
                                 latched)
        node.create_subscription(TFMessage, "/tf_static", lambda m: seen.__setitem__("static", m), latched)
        wait_for(lambda: "description" in seen and "static" in seen, EVENT,
                 "robot_description and /tf_static for a late joiner", observe=lambda: sorted(seen),
                 step=lambda: rclpy.spin_once(node, timeout_sec=0.05))
    finally:
        node.destroy_node()
        rclpy.shutdown()
        out, err = communicate(proc, 5 * START, "ebert-up's run and its summary")
    # the run recorded to the end; on a loaded host the sim plant's time lags the 6 s of wall time,
    # and ebert-up's summary may judge the excitation too short for its frequency analysis
    # (exit 1, "NOT A VALID RESULT"), which this test does not use
    too_short = proc.returncode == 1 and "NOT A VALID RESULT" in out and "Traceback" not in err
    assert proc.returncode == 0 or too_short, err[-3000:]
    assert "recorder: " in err and " messages in " in err, err[-3000:]
    from rosbags.highlevel import AnyReader

    from ebert_control.recording.bag import typestore

    msgs: dict = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        for conn, _t, raw in reader.messages():
            msgs.setdefault(_topic(conn), []).append(reader.deserialize(raw, conn.msgtype))
    return seen, msgs


@pytest.mark.ros_graph
def test_late_joiners_get_the_description_and_static_transforms(recorded, robot):
    seen, _ = recorded
    assert seen.get("description") == urdf.generate(robot), "robot_description not received by a late joiner"
    frames = {(t.header.frame_id, t.child_frame_id) for t in seen["static"].transforms}
    assert ("base_link", "imu_link") in frames and ("base_link", "trunk") in frames
    assert {(f"{leg}_shank", f"{leg}_foot") for leg in LEGS} <= frames


@pytest.mark.ros_graph
def test_bag_has_the_robot(recorded, robot):
    _, msgs = recorded
    for topic in ("tf", "tf_static", "robot_description", "joint_states"):
        assert msgs.get(topic), f"{topic} not in the bag (topics: {sorted(msgs)})"
    assert msgs["robot_description"][0].data == urdf.generate(robot)
    imu = next(t for t in msgs["tf_static"][0].transforms if t.child_frame_id == "imu_link")
    assert (imu.transform.translation.x, imu.transform.translation.y, imu.transform.translation.z) == robot.imu_xyz


@pytest.mark.ros_graph
def test_joint_states_are_the_link_states_in_urdf_convention(recorded):
    _, msgs = recorded
    link = {_stamp(m): m for m in msgs["link_states"]}
    tau = {_stamp(m): m for m in msgs["joint_torques"]}
    js = msgs["joint_states"]
    stamps = np.array([_stamp(m) for m in js])
    period = np.median(np.diff(stamps)) * 1e-9
    assert period == pytest.approx(0.01, rel=0.2), f"joint_states every {period * 1e3:.1f} ms of sim time"
    matched = efforts = 0
    for m in js:
        assert tuple(m.name) == JOINT_NAMES
        src = link.get(_stamp(m))
        if src is None:
            continue
        matched += 1
        np.testing.assert_allclose(m.position, urdf.to_urdf_joints(src.position), atol=1e-12)
        np.testing.assert_allclose(m.velocity, urdf.to_urdf_joints(src.velocity), atol=1e-12)
        if len(m.effort) and _stamp(m) in tau:
            efforts += 1
            np.testing.assert_allclose(m.effort, urdf.to_urdf_efforts(tau[_stamp(m)].effort), atol=1e-12)
    assert matched > 0.9 * len(js) and efforts > 0.5 * len(js), (matched, efforts, len(js))
    knees = np.array([m.position[2::3] for m in js])
    hips = np.array([m.position[1::3] for m in js])
    assert np.ptp(hips) > 0.01, "the legs did not move: the test would not see a wrong conversion"
    assert np.all(knees < -0.3)          # the knee relative to the thigh, about -0.8 rad standing


@pytest.mark.ros_graph
def test_feet_from_recorded_transforms_equal_forward_kinematics(recorded, robot):
    _, msgs = recorded
    link = {_stamp(m): np.array(m.position) for m in msgs["link_states"]}
    static = {t.child_frame_id: (t.header.frame_id, _vec(t), _quat(t)) for t in msgs["tf_static"][0].transforms}
    shoulders = np.array([leg.shoulder for leg in robot.legs])
    checked, worst = 0, 0.0
    pose = {_stamp(m): m for m in msgs["trunk/pose"]}
    odom_checked = 0
    for message in msgs["tf"]:
        legs = [t for t in message.transforms if t.header.frame_id != "odom"]
        for t in message.transforms:
            if t.header.frame_id == "odom":
                assert t.child_frame_id == "base_link"
                p = pose.get(_stamp(t))
                if p is not None:
                    odom_checked += 1
                    assert _vec(t) == pytest.approx([p.pose.position.x, p.pose.position.y, p.pose.position.z])
        if not legs:
            continue
        q = link.get(_stamp(legs[0]))
        if q is None:
            continue
        frames = dict(static)
        frames.update({t.child_frame_id: (t.header.frame_id, _vec(t), _quat(t)) for t in legs})
        feet = np.array([compose(frames, f"{leg}_foot")[0] for leg in LEGS])
        worst = max(worst, float(np.abs(feet - (shoulders + leg_fk(robot, q)[0])).max()))
        checked += 1
    # most /tf samples are checked; how many a 6 s run records is the machine's rate, so the floor
    # is only "enough samples over the excitation to judge"
    assert checked > 0.9 * len(msgs["tf"]) // 2 and checked >= MIN_SAMPLES, \
        f"{checked} of {len(msgs['tf'])} /tf samples matched a link_states stamp"
    assert worst < 1e-9, f"feet from /tf differ from forward kinematics by {worst} m"
    assert odom_checked >= MIN_SAMPLES // 2, f"{odom_checked} odom -> base_link transforms matched trunk/pose"


def _vec(t):
    v = t.transform.translation
    return [v.x, v.y, v.z]


def _quat(t):
    r = t.transform.rotation
    q = [r.x, r.y, r.z, r.w]
    assert abs(np.linalg.det(quaternion_matrix(q)) - 1) < 1e-9
    return q


@pytest.mark.ros_graph
def test_every_diagnostic_status_has_a_hardware_id_and_an_aggregator_group(recorded):
    import yaml

    _, msgs = recorded
    statuses = [st for m in msgs["diagnostics"] for st in m.status]
    assert len({st.name for st in statuses}) >= 4, sorted({st.name for st in statuses})
    missing = sorted({st.name for st in statuses if not st.hardware_id})
    assert not missing, f"statuses without hardware_id: {missing}"
    cfg = yaml.safe_load((Path(__file__).resolve().parent.parent / "config" / "diagnostics_aggregator.yaml")
                         .read_text())["analyzers"]["ros__parameters"]
    prefixes = [p for a in cfg.values() if isinstance(a, dict) for p in a["startswith"]]
    ungrouped = sorted({st.name for st in statuses if not any(st.name.startswith(p) for p in prefixes)})
    assert not ungrouped, f"no aggregator group for {ungrouped}"
