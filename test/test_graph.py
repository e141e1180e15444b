"""The Graph (bringup/graph.py), the one owner of a running graph: it tears its nodes down once,
the hardware bridge first (its drives disabled before anything else goes), then in reverse
order of construction; a node that fails to build leaves nothing behind and is
named; SIGINT during a spin ends in one teardown with the drives disabled."""
import os
import signal
import subprocess
import sys
import threading

import pytest
from waiting import EVENT, START, communicate, wait_for

pytest.importorskip("rclpy")
import rclpy
from rclpy.signals import SignalHandlerOptions

from ebert_control.bringup.graph import Graph, NodeBuildError, NodeSpec, in_process, node_entry
from ebert_control.nodes.configuration import StartupError

pytestmark = pytest.mark.ros_graph


def _recording(name: str, log: list, fail_shutdown: bool = False):
    """The stack's node class `name`, logging its on_shutdown and destroy_node calls."""
    import importlib

    module, cls = node_entry(name)
    base = getattr(importlib.import_module(module), cls)

    class Recording(base):
        def on_shutdown(self, *a):
            if a:                                    # the bridge's lifecycle transition, not the teardown call
                return super().on_shutdown(*a)
            log.append(("on_shutdown", self.get_name()))
            if fail_shutdown:
                raise RuntimeError(f"{self.get_name()} failed to shut down")
            return super().on_shutdown(*a)

        def destroy_node(self):
            log.append(("destroy_node", self.get_name()))
            return super().destroy_node()

    return Recording


@pytest.fixture
def ros():
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    yield
    rclpy.shutdown()


CHAIN = ("hardware_bridge", "sea_torque", "imu_fusion", "tau_z", "controller")


def test_teardown_disables_the_drives_first_then_goes_in_reverse_order_once(ros):
    log: list = []
    specs = in_process([NodeSpec(n, factory=_recording(n, log)) for n in CHAIN])
    with Graph(specs) as graph:
        assert [n.get_name() for n in graph.nodes] == list(CHAIN)
        ex = graph.executor
        assert set(ex.get_nodes()) == set(graph.nodes)
        graph.spin_for(0.5)
        bridge = graph.node("hardware_bridge")       # configured as it was built, never enabled by the Graph
        assert bridge.lifecycle_state() == "inactive" and bridge.bridge.state.value == "disabled"
        graph.add(NodeSpec("teleop", factory=_recording("teleop", log)))    # built last: torn down first
        assert graph.node("teleop") in ex.get_nodes()
        assert log == []
    built = [*CHAIN, "teleop"]
    # the bridge first (its drives disabled before anything else goes), then the reverse order
    order = ["hardware_bridge", *reversed(built[1:])]
    assert log == [(call, n) for n in order for call in ("on_shutdown", "destroy_node")]
    assert graph.nodes == [] and graph.executor is None and ex.get_nodes() == []
    graph.close()                                    # a second close does nothing
    assert len(log) == 2 * len(built)


def test_a_failing_teardown_does_not_stop_the_others_and_is_raised(ros):
    log: list = []
    specs = in_process([NodeSpec(n, factory=_recording(n, log, fail_shutdown=n == "imu_fusion"))
                        for n in ("hardware_bridge", "sea_torque", "imu_fusion")])
    graph = Graph(specs).build()
    bridge = graph.node("hardware_bridge")
    with pytest.raises(RuntimeError, match="imu_fusion failed to shut down"):
        graph.close()
    assert log == [("on_shutdown", "hardware_bridge"), ("destroy_node", "hardware_bridge"),
                   ("on_shutdown", "imu_fusion"), ("destroy_node", "imu_fusion"),
                   ("on_shutdown", "sea_torque"), ("destroy_node", "sea_torque")]
    assert bridge.bridge is None and bridge._finished   # the bridge disabled its drives, let the buses go


def _raising(exc: BaseException):
    def factory(**kwargs):
        raise exc
    return factory


@pytest.mark.parametrize("exc, kind", [(StartupError("controller_config x.yaml: no such file"), NodeBuildError),
                                       (RuntimeError("out of sockets"), RuntimeError)])
def test_a_node_that_fails_to_build_leaves_nothing_behind_and_is_named(ros, exc, kind):
    log: list = []
    specs = in_process([NodeSpec("hardware_bridge", factory=_recording("hardware_bridge", log)),
                        NodeSpec("sea_torque", factory=_recording("sea_torque", log)),
                        NodeSpec("tau_z", factory=_raising(exc)),
                        NodeSpec("controller", factory=_recording("controller", log))])
    threads = set(threading.enumerate())
    graph = Graph(specs)
    with pytest.raises(kind) as raised:
        with graph:
            raise AssertionError("the graph was built")
    if kind is NodeBuildError:
        assert str(raised.value) == "tau_z: controller_config x.yaml: no such file"
        assert raised.value.node == "tau_z" and raised.value.__cause__ is exc
    else:
        assert raised.value is exc and "while building node 'tau_z' of the graph" in exc.__notes__
    # what was built is torn down, the bridge first; the node after the failing one never built
    assert log == [("on_shutdown", "hardware_bridge"), ("destroy_node", "hardware_bridge"),
                   ("on_shutdown", "sea_torque"), ("destroy_node", "sea_torque")]
    assert graph.nodes == [] and graph.executor is None and graph.processes == []
    wait_for(lambda: set(threading.enumerate()) <= threads, EVENT, "the threads the build started to end",
             observe=lambda: [t.name for t in set(threading.enumerate()) - threads])


SIGINT_SCRIPT = r"""
import sys
import time
import rclpy
from rclpy.signals import SignalHandlerOptions
from ebert_control.bringup.graph import Graph, NodeSpec, in_process
from ebert_control.nodes.sea_torque import SeaTorqueNode
from ebert_control.nodes.spinning import ShutdownFlag

class Counting(SeaTorqueNode):
    def on_shutdown(self):
        print("teardown: sea_torque", file=sys.stderr, flush=True)

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
flag = ShutdownFlag()
graph = Graph(in_process([NodeSpec("hardware_bridge"), NodeSpec("sea_torque", factory=Counting)]), flag=flag)
with graph:
    bridge = graph.node("hardware_bridge")
    end = time.monotonic() + 30
    while not bridge.bridge.sensors.have_sample and time.monotonic() < end:    # the first sensor-board frame
        graph.spin_for(0.02)
    ok, why = graph.enable()
    print(f"enabled {ok} {why}", file=sys.stderr, flush=True)
    while bridge.bridge.state.value != "active" and time.monotonic() < end:
        graph.spin_for(0.02)
    print(f"spinning, bridge {graph.node('hardware_bridge').bridge.state.value}", file=sys.stderr, flush=True)
    graph.spin_until_shutdown()
    print("spin ended", file=sys.stderr, flush=True)
graph.close()
rclpy.shutdown()
print("exit", file=sys.stderr, flush=True)
"""


def test_sigint_during_spin_tears_down_once_with_the_drives_disabled():
    proc = subprocess.Popen([sys.executable, "-c", SIGINT_SCRIPT], stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    seen: list = []
    reader = threading.Thread(target=lambda: seen.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    try:
        wait_for(lambda: any(line.startswith("spinning") for line in seen) or proc.poll() is not None, START,
                 "the graph to spin", observe=lambda: "".join(seen)[-2000:])
        assert proc.poll() is None, "".join(seen)[-2000:]
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=EVENT)
    finally:
        if proc.poll() is None:
            proc.kill()
            communicate(proc, EVENT, "the killed graph process")
    reader.join(timeout=EVENT)
    err = "".join(seen)
    assert code == 0, err[-3000:]
    assert "enabled True" in err and "spinning, bridge active" in err, err[-3000:]
    assert err.count("teardown: sea_torque") == 1, err[-3000:]
    assert err.count("hardware_bridge: drives disabled at shutdown") == 1, err[-3000:]
    assert "NOT confirmed disabled" not in err
    # the bridge (its drives disabled) before sea_torque; the spin ended first
    assert err.index("spin ended") < err.index("hardware_bridge: drives disabled at shutdown") < \
        err.index("teardown: sea_torque") < err.index("exit"), err[-3000:]
