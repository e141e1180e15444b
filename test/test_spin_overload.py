"""Spinning returns on time and Ctrl-C stops it even when the graph is overloaded: a 1 kHz
callback that takes longer than its period keeps events due faster than they run, which an
executor's own timeout never interrupts (an overloaded robot computer, a loaded CI host).
nodes/spinning.py spin_for / spin_until_shutdown must still return after their time, and at once
on SIGINT, for both executors the stack uses."""
import signal
import subprocess
import sys
import threading

import pytest
from waiting import START, wait_for

pytest.importorskip("rclpy")

OVERLOADED = """
import sys, time, rclpy
from ebert_control.nodes.spinning import ShutdownFlag, make_executor, spin_for, spin_until_shutdown
rclpy.init()
node = rclpy.create_node("overloaded")
def busy():
    t = time.perf_counter()
    while time.perf_counter() - t < 0.002:     # 2 ms of work every 1 ms
        pass
node.create_timer(0.001, busy)
ex = make_executor(sys.argv[1])
ex.add_node(node)
flag = ShutdownFlag()
t = time.monotonic()
spin_for(ex, 0.3, flag)
print(f"spin_for {time.monotonic() - t:.3f}", flush=True)
spin_until_shutdown(ex, flag)
print("stopped", flush=True)
"""


@pytest.mark.ros_graph
@pytest.mark.parametrize("executor", ["events", "single"])
def test_spin_for_returns_and_sigint_stops_an_overloaded_executor(executor):
    proc = subprocess.Popen([sys.executable, "-c", OVERLOADED, executor], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    try:
        wait_for(lambda: any(ln.startswith("spin_for") for ln in lines) or proc.poll() is not None, START,
                 "spin_for(0.3 s) to return under overload", observe=lambda: lines[-3:])
        done = [ln for ln in lines if ln.startswith("spin_for")]
        assert done, (lines, proc.stderr.read())
        spent = float(done[0].split()[1])
        spent = float(lines[-1].split()[1])
        assert spent >= 0.3, spent                         # not before its time
        proc.send_signal(signal.SIGINT)
        wait_for(lambda: proc.poll() is not None, START, "the overloaded spin to stop on SIGINT",
                 observe=lambda: lines[-3:])
        reader.join(timeout=10)
        assert "stopped\n" in lines, (lines, proc.stderr.read()[-2000:])
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
