"""ebert-up, composed: the whole graph in one process on the loopback fake (rigid plant),
mode 3 excited; every node's 1 kHz topic flows at the bridge's rate, and Ctrl-C leaves the
drives disabled. The topics are counted from another process with raw subscriptions (no
deserialization: the probe must not starve the graph of CPU) and the recorder's deep
best-effort queue, so that the probe itself never drops a message it counts. The probe is a
subscriber outside the graph's process, so every stream also goes out over DDS (the graph's
in-process delivery alone would not)."""
import signal
import struct
import subprocess
import sys
import time

import pytest
from waiting import EVENT, START, communicate, wait_for

pytest.importorskip("rclpy")
import rclpy
from ebert_msgs.msg import ControlSignal, ModeProjection, SeaPower
from geometry_msgs.msg import TwistStamped
from sensor_msgs.msg import Imu, JointState

from ebert_control.nodes.recorder import RECORD_QOS

pytestmark = pytest.mark.ros_graph

TOPICS = {  # topic -> (type, node that publishes it)
    "motor_states": (JointState, "hardware_bridge"), "link_states": (JointState, "hardware_bridge"),
    "imu/data_raw": (Imu, "hardware_bridge"), "joint_torques": (JointState, "sea_torque"),
    "sea_power": (SeaPower, "sea_torque"), "imu/data": (Imu, "imu_fusion"), "trunk/twist": (TwistStamped, "imu_fusion"),
    "mode_projection": (ModeProjection, "tau_z"), "motor_commands": (JointState, "controller"),
    "control_signal": (ControlSignal, "controller"),
}
WINDOW = 2000        # bridge cycles counted, whatever the rate the loaded host allows
# imu_fusion publishes a twist only for a cycle whose inputs are younger than its max_age (5 ms
# by default): on a host too loaded to keep cycles under 5 ms apart, most cycles would rightly
# have no twist. This test is about every node answering every cycle, not about the host's
# speed (ebert-bench estimation measures the stale share), so the graph runs with a max_age no
# cycle on a loaded host reaches.
MAX_AGE_S = 0.5


def _stamp_ns(data: bytes) -> int:
    """header.stamp of a serialized stamped message: after the 4-byte CDR header, sec (int32) and nanosec."""
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Start the composed graph, collect every topic's stamps, Ctrl-C it; the rates and its output.

    A topic's rate is the number of its messages stamped inside a window of WINDOW bridge
    cycles (ROS time is the system clock here), over the window's length: a backlog in the
    probe's deep queues cannot inflate or deflate it. The window starts a second after the
    graph is up and exciting, and is counted once every topic has a message stamped after
    its end (each topic arrives in order: nothing stamped inside it is still to come)."""
    params = tmp_path_factory.mktemp("up_composed") / "imu_fusion.yaml"
    params.write_text(f"imu_fusion:\n  ros__parameters:\n    max_age: {MAX_AGE_S}\n")
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--composed", "--mode", "3",
                             "--excite", "60", "--allow-rigid", "--params-file", str(params)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    node = rclpy.create_node("up_probe")
    stamps = {t: [] for t in TOPICS}

    def collector(topic):
        def cb(data):
            stamps[topic].append(_stamp_ns(data))
        return cb

    for topic, (msg_type, _) in TOPICS.items():
        node.create_subscription(msg_type, topic, collector(topic), RECORD_QOS, raw=True)
    from rclpy.experimental import EventsExecutor

    from ebert_control.nodes.spinning import spin_for

    ex = EventsExecutor()
    ex.add_node(node)
    def step():
        return spin_for(ex, 0.2)
    def counts():
        return {t: len(v) for t, v in stamps.items()}
    try:
        wait_for(lambda: len(stamps["control_signal"]) >= 200 or proc.poll() is not None, START,
                 "200 control_signal messages (up, enabled, exciting, discovered)", observe=counts, step=step)
        t0 = time.time_ns() + 1_000_000_000       # a second after that: steady state
        def after(t):
            return [s for s in stamps["motor_states"][-2 * WINDOW:] if s >= t]
        wait_for(lambda: len(after(t0)) > WINDOW or proc.poll() is not None, EVENT,
                 f"{WINDOW} bridge cycles after the start of the window", observe=counts, step=step)
        t1 = sorted(after(t0))[WINDOW] if proc.poll() is None else t0 + 1
        wait_for(lambda: all(v and max(v[-50:]) >= t1 for v in stamps.values()) or proc.poll() is not None, EVENT,
                 "every topic past the window", observe=lambda: {t: v[-1:] for t, v in stamps.items()}, step=step)
        seconds = (t1 - t0) * 1e-9
        window = {t: [s for s in v if t0 <= s < t1] for t, v in stamps.items()}
        rates = {t: len(v) / seconds for t, v in window.items()}
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = communicate(proc, START, "ebert-up to end after SIGINT")
        ex.remove_node(node)
        node.destroy_node()
        rclpy.shutdown()
    return rates, proc.returncode, out, err, window


def test_every_node_publishes_at_the_bridge_rate(run):
    rates, code, _, err, window = run
    assert code == 0, err[-3000:]
    # how close to 1 kHz the composed graph runs on a loaded host: ebert-bench loop measures it
    bridge = rates["motor_states"]
    assert bridge > 0, err[-3000:]
    for topic, rate in rates.items():
        assert abs(rate / bridge - 1) < 0.02, f"{topic} ({TOPICS[topic][1]}) at {rate:.0f} Hz, bridge {bridge:.0f} Hz"


def test_each_twist_answers_one_bridge_cycle(run):
    """trunk/twist carries the stamp of the link_states it was computed from: one per cycle."""
    *_, window = run
    cycles = set(window["link_states"])
    twists = window["trunk/twist"]
    assert twists, "no trunk/twist in the window"
    assert len(set(twists)) == len(twists), "a bridge cycle answered twice"
    foreign = [s for s in twists if s not in cycles]
    assert not foreign, f"{len(foreign)} of {len(twists)} twists carry no link_states stamp, e.g. {foreign[:3]}"


def test_ctrl_c_leaves_the_drives_disabled(run):
    _, code, _, err, _ = run
    assert code == 0
    assert "hardware_bridge: drives disabled at shutdown" in err, err[-3000:]
    assert "NOT confirmed disabled" not in err
