"""Real-time knobs (ebert_control/realtime.py, hardware_bridge's thread_priority and lock_memory):
SCHED_FIFO reaches the calling thread only, never threads started later or the rest of the
process; both knobs are refused with the missing permission named where the process lacks it."""
import os
import subprocess
import sys
import threading

import pytest
from waiting import START, wait_for

from ebert_control import realtime

ROOT = os.geteuid() == 0


@pytest.mark.skipif(not ROOT, reason="SCHED_FIFO needs CAP_SYS_NICE (root here)")
def test_thread_priority_reaches_the_calling_thread_only():
    seen = {}

    def child():
        seen["child"] = realtime.thread_policy(threading.get_native_id())

    def rt():
        realtime.set_thread_priority(30)
        seen["rt"] = realtime.thread_policy(threading.get_native_id())
        t = threading.Thread(target=child)          # started by the SCHED_FIFO thread
        t.start()
        t.join()
        seen["main"] = realtime.thread_policy(main)
        realtime.reset_thread_priority()

    main = threading.get_native_id()
    t = threading.Thread(target=rt)
    t.start()
    t.join()
    assert seen["rt"] == (os.SCHED_FIFO, 30)
    assert seen["child"] == (os.SCHED_OTHER, 0)        # SCHED_RESET_ON_FORK
    assert seen["main"] == (os.SCHED_OTHER, 0)


def test_priority_out_of_range_is_refused():
    with pytest.raises(realtime.RealtimeError, match="priorities are 1..99"):
        realtime.set_thread_priority(120)


UNPRIVILEGED = """
import os, resource, sys
from ebert_control import realtime
resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
os.setgid(65534); os.setuid(65534)             # nobody: no capabilities left
for call in (lambda: realtime.set_thread_priority(50), realtime.lock_memory):
    try:
        call(); print("allowed")
    except realtime.RealtimeError as exc:
        print(exc)
"""


@pytest.mark.skipif(not ROOT, reason="dropping to an unprivileged user needs root")
def test_without_permission_both_knobs_are_refused_naming_what_is_missing():
    out = subprocess.run([sys.executable, "-c", UNPRIVILEGED], capture_output=True, text=True, timeout=60)
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 2, out.stderr
    assert lines[0].startswith("thread_priority 50: SCHED_FIFO refused (Operation not permitted): "
                               "the process needs CAP_SYS_NICE or an rtprio limit of at least 50 (now 0")
    assert lines[1].startswith("lock_memory: mlockall refused (") and "CAP_IPC_LOCK" in lines[1] \
        and "(now 65536 bytes" in lines[1]


@pytest.mark.ros_graph
@pytest.mark.skipif(not ROOT, reason="SCHED_FIFO and mlockall need root here")
def test_hardware_bridge_node_puts_only_its_cycle_thread_at_sched_fifo_and_locks_memory():
    pytest.importorskip("rclpy")
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.nodes.hardware_bridge", "--ros-args",
                             "-p", "thread_priority:=20", "-p", "lock_memory:=true"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        policies = {}

        def cycle_thread_at_fifo():
            if proc.poll() is not None:
                raise AssertionError(proc.stderr.read())
            policies.clear()
            for tid in os.listdir(f"/proc/{proc.pid}/task"):
                try:
                    f = open(f"/proc/{proc.pid}/task/{tid}/stat").read().rsplit(")", 1)[1].split()
                except FileNotFoundError:
                    continue
                policies[int(tid)] = (int(f[38]), int(f[37]))
            return any(p == (os.SCHED_FIFO, 20) for p in policies.values())

        wait_for(cycle_thread_at_fifo, START, "a thread of the bridge at SCHED_FIFO 20", observe=lambda: dict(policies),
                 interval=0.1)
        fifo = [t for t, p in policies.items() if p[0] == os.SCHED_FIFO]
        assert fifo == [proc.pid], policies             # the main thread, which spins the cycle
        assert len(policies) > 3 and all(p == (os.SCHED_OTHER, 0) for t, p in policies.items() if t != proc.pid)
        vmlck = next(int(line.split()[1]) for line in open(f"/proc/{proc.pid}/status") if line.startswith("VmLck:"))
        assert vmlck > 10_000, f"VmLck {vmlck} kB"
    finally:
        proc.terminate()
        proc.wait(timeout=30)
