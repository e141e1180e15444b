"""Under the project's Fast DDS profile a node opens no UDP socket (nothing leaves the machine)."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros_graph

CHILD = textwrap.dedent("""
    import os, socket, sys, time
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node("udp_probe")
    pub = node.create_publisher(String, "probe", 10)
    node.create_subscription(String, "probe", lambda m: None, 10)
    for _ in range(20):
        pub.publish(String(data="x"))
        rclpy.spin_once(node, timeout_sec=0.01)
    # A deliberate loopback UDP socket: proves the parent's detection can see one.
    canary = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    canary.bind(("127.0.0.1", 0))
    print(os.getpid(), os.fstat(canary.fileno()).st_ino, flush=True)
    sys.stdin.readline()
""")


def _udp_inodes():
    inodes = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        lines = Path(table).read_text().splitlines()[1:]
        inodes.update(int(line.split()[9]) for line in lines)
    return inodes


def _socket_inodes(pid):
    out = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(int(target[8:-1]))
    return out


def test_node_opens_no_udp_socket():
    profile = os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert profile.endswith("config/fastdds_shm_only.xml") and Path(profile).is_file()
    proc = subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=dict(os.environ))
    try:
        pid, canary = (int(v) for v in proc.stdout.readline().split())
        udp = _socket_inodes(pid) & _udp_inodes()
        assert canary in udp, "detection failed to see the canary UDP socket"
        assert udp == {canary}, f"DDS opened UDP sockets: {udp - {canary}}"
    finally:
        proc.stdin.write("\n")
        proc.stdin.flush()
        proc.wait(timeout=30)
