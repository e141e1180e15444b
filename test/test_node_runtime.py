"""What every node process shares: the cpu_affinity parameter pins all of its threads (DDS's
included) or refuses a CPU the machine does not have; stream subscriptions take the standard
qos_overrides parameters (depth 1 unless overridden)."""
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from waiting import START, communicate, wait_for

rclpy = pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros_graph

SEA = [sys.executable, "-m", "ebert_control.nodes.sea_torque", "--ros-args"]


def _allowed_cpus(pid: int) -> dict:
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for line in (task / "status").read_text().splitlines():
            if line.startswith("Cpus_allowed_list:"):
                out[int(task.name)] = line.split(":", 1)[1].strip()
    return out


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs to tell pinned from unpinned")
def test_cpu_affinity_pins_every_thread_of_the_process():
    cpu = max(os.sched_getaffinity(0))
    proc = subprocess.Popen(SEA + ["-p", f"cpu_affinity:=[{cpu}]"], stderr=subprocess.PIPE, text=True)
    try:
        # up: the main thread plus the DDS threads, every one pinned
        threads = wait_for(lambda: (t := _allowed_cpus(proc.pid)) and len(t) > 3
                           and set(t.values()) == {str(cpu)} and t,
                           START, f"every thread of the node pinned to CPU {cpu}",
                           observe=lambda: (proc.poll(), _allowed_cpus(proc.pid)), interval=0.1)
        assert len(threads) > 3 and set(threads.values()) == {str(cpu)}, threads
    finally:
        proc.send_signal(signal.SIGINT)
        err = communicate(proc, START, "the node to end after SIGINT")[1]
    assert proc.returncode == 0, err[-2000:]
    assert f"pinned to CPUs [{cpu}]" in err


def test_cpu_affinity_naming_a_missing_cpu_is_refused_at_start():
    missing = (os.cpu_count() or 1) + 7
    proc = subprocess.run(SEA + ["-p", f"cpu_affinity:=[{missing}]"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "cpu_affinity" in proc.stderr and str(missing) in proc.stderr


def test_stream_inputs_are_one_deep_unless_overridden():
    from rclpy.parameter import Parameter

    from ebert_control.nodes.sea_torque import SeaTorqueNode

    rclpy.init()
    try:
        default = SeaTorqueNode()
        deep = SeaTorqueNode(parameter_overrides=[Parameter("qos_overrides./link_states.subscription.depth", value=5)])
        def depth(node):
            return {s.topic_name: s.qos_profile.depth for s in node.subscriptions}
        assert depth(default)["/link_states"] == 1 and depth(default)["/motor_states"] == 1
        assert depth(deep)["/link_states"] == 5 and depth(deep)["/motor_states"] == 1
        from ebert_control.nodes.streams import STREAM_QOS

        assert STREAM_QOS.depth == 1                        # an override never leaks into the shared profile
        default.destroy_node()
        deep.destroy_node()
    finally:
        rclpy.shutdown()


def test_fast_clock_reads_the_nodes_ros_time():
    from rclpy.parameter import Parameter

    from ebert_control.nodes.staleness import NowNs

    rclpy.init()
    try:
        node = rclpy.create_node("clock_probe")
        now = NowNs(node)
        # read between two reads of the node's clock: the same clock (any other clock, monotonic
        # or another epoch, falls outside), however long the host took between the reads
        a, b, c = node.get_clock().now().nanoseconds, now(), node.get_clock().now().nanoseconds
        assert a <= b <= c, (a, b, c)
        sim = rclpy.create_node("sim_clock_probe", parameter_overrides=[Parameter("use_sim_time", value=True)])
        assert NowNs(sim)() == sim.get_clock().now().nanoseconds == 0   # /clock drives it: nothing received yet
        node.destroy_node()
        sim.destroy_node()
    finally:
        rclpy.shutdown()
