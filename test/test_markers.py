"""conftest's check of the ros_graph marker: a test without it that calls rclpy.init (itself or
in a process it starts) fails, naming the missing marker; a marked test starts its graph."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros_graph          # the marked case below starts rclpy

CASES = '''
import subprocess, sys
import pytest

def test_unmarked_in_process():
    import rclpy
    rclpy.init()

def test_unmarked_child_process():
    r = subprocess.run([sys.executable, "-c", "import rclpy; rclpy.init()"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr

def test_unmarked_without_rclpy():
    assert sum(range(4)) == 6

@pytest.mark.ros_graph
def test_marked_in_process():
    import rclpy
    rclpy.init()
    node = rclpy.create_node("marker_check")
    node.destroy_node()
    rclpy.shutdown()
'''


def test_an_unmarked_test_cannot_start_rclpy_and_a_marked_one_can(tmp_path):
    shutil.copy(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    (tmp_path / "test_cases.py").write_text(CASES)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA", "test_cases.py"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    out = r.stdout
    assert r.returncode == 1, out[-3000:]
    for name in ("test_unmarked_in_process", "test_unmarked_child_process"):
        assert f"FAILED test_cases.py::{name}" in out, out[-3000:]
    for name in ("test_unmarked_without_rclpy", "test_marked_in_process"):
        assert f"PASSED test_cases.py::{name}" in out, out[-3000:]
    assert out.count("but is not marked pytest.mark.ros_graph") == 2, out[-3000:]
