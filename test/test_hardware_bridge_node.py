"""The hardware_bridge node on the loopback fake, as a separate process, through ROS only.
Every step waits for what the bridge reports (diagnostics, streams, service answers) with a
deadline; the bridge's rate and jitter are measured by `ebert-bench bridge`."""
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from waiting import EVENT, START, wait_for

pytest.importorskip("rclpy")
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from ebert_control import config
from ebert_control.nodes.streams import STREAM_QOS
from ebert_control.robot import JOINT_NAMES, N_JOINTS, default

pytestmark = pytest.mark.ros_graph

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
    (["-p", "velocity_limit:=9.0"], "parameter velocity_limit: value 9.0 is above the maximum 5.0 rad/s"),
    (["-p", "velocity_limit:=0.0"], "parameter velocity_limit: value 0.0 is not above the minimum 0.0 rad/s"),
    (["-p", "plant:=granite"], "parameter plant: value 'granite' is not one of ['', 'rigid', 'sim']"),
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
    assert cli.wait_for_service(timeout_sec=START), f"{name}: no service"
    fut = cli.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, fut, timeout_sec=EVENT)
    assert fut.done(), f"{name} did not answer"
    return fut.result()


class Diagnostics:
    """The bridge's latest /diagnostics key-values ({} before the first)."""

    def __init__(self, node):
        self.latest = {}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 10)

    def _on(self, msg):
        self.latest = {kv.key: kv.value for kv in msg.status[0].values}

    def __getitem__(self, key):
        return self.latest[key]

    def get(self, key, default=None):
        return self.latest.get(key, default)


def _spinner(node, each=None):
    def step():
        if each:
            each()
        rclpy.spin_once(node, timeout_sec=0.002)
    return step


def _start(tmp_path, safety=None):
    """The bridge with its log in a file (an unread pipe would fill and stall it), and
    bridge.yaml's safety section updated by `safety`."""
    args = []
    if safety:
        data = yaml.safe_load((config.config_dir() / "bridge.yaml").read_text())
        data["safety"].update(safety)
        path = tmp_path / "bridge.yaml"
        path.write_text(yaml.safe_dump(data))
        args = ["--ros-args", "-p", f"bridge_config:={path}"]
    log = open(tmp_path / "bridge.log", "w+")
    return subprocess.Popen(CMD + args, stderr=log, text=True), log


def _log_tail(log, n=1500):
    with open(log.name) as f:
        return f.read()[-n:]


def _stop(proc, log):
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=START)
    log.seek(0)
    return log.read()


def _wait_ready(client, diag, proc, log):
    """Until the bridge reports sensor-board frames while disabled: enabling can be asked."""
    wait_for(lambda: diag.get("mode") == "disabled" and int(diag.get("board_frames", 0)) > 0, START,
             "the bridge disabled with sensor-board frames",
             observe=lambda: (diag.latest, proc.poll(), _log_tail(log, 600)), step=_spinner(client))


def _enable(client, diag, proc, log):
    _wait_ready(client, diag, proc, log)
    answer = _call(client, "hardware_bridge/enable")
    assert answer.success, answer.message
    wait_for(lambda: diag.get("mode") == "active", EVENT, "the bridge active",
             observe=lambda: (diag.latest, _log_tail(log, 600)), step=_spinner(client))


def test_bridge_node_end_to_end(client, tmp_path):
    # disable_timeout 5 s: a loaded host may keep this test's commander from publishing for
    # longer than the default 0.5 s, which would rightly disable the drives; the watchdog's
    # timing is tested on the step clock (test_bridge_loopback)
    proc, log = _start(tmp_path, {"disable_timeout": 5.0})
    try:
        stamps, link, imu = [], [], []
        client.create_subscription(JointState, "motor_states",
                                   lambda m: stamps.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                                            np.array(m.position))), STREAM_QOS)
        client.create_subscription(JointState, "link_states", lambda m: link.append(np.array(m.position)), STREAM_QOS)
        client.create_subscription(Imu, "imu/data_raw", lambda m: imu.append(m), STREAM_QOS)
        diag = Diagnostics(client)
        cmd_pub = client.create_publisher(JointState, "motor_commands", STREAM_QOS)
        estop_pub = client.create_publisher(Bool, "e_stop", 10)
        _enable(client, diag, proc, log)

        theta0 = default().theta0("standing")
        msg = JointState(name=list(JOINT_NAMES))
        t0 = time.monotonic()

        def send():
            msg.position = (theta0 + 0.05 * np.sin(2 * np.pi * (time.monotonic() - t0))).tolist()
            cmd_pub.publish(msg)

        n0, l0, i0 = len(stamps), len(link), len(imu)
        def got():
            return (len(stamps) - n0, len(link) - l0, len(imu) - i0)
        wait_for(lambda: min(got()) > 500, EVENT, "500 motor_states, link_states and imu/data_raw while commanding",
                 observe=lambda: (got(), diag.latest), step=_spinner(client, send))
        t = np.array([s[0] for s in stamps[n0:]])
        assert np.all(np.diff(t) > 0)
        period = np.median(np.diff(t))
        # driven by the 1 kHz timer: never faster (how close to 1 ms a loaded host lets it
        # run is measured by `ebert-bench bridge`)
        assert period > 0.95e-3, f"motor_states period {period}"
        assert imu[-1].linear_acceleration.z == pytest.approx(9.81, abs=0.02)
        assert imu[-1].orientation_covariance[0] == -1.0
        assert np.abs(stamps[-1][1] - theta0).max() < 0.08

        # only NaN commands: rejected, the last safe command held, still active
        nan = JointState(name=list(JOINT_NAMES), position=[float("nan")] * N_JOINTS)
        holds0, rejected0 = int(diag["watchdog_holds"]), int(diag["commands_rejected"])
        wait_for(lambda: int(diag["commands_rejected"]) > rejected0 and int(diag["watchdog_holds"]) > holds0, EVENT,
                 "NaN commands rejected and the last safe command held",
                 observe=lambda: diag.latest, step=_spinner(client, lambda: cmd_pub.publish(nan)))
        accepted0 = int(diag["commands_accepted"])
        wait_for(lambda: int(diag["commands_accepted"]) > accepted0 + 100, EVENT, "good commands accepted again",
                 observe=lambda: diag.latest, step=_spinner(client, send))
        assert diag["mode"] == "active", (diag["cause"], _log_tail(log))

        wait_for(lambda: estop_pub.get_subscription_count() > 0, START, "the bridge subscribed to e_stop",
                 step=_spinner(client))
        estop_pub.publish(Bool(data=True))
        wait_for(lambda: diag.get("e_stop_latched") == "True" and diag.get("mode") == "disabled", EVENT,
                 "the e-stop latched and the drives disabled", observe=lambda: diag.latest, step=_spinner(client))
        assert all(diag[f"drive_{j}"] == "switch on disabled" for j in JOINT_NAMES), diag.latest
        refused = _call(client, "hardware_bridge/enable")
        assert not refused.success and "e-stop latched" in refused.message
    finally:
        err = _stop(proc, log)
    assert proc.returncode == 0, err[-2000:]
    assert "drives disabled at shutdown" in err


def test_sigint_while_active_disables_drives(client, tmp_path):
    proc, log = _start(tmp_path)
    try:
        _enable(client, Diagnostics(client), proc, log)
    finally:
        err = _stop(proc, log)
    assert proc.returncode == 0
    assert "drives disabled at shutdown" in err
