"""Rigs for the commissioning steps: the hardware_bridge node over ROS (the robot, or the
stack's loopback fake), and the bridge core in-process on a transport of the table (the
loopback fake of ebert-commission --fake and the tests: emulated CANopen drives and a plant,
on a step clock).

Both enable the drives only when a step calls enable(), through the bridge's own enable
(its refusals, limits and watchdogs in force), and command positions only through the
bridge's command input.
"""
from __future__ import annotations

import time

import numpy as np

from ..robot import JOINT_NAMES, N_JOINTS
from .commission import CommissionError, Rig, Samples

COMMAND_PERIOD = 0.004       # s between motor commands over ROS (the bridge holds after 20 ms without one)


def _samples(rows) -> Samples:
    if not rows:
        return Samples(*([np.zeros((0, N_JOINTS))] * 4 + [np.zeros((0, 3))] * 2))
    arr = [np.array(c) for c in zip(*rows, strict=True)]
    return Samples(*arr)


class StepClock:
    """A clock that moves only when told (the bridge's and the emulated drives' time)."""

    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        self.t += 1e-6
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class BridgeRig(Rig):
    """The bridge core in this process on any transport of the table (ebert-commission --fake:
    the loopback on a step clock), cycled by this rig: on `clock` when given, else in real time."""

    def __init__(self, bridge, clock: StepClock | None = None):
        self.bridge = bridge
        self.clock = clock
        self.dt = self.bridge.dt
        self._next = time.monotonic()

    def _cycle(self):
        if self.clock is not None:
            self.clock.advance(self.dt)
        else:
            self._next += self.dt
            delay = self._next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return self.bridge.cycle()

    def _row(self, r):
        return (np.array(r.theta, float), np.array(r.q, float), np.array(r.qd, float), np.array(r.torque, float),
                np.array(r.gyro, float), np.array(r.accel, float))

    def drives(self) -> list[dict]:
        for _ in range(20):
            self._cycle()
        states = self.bridge.transport.states()
        slots = {s.joint: s for s in getattr(self.bridge.transport, "slots", [])}
        out = []
        for j, name in enumerate(JOINT_NAMES):
            s = slots.get(j)
            out.append({"joint": name, "state": states[j].value,
                        **({"node_id": s.node_id, "bus": s.bus, "device_name": s.device_name} if s else {})})
        return out

    def sample(self, seconds: float) -> Samples:
        return _samples([self._row(self._cycle()) for _ in range(int(round(seconds / self.dt)))])

    def enable(self) -> None:
        for _ in range(int(0.05 / self.dt)):             # the bridge has sensor data to check
            self._cycle()
        ok, why = self.bridge.request_enable()
        if not ok:
            raise CommissionError(f"the bridge refused to enable: {why}")
        from ..bridge.core import BridgeState

        for _ in range(int(3.0 / self.dt)):
            r = self._cycle()
            if r.state is BridgeState.ACTIVE:
                return
            if r.state not in (BridgeState.ENABLING,):
                break
        raise CommissionError(f"the drives did not enable: {self.bridge.state.value} ({self.bridge.cause})")

    def disable(self) -> None:
        from ..bridge.core import BridgeState

        self.bridge.request_disable("commissioning step done")
        for _ in range(int(3.0 / self.dt)):
            if self._cycle().state in (BridgeState.DISABLED, BridgeState.ERROR):
                return

    def move(self, targets, seconds: float) -> Samples:
        from ..bridge.core import BridgeState

        rows = []
        for i in range(int(round(seconds / self.dt))):
            reason = self.bridge.set_command(targets(i * self.dt))
            if reason:
                raise CommissionError(f"the bridge refused a command: {reason}")
            r = self._cycle()
            if r.state is not BridgeState.ACTIVE:
                raise CommissionError(f"the bridge left active during the motion: {r.state.value} "
                                      f"({self.bridge.cause})")
            rows.append(self._row(r))
        return _samples(rows)


class RosRig(Rig):
    """A running hardware_bridge node: its streams, ~/enable and ~/disable, motor_commands."""

    latency = 0.5            # s: a loaded host delivers the 1 kHz streams with a backlog

    def __init__(self, bridge_node: str = "/hardware_bridge", timeout: float = 30.0):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu, JointState
        from std_srvs.srv import Trigger

        if not rclpy.ok():
            rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node("ebert_commission")
        self.timeout = timeout
        self.bridge_node = bridge_node.rstrip("/")
        from ..nodes.wire import joint_state_codec, raw_imu_codec

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.motor, self.link, self.imu = [], [], []
        self.diag = {}
        self._collect = False
        # serialized messages decoded by the stack's codecs: three 1 kHz streams in Python
        self._c_motor, self._c_link, self._c_imu = joint_state_codec(), joint_state_codec(effort=False), \
            raw_imu_codec("imu_link")
        self.node.create_subscription(JointState, "motor_states", self._on_motor, qos, raw=True)
        self.node.create_subscription(JointState, "link_states", self._on_link, qos, raw=True)
        self.node.create_subscription(Imu, "imu/data_raw", self._on_imu, qos, raw=True)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.pub = self.node.create_publisher(JointState, "motor_commands", 10)
        self.srv_enable = self.node.create_client(Trigger, f"{self.bridge_node}/enable")
        self.srv_disable = self.node.create_client(Trigger, f"{self.bridge_node}/disable")
        self.Trigger = Trigger
        self.JointState = JointState
        self._last = {"q": np.zeros(N_JOINTS), "qd": np.zeros(N_JOINTS), "gyro": np.zeros(3),
                      "accel": np.full(3, np.nan)}

    def close(self) -> None:
        self.node.destroy_node()

    def _on_motor(self, data):
        if self._collect:
            v = self._c_motor.decode(data)
            self.motor.append((v[2], v[4], self._last["q"], self._last["qd"], self._last["gyro"], self._last["accel"]))

    def _on_link(self, data):
        v = self._c_link.decode(data)
        self._last["q"], self._last["qd"] = v[2], v[3]

    def _on_imu(self, data):
        v = self._c_imu.decode(data)
        self._last["gyro"], self._last["accel"] = np.array(v[2:5]), np.array(v[5:8])

    def _on_diag(self, m):
        for s in m.status:
            if s.name.startswith("hardware_bridge"):
                self.diag = {kv.key: kv.value for kv in s.values}

    def _spin_for(self, seconds: float, each=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if each is not None:
                each()
            self.rclpy.spin_once(self.node, timeout_sec=0.005)

    def _wait(self, predicate, what: str) -> None:
        end = time.monotonic() + self.timeout
        while not predicate():
            if time.monotonic() > end:
                raise CommissionError(f"timed out after {self.timeout} s waiting for {what}")
            self.rclpy.spin_once(self.node, timeout_sec=0.05)

    def drives(self) -> list[dict]:
        self._wait(lambda: any(k.startswith("drive_") for k in self.diag),
                   "the hardware_bridge's /diagnostics (is the bridge configured?)")
        return [{"joint": n, "state": self.diag.get(f"drive_{n}", "unknown")} for n in JOINT_NAMES]

    def sample(self, seconds: float) -> Samples:
        self.motor = []
        self._collect = True
        self._wait(lambda: len(self.motor) > 0 and np.all(np.isfinite(self._last["accel"])),
                   "motor_states, link_states and imu/data_raw")
        self.motor = []
        self._spin_for(seconds)
        self._collect = False
        rows = [(th, q, qd, tau, g, a) for th, tau, q, qd, g, a in self.motor]
        return _samples(rows)

    def _call(self, client, what: str):
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise CommissionError(f"{client.srv_name}: no such service (is the hardware_bridge running?)")
        fut = client.call_async(self.Trigger.Request())
        self._wait(fut.done, f"{client.srv_name}")
        return fut.result()

    def enable(self) -> None:
        r = self._call(self.srv_enable, "enable")
        if not r.success:
            raise CommissionError(f"the bridge refused to enable: {r.message}")
        self._wait(lambda: self.diag.get("mode") == "active", "the bridge to report active")

    def disable(self) -> None:
        try:
            self._call(self.srv_disable, "disable")
        except CommissionError:
            pass

    def move(self, targets, seconds: float) -> Samples:
        self.motor = []
        self._collect = True
        t0 = time.monotonic()
        msg = self.JointState(name=list(JOINT_NAMES))

        last = [-1.0]

        def publish():
            now = time.monotonic()
            if now - last[0] < COMMAND_PERIOD:
                return
            last[0] = now
            msg.position = [float(v) for v in targets(now - t0)]
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.pub.publish(msg)
            if self.diag.get("mode") not in (None, "active"):
                raise CommissionError(f"the bridge left active during the motion: {self.diag.get('mode')} "
                                      f"({self.diag.get('cause')})")

        self._spin_for(seconds, publish)
        self._collect = False
        if self.diag.get("mode") not in (None, "active"):
            raise CommissionError(f"the bridge left active during the motion: {self.diag.get('mode')} "
                                  f"({self.diag.get('cause')})")
        return _samples([(th, q, qd, tau, g, a) for th, tau, q, qd, g, a in self.motor])
