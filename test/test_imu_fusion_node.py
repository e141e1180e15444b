"""imu_fusion as a node (real rclpy graph): bad IMU and link samples are skipped and counted
and the estimate goes on, every input's age is checked, the IMU mounting rotation of
robot.yaml turns the gyro into base_link, and only the feet in contact enter the odometry."""
import math
import time

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
import rclpy
from ebert_msgs.msg import ControlSignal
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from waiting import EVENT, wait_for

from ebert_control import config
from ebert_control.nodes.spinning import make_executor
from ebert_control.nodes.streams import STREAM_QOS
from ebert_control.nodes.wire import control_signal_codec, joint_state_codec, raw_imu_codec
from ebert_control.robot import N_JOINTS

pytestmark = pytest.mark.ros_graph


# the node's max_age here: far above the delivery delay of a loaded host, so that only the
# samples this test makes old are stale
MAX_AGE_S = 1.0


@pytest.fixture
def rig(tmp_path, robot):
    data = yaml.safe_load((config.config_dir() / "robot.yaml").read_text())
    data["imu_mount"]["rpy"] = [0.0, 0.0, math.pi / 2]       # IMU turned 90 degrees about z
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    rclpy.init()
    from ebert_control.nodes.imu_fusion import ImuFusionNode

    node = ImuFusionNode(parameter_overrides=[Parameter("robot_config", value=str(path)),
                                              Parameter("max_age", value=MAX_AGE_S)])
    probe = rclpy.create_node("imu_probe")
    ex = make_executor("single")
    ex.add_node(node)
    ex.add_node(probe)
    got = {"imu": [], "twist": []}
    probe.create_subscription(Imu, "imu/data", got["imu"].append, STREAM_QOS)
    probe.create_subscription(TwistStamped, "trunk/twist", got["twist"].append, STREAM_QOS)
    pubs = {"imu": probe.create_publisher(Imu, "imu/data_raw", STREAM_QOS),
            "link": probe.create_publisher(JointState, "link_states", STREAM_QOS),
            "signal": probe.create_publisher(ControlSignal, "control_signal", STREAM_QOS)}
    codecs = {"imu": raw_imu_codec(robot.frames["imu"]), "link": joint_state_codec(effort=False),
              "signal": control_signal_codec()}
    yield node, probe, ex, got, pubs, codecs
    node.destroy_node()
    probe.destroy_node()
    rclpy.shutdown()


def _wait(ex, cond, what):
    wait_for(cond, EVENT, what, step=lambda: ex.spin_once(timeout_sec=0.005))


def _send(rig, robot, gyro=(0.2, 0.0, 0.0), accel=(0.0, 0.0, 9.81), q=None, qd=None, age=0.0):
    node, probe, ex, got, pubs, codecs = rig
    ns = time.time_ns() - int(age * 1e9)
    sec, nsec = divmod(ns, 1_000_000_000)
    n_imu, n_twist = len(got["imu"]), len(got["twist"])
    skipped = node.imu_skipped
    pubs["imu"].publish(codecs["imu"].encode(sec, nsec, *gyro, *accel))
    # the IMU sample first (two topics: DDS does not keep their order between them)
    _wait(ex, lambda: node.imu.stamp_ns == ns or node.imu_skipped > skipped, "the IMU sample taken")
    q = robot.theta0("standing") if q is None else q
    qd = np.zeros(N_JOINTS) if qd is None else qd
    pubs["link"].publish(codecs["link"].encode(sec, nsec, q, qd))
    return n_imu, n_twist


def _cycle(rig, robot, expect_twist=True, **kw):
    node, probe, ex, got, pubs, codecs = rig
    n_imu, n_twist = _send(rig, robot, **kw)
    if expect_twist:
        _wait(ex, lambda: len(got["twist"]) > n_twist, "a twist")
    else:
        before = node.reporter.stale_count
        _wait(ex, lambda: node.reporter.stale_count > before, "the link sample marked stale")
    return n_imu, n_twist


def test_bad_samples_skipped_ages_checked_mounting_applied(rig, robot):
    node, probe, ex, got, pubs, codecs = rig
    for _ in range(50):
        _cycle(rig, robot)
    w = got["twist"][-1].twist.angular
    # imu x is base y (yaw +90 degrees): the gyro's 0.2 rad/s about imu x is about base y
    assert (w.x, w.y, w.z) == pytest.approx((0.0, 0.2, 0.0), abs=0.01)
    # a NaN gyro sample, and one all NaN
    n_imu, _ = _cycle(rig, robot, gyro=(math.nan, 0.0, 0.0))
    n_imu2, _ = _cycle(rig, robot, gyro=(math.nan,) * 3, accel=(math.nan,) * 3)
    assert node.imu_skipped == 2 and node.filter.skipped == 2
    for _ in range(20):
        _cycle(rig, robot)
    last = got["imu"][-1]
    assert all(math.isfinite(v) for v in (last.orientation.w, last.orientation.x, last.angular_velocity.x))
    assert len(got["imu"]) >= n_imu2 + 20                        # it went on, no restart
    # a non-finite link sample: skipped, counted, no twist from it
    q = robot.theta0("standing").copy()
    q[4] = math.inf
    _cycle(rig, robot, expect_twist=False, q=q)
    assert node.link_skipped == 1 and node.reporter.cause == "link_states not finite"
    # link_states older than max_age (the IMU sample of the same stamp is old too: send a fresh IMU)
    _cycle(rig, robot)
    node_before = len(got["twist"])
    ns = time.time_ns()
    sec, nsec = divmod(ns - int(2 * MAX_AGE_S * 1e9), 1_000_000_000)
    pubs["link"].publish(codecs["link"].encode(sec, nsec, robot.theta0("standing"), np.zeros(N_JOINTS)))
    before = node.reporter.stale_count
    _wait(ex, lambda: node.reporter.stale_count > before, "the old link sample marked stale")
    assert node.reporter.cause == "link_states too old" and len(got["twist"]) == node_before
    _cycle(rig, robot)                                            # and back
    assert not node.reporter.stale


def test_stance_feet_from_the_step_bits(rig, robot):
    node, probe, ex, got, pubs, codecs = rig
    sec, nsec = divmod(time.time_ns(), 1_000_000_000)
    pubs["signal"].publish(codecs["signal"].encode(sec, nsec, 3, 0.2, 0.1, False, False, 0.1,
                                                   np.array([True, False, False, True])))
    _wait(ex, lambda: node._stance is not None, "the step bits")
    assert node._stance == (False, True, True, False)            # FR and HL swing
    # joint rates on the swinging legs only: the trunk velocity stays zero
    qd = np.zeros(N_JOINTS)
    qd[0:3] = [1.0, -2.0, 1.5]
    qd[9:12] = [-1.0, 0.5, 2.0]
    _cycle(rig, robot, gyro=(0.0, 0.0, 0.0), qd=qd)
    v = got["twist"][-1].twist.linear
    assert (v.x, v.y, v.z) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    pubs["signal"].publish(codecs["signal"].encode(sec, nsec, 3, 0.2, 0.1, False, False, 0.1,
                                                   np.array([False] * 4)))
    _wait(ex, lambda: node._stance is None, "all feet in contact again")
