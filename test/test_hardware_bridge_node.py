"""The hardware_bridge node on the loopback fake, as a separate process, through ROS only."""
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from ebert_control import config  # noqa: E402
from ebert_control.nodes.common import STREAM_QOS  # noqa: E402
from ebert_control.robot import JOINT_NAMES, default  # noqa: E402

CMD = [sys.executable, "-m", "ebert_control.nodes.hardware_bridge"]


def test_bad_config_exits_nonzero_before_hardware(tmp_path):
    data = yaml.safe_load((config.config_dir() / "bridge.yaml").read_text())
    data["safety"]["velocity_limit"] = 7.0
    bad = tmp_path / "bridge.yaml"
    bad.write_text(yaml.safe_dump(data))
    proc = subprocess.run(CMD + ["--ros-args", "-p", f"bridge_config:={bad}"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "safety.velocity_limit" in proc.stderr and "above the maximum" in proc.stderr
    assert "bridge up" not in proc.stderr


@pytest.mark.parametrize("args,needle", [
    (["-p", "velocity_limit:=9.0"], "velocity_limit: 9 rad/s is outside (0, 5]"),
    (["-p", "velocity_limit:=0.0"], "velocity_limit: 0 rad/s is outside"),
    (["-p", "plant:=granite"], "plant: 'granite' is not one of rigid, sim"),
    (["-p", "bridge_config:=/nonexistent/bridge.yaml"], "/nonexistent/bridge.yaml"),
])
def test_bad_start_parameters_exit_2_with_the_reason_before_any_bus_is_opened(args, needle):
    """On the CAN transport (bridge.yaml's virtual interface, no drive on it) an opened bus
    would end in 'no SDO response': the refusal comes first."""
    proc = subprocess.run(CMD + ["--ros-args", "-p", "transport:=can", *args], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert needle in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "SDO" not in proc.stderr and "bridge up" not in proc.stderr


@pytest.fixture
def client():
    rclpy.init()
    node = rclpy.create_node("bridge_test_client")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def _call(node, name):
    cli = node.create_client(Trigger, name)
    assert cli.wait_for_service(timeout_sec=30), name
    fut = cli.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
    assert fut.done(), f"{name} did not answer"
    return fut.result()


def _spin(node, seconds, each=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if each:
            each()
        rclpy.spin_once(node, timeout_sec=0.002)


def _start(tmp_path):
    """The bridge with its log in a file: an unread pipe would fill and stall it."""
    log = open(tmp_path / "bridge.log", "w+")
    return subprocess.Popen(CMD, stderr=log, text=True), log


def _stop(proc, log):
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=30)
    log.seek(0)
    return log.read()


def test_bridge_node_end_to_end(client, tmp_path):
    proc, log = _start(tmp_path)
    try:
        stamps, link, imu, diags = [], [], [], []
        client.create_subscription(JointState, "motor_states",
                                   lambda m: stamps.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                                            np.array(m.position))), STREAM_QOS)
        client.create_subscription(JointState, "link_states", lambda m: link.append(np.array(m.position)), STREAM_QOS)
        client.create_subscription(Imu, "imu/data_raw", lambda m: imu.append(m), STREAM_QOS)
        client.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.append(m), 10)
        cmd_pub = client.create_publisher(JointState, "motor_commands", STREAM_QOS)
        estop_pub = client.create_publisher(Bool, "e_stop", 10)

        _spin(client, 0.5)
        values = lambda: {kv.key: kv.value for kv in diags[-1].status[0].values}  # noqa: E731
        _call(client, "hardware_bridge/enable")   # wait for the service, then enable
        _spin(client, 0.3)
        assert values()["mode"] == "active"

        theta0 = default().theta0("standing")
        msg = JointState(name=list(JOINT_NAMES))
        t0 = time.monotonic()

        def send():
            msg.position = (theta0 + 0.05 * np.sin(2 * np.pi * (time.monotonic() - t0))).tolist()
            cmd_pub.publish(msg)

        n0 = len(stamps)
        _spin(client, 2.0, send)
        t = np.array([s[0] for s in stamps[n0:]])
        period = np.median(np.diff(t))
        # driven by the 1 kHz timer: never faster; a loaded 2-core machine stretches it, so the
        # achieved rate is measured by `ebert-bench bridge`, not asserted here
        assert 0.95e-3 < period < 5e-3, f"motor_states period {period}"
        assert np.all(np.diff(t) > 0)
        assert len(link) > 500 and len(imu) > 500
        assert imu[-1].linear_acceleration.z == pytest.approx(9.81, abs=0.02)
        assert imu[-1].orientation_covariance[0] == -1.0
        assert np.abs(stamps[-1][1] - theta0).max() < 0.08

        nan = JointState(name=list(JOINT_NAMES), position=[float("nan")] * 12)
        _spin(client, 0.15, lambda: cmd_pub.publish(nan))      # only NaN for 150 ms: the bridge holds
        _spin(client, 0.3, send)
        v = values()
        assert int(v["commands_rejected"]) >= 1 and v["mode"] == "active", (v["cause"], open(log.name).read()[-1500:])
        assert int(values()["watchdog_holds"]) >= 1

        estop_pub.publish(Bool(data=True))
        _spin(client, 1.0)
        v = values()
        assert v["e_stop_latched"] == "True" and v["mode"] == "disabled"
        assert all(v[f"drive_{j}"] == "switch on disabled" for j in JOINT_NAMES)
        refused = _call(client, "hardware_bridge/enable")
        assert not refused.success and "e-stop latched" in refused.message
    finally:
        err = _stop(proc, log)
    assert proc.returncode == 0, err[-2000:]
    assert "drives disabled at shutdown" in err


def test_sigint_while_active_disables_drives(client, tmp_path):
    proc, log = _start(tmp_path)
    try:
        assert _call(client, "hardware_bridge/enable").success
        _spin(client, 0.2)
    finally:
        err = _stop(proc, log)
    assert proc.returncode == 0
    assert "drives disabled at shutdown" in err
