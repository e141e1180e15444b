"""ebert-commission through ROS only: a hardware_bridge node process on the loopback fake
(emulated drives, rigid plant), the tool as another process enabling the drives through the
node's ~/enable after the go given by --yes-step, and disabling them through ~/disable."""
import json
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml
from waiting import EVENT, START, wait_for

pytest.importorskip("rclpy")
import rclpy
from diagnostic_msgs.msg import DiagnosticArray

from ebert_control.robot import N_JOINTS

pytestmark = pytest.mark.ros_graph


def test_commission_against_the_bridge_node(tmp_path):
    log = open(tmp_path / "bridge.log", "w+")
    bridge = subprocess.Popen([sys.executable, "-m", "ebert_control.nodes.hardware_bridge"], stderr=log, text=True)
    rclpy.init()
    node = rclpy.create_node("commission_test_observer")
    diag = {}

    def on(msg):
        for s in msg.status:
            if s.name.startswith("hardware_bridge"):
                diag.update({kv.key: kv.value for kv in s.values})

    node.create_subscription(DiagnosticArray, "/diagnostics", on, 10)
    try:
        wait_for(lambda: diag.get("mode") == "disabled" and int(diag.get("board_frames", 0)) > 0, START,
                 "the bridge disabled with sensor-board frames", observe=lambda: (diag, bridge.poll()),
                 step=lambda: rclpy.spin_once(node, timeout_sec=0.05))
        state, cal = tmp_path / "state.json", tmp_path / "ebert.yaml"
        r = subprocess.run([sys.executable, "-m", "ebert_control.cli.commission", "--pose", "jig",
                            "--yes-step", "directions", "--state", str(state), "--out", str(cal)],
                           capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
        assert r.returncode == 0, r.stdout + r.stderr
        data = json.loads(state.read_text())
        assert all(data["steps"][s]["status"] == "ok" for s in ("drives", "zero", "imu", "directions")), data
        np.testing.assert_allclose(data["steps"]["zero"]["result"]["link_offset"], np.zeros(N_JOINTS), atol=2e-3)
        for name, v in data["steps"]["directions"]["result"]["joints"].items():
            assert 0.5 < v["motor"] / v["commanded"] < 1.5 and v["link"] > 0, (name, v)
        assert "joints" in yaml.safe_load(cal.read_text())
        # the tool disabled what it enabled
        wait_for(lambda: diag.get("mode") == "disabled" and int(diag.get("commands_accepted", 0)) > 0, EVENT,
                 "the bridge disabled after the direction check", observe=lambda: diag,
                 step=lambda: rclpy.spin_once(node, timeout_sec=0.05))
    finally:
        node.destroy_node()
        rclpy.shutdown()
        bridge.send_signal(signal.SIGINT)
        bridge.wait(timeout=START)
        log.close()
