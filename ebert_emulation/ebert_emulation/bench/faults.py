"""`ebert-bench faults`: each fault injected into the running hardware_bridge node on the
loopback fake, and what happened: facts, no verdict (what each fault must lead to is stated
by its test, test/test_fault_bench.py).

One process: the hardware_bridge lifecycle node (in-process delivery on) and a commander node
that answers every motor_states sample with a motor command (a gentle sine about the
standing posture), as the controller does, through in-process delivery. For each fault the
bridge is configured afresh (lifecycle cleanup + configure: new emulated drives and board),
activated, run for a moment, the fault injected, and the graph run until the bridge is at
rest (DISABLED or ERROR) or a deadline. Recorded per fault:
  detected_ms, detected_cycles  injection -> the bridge reacting (leaving the state it was
                          in, or refusing the first bad command), in ms and in bridge cycles;
  drive_states            what every emulated drive itself reports at the end;
  drives_disabled         every one of them is in a disabled state;
  uncommanded_motion_rad  the largest excursion of any motor (the emulated drives' own
                          positions) outside the span of its position at the injection and
                          every command sent to it from then on;
  end_mode, cause, error  the bridge's state, cause and error at the end;
  drives_powered          the drives the bridge last saw powered;
  shutdown_s              long_safe_hold_shutdown: how long shutdown() took;
  downstream_failures     exception_in_downstream_node: the in-process deliveries that raised;
  joy_rejected, deadman_held, teleop_asked, active_after_joy   stale_joy: teleop's counter
                          rose, a held deadman was published, teleop asked the controller for
                          something, the bridge was still ACTIVE after the Joy.
drive_enables_itself is injected while the bridge is disabled (detected: the bridge leaving
DISABLED); drive_drops_during_enabling while it is enabling, one drive held back so that
enabling lasts (detected: leaving ENABLING); long_safe_hold_shutdown is the bridge's
shutdown() from ACTIVE with safe_hold_time LONG_SAFE_HOLD; stale_joy runs the teleop node
beside the bridge and sends it, on `joy`, a Joy STALE_JOY_AGE old with the deadman and excite
held (detected: teleop's rejection); the bridge is then disabled on request (`~/disable`).
"""
from __future__ import annotations

import struct
import time

import numpy as np

from ebert_control.robot import N_JOINTS

# the faults, in the order they run
FAULTS = ["e_stop", "command_watchdog", "nan_command", "short_command", "drive_fault", "drive_drops_out_of_enabled",
          "drive_ignores_disable", "silent_drive", "bus_error", "board_dropout", "board_link_invalid",
          "board_garbage_bytes", "exception_in_cycle", "exception_in_downstream_node", "e_stop_during_enabling",
          "drive_enables_itself", "drive_drops_during_enabling", "future_stamp", "long_safe_hold_shutdown",
          "stale_joy"]
STALE_JOY_AGE = 10.0          # s: stale_joy's Joy (deadman + excite held) is this old
LONG_SAFE_HOLD = 2.5          # s: long_safe_hold_shutdown's safe_hold_time (the schema allows up to 5)


class _Commander:
    """The downstream node: a command for every motor_states sample (in-process)."""

    def __init__(self, theta0):
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState

        from ebert_control.nodes.streams import StreamNode, stream_publisher, stream_subscription
        from ebert_control.nodes.wire import joint_state_codec

        self.node = StreamNode("bench_commander", parameter_overrides=[
            Parameter("use_intra_process_comms", value=True)])
        self.theta0 = np.asarray(theta0, dtype=float)
        self.behaviour = "good"          # good | nan | short | silent | raise | future
        self.pub = stream_publisher(self.node, JointState, "motor_commands")
        self.codec = joint_state_codec(velocity=False, effort=False, check_lengths=False)
        stream_subscription(self.node, JointState, "motor_states", self._on_state)
        self.t0 = time.monotonic()

    def _on_state(self, data: bytes) -> None:
        b = self.behaviour
        if b == "silent":
            return
        if b == "raise":
            raise ZeroDivisionError("a downstream law divided by zero")
        cmd = self.theta0 + 0.02 * np.sin(2 * np.pi * 0.5 * (time.monotonic() - self.t0))
        if b == "future":                        # stamped an hour ahead of every clock here
            sec, nanosec = divmod(time.time_ns() + 3600 * 1_000_000_000, 1_000_000_000)
            self.pub.publish(self.codec.encode(sec, nanosec, cmd))
            return
        if b == "nan":
            cmd = np.full(N_JOINTS, np.nan)
        elif b == "short":                       # a well-formed JointState with 5 positions
            from rclpy.serialization import serialize_message
            from sensor_msgs.msg import JointState

            self.pub.publish(serialize_message(JointState(position=cmd[:5].tolist())))
            return
        self.pub.publish(self.codec.encode(0, 0, cmd))


class _Rig:
    """The loopback transport under test: its emulated drives and board, and itself."""

    def __init__(self, transport):
        self.transport, self.emulator, self.board = transport, transport.emulator, transport.board


def _drive_states(lb):
    out = [None] * N_JOINTS
    for d in lb.emulator.drives:
        out[d.joint] = d.sm.state
    return out


def run_faults(names=None, settle_s: float = 0.3, deadline_s: float = 4.0, log=None) -> list[dict]:
    """Run the named faults (default all); one dict per fault."""
    import can
    import rclpy
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter
    from std_msgs.msg import Bool

    from ebert_control.boards.protocol import FLAG_IMU_VALID, encode_sample
    from ebert_control.bridge.core import DISABLED_STATES, BridgeState
    from ebert_control.drives.cia402 import State
    from ebert_control.nodes.hardware_bridge import HardwareBridgeNode
    from ebert_control.nodes.spinning import make_executor

    names = FAULTS if names is None else list(names)
    unknown = [n for n in names if n not in FAULTS]
    if unknown:
        raise ValueError(f"unknown faults {unknown} (known: {', '.join(FAULTS)})")
    own_context = not rclpy.ok()
    if own_context:
        rclpy.init()
    node = HardwareBridgeNode(parameter_overrides=[Parameter("configure_at_start", value=False),
                                                   Parameter("use_intra_process_comms", value=True)])
    commander = _Commander(node.robot.theta0("standing"))
    ex = make_executor("events")
    ex.add_node(node)
    ex.add_node(commander.node)
    teleop = None
    if "stale_joy" in names:
        from sensor_msgs.msg import Joy

        from ebert_control.nodes.teleop import TeleopNode

        teleop = TeleopNode()
        ex.add_node(teleop)
        joy_pub = commander.node.create_publisher(Joy, "joy", 10)
        held_deadman: list[bool] = []
        commander.node.create_subscription(Bool, "deadman", lambda m: held_deadman.append(bool(m.data)), 10)
    results = []

    def spin_until(cond, seconds, each=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.002)
            if each is not None:
                each()
            if cond():
                return True
        return False

    try:
        for name in names:
            if node.lifecycle_state() != "unconfigured":
                node.trigger_cleanup()
            if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError(f"configure failed: {node._refusal}")
            b = node.bridge
            lb = _Rig(b.transport)
            commander.behaviour = "good"
            commander.t0 = time.monotonic()
            if not spin_until(lambda b=b: b.sensors.have_sample and b.sensors.link_valid, 10.0):
                raise RuntimeError("no sensor-board sample")
            commands: list[np.ndarray] = []
            motors: list[np.ndarray] = []

            # the closures below bind this fault's objects (they run within its iteration)
            def sample(motors=motors, lb=lb):
                motors.append(lb.emulator.theta.copy())

            inject_at = None
            enabling_drop = name == "drive_drops_during_enabling"
            if name == "drive_enables_itself":
                spin_until(lambda: False, settle_s)
                commands.append(b._output.copy())
                motors.append(lb.emulator.theta.copy())
                inject_at = time.monotonic()
                lb.emulator.drop_out(5, State.OPERATION_ENABLED)              # fl_knee
            elif enabling_drop:
                lb.emulator.ignore_controlwords(0)                          # fr_shoulder: enabling lasts
                ok, why = node.enable()
                if not ok:
                    raise RuntimeError(f"enable refused: {why}")
                if not spin_until(lambda lb=lb: _drive_states(lb)[7] is State.OPERATION_ENABLED, 2.0):
                    raise RuntimeError(f"hr_hip not enabled: {_drive_states(lb)[7]}")
                motors.append(lb.emulator.theta.copy())
                commands.append(b._output.copy())
                inject_at = time.monotonic()
                lb.emulator.drop_out(7)                                     # hr_hip falls back
                lb.emulator.ignore_controlwords(0, False)
            elif name == "e_stop_during_enabling":
                ok, why = node.enable()
                if not ok:
                    raise RuntimeError(f"enable refused: {why}")
                spin_until(lambda: False, 0.002)
                motors.append(lb.emulator.theta.copy())
                commands.append(b._output.copy())
                inject_at = time.monotonic()
                node._on_estop_topic(Bool(data=True))
            else:
                ok, why = node.enable()
                if not ok:
                    raise RuntimeError(f"enable refused: {why}")
                if not spin_until(lambda b=b: b.state is BridgeState.ACTIVE, 5.0):
                    raise RuntimeError(f"not active: {b.state.value} {b.cause}")
                spin_until(lambda: False, settle_s)
            orig_exchange = lb.transport.exchange

            def recording_exchange(targets, cws, commands=commands, orig_exchange=orig_exchange):
                commands.append(np.array(targets, dtype=float))
                return orig_exchange(targets, cws)

            lb.transport.exchange = recording_exchange
            shutdown_s = None
            if inject_at is None:
                commands.append(b._output.copy())
                motors.append(lb.emulator.theta.copy())
                rejected0 = b.counters.commands_rejected
                inject_at = time.monotonic()
                cycles_at = b.counters.cycles
                if name == "long_safe_hold_shutdown":
                    b.safe_hold_time = LONG_SAFE_HOLD
                    b.shutdown()                                             # the process's exit path
                    shutdown_s = time.monotonic() - inject_at
                elif name == "stale_joy":
                    rejected_joy0, n_deadman = teleop.joy_rejected, len(held_deadman)
                    buttons = [0] * 11
                    buttons[int(teleop.mapping.deadman_button)] = 1
                    buttons[int(teleop.mapping.buttons.excite)] = 1
                    joy = Joy(axes=[0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0], buttons=buttons)
                    joy.header.stamp.sec, joy.header.stamp.nanosec = divmod(
                        time.time_ns() - int(STALE_JOY_AGE * 1e9), 1_000_000_000)
                    joy_pub.publish(joy)
                    spin_until(lambda r0=rejected_joy0: teleop.joy_rejected > r0, 2.0)
                    joy_detected = time.monotonic() if teleop.joy_rejected > rejected_joy0 else None
                    spin_until(lambda: False, 0.2)
                    joy_facts = {"joy_rejected": joy_detected is not None,
                                 "deadman_held": any(held_deadman[n_deadman:]), "teleop_asked": bool(teleop.pending),
                                 "active_after_joy": b.state is BridgeState.ACTIVE}
                    node._srv_disable(None, type("R", (), {})())
                else:
                    _inject(name, node, b, lb, commander, can, struct, encode_sample, FLAG_IMU_VALID)
            else:
                rejected0 = b.counters.commands_rejected
                cycles_at = b.counters.cycles
            detected = [None]
            detected_cycles = [None]
            # what the bridge was in when the fault came: leaving it is the reaction
            if name == "drive_enables_itself":
                calm = BridgeState.DISABLED
            elif enabling_drop:
                calm = BridgeState.ENABLING
            else:
                calm = BridgeState.ACTIVE

            def watch(b=b, detected=detected, detected_cycles=detected_cycles, rejected0=rejected0, calm=calm,
                      cycles_at=cycles_at):
                sample()
                if detected[0] is None and (b.state is not calm or b._closed
                                            or b.counters.commands_rejected > rejected0):
                    detected[0] = time.monotonic()
                    detected_cycles[0] = b.counters.cycles - cycles_at

            if shutdown_s is not None and b.state is not BridgeState.ACTIVE:
                detected[0] = inject_at          # shutdown() leaves ACTIVE at its call (the hold begins)
                detected_cycles[0] = 0
            elif name == "stale_joy":
                detected[0] = joy_detected       # teleop's rejection (the bridge's stop is on request)
            elif detected[0] is None and b.state is not calm:
                detected[0] = inject_at          # the injection itself changed the state (the e-stop)
                detected_cycles[0] = b.counters.cycles - cycles_at

            if name == "drive_ignores_disable":
                # the fault shows only when the drives are told to disable
                spin_until(lambda: False, 0.05, watch)
                node._srv_disable(None, type("R", (), {})())
            spin_until(lambda b=b, detected=detected: detected[0] is not None and (
                b.state in (BridgeState.DISABLED, BridgeState.ERROR) or b._closed), deadline_s, watch)
            if name == "drive_enables_itself":       # ERROR until the drive is disabled again
                spin_until(lambda b=b: b.state is BridgeState.DISABLED, deadline_s, watch)
            spin_until(lambda: False, 0.05, sample)           # the drives' last steps after the bridge is at rest
            lb.transport.exchange = orig_exchange
            states = _drive_states(lb)
            cmd = np.array(commands + motors[:1])         # where each motor was, and every command since
            lo, hi = cmd.min(axis=0), cmd.max(axis=0)
            mot = np.array(motors)
            excursion = float(np.max(np.maximum(mot - hi, lo - mot).clip(min=0.0))) if len(mot) else 0.0
            seen = b.transport.states() if not b._closed else b._states
            rec = {"name": name,
                   "detected_ms": None if detected[0] is None else round((detected[0] - inject_at) * 1e3, 1),
                   "detected_cycles": detected_cycles[0],
                   "drive_states": [s.value for s in states],
                   "drives_disabled": all(s in DISABLED_STATES for s in states),
                   "uncommanded_motion_rad": round(excursion, 6), "end_mode": b.state.value,
                   "cause": b.cause, "error": b.error,
                   "drives_powered": [node.robot.joint_names[j] for j, s in enumerate(seen)
                                      if s not in DISABLED_STATES]}
            if shutdown_s is not None:
                rec["shutdown_s"] = round(shutdown_s, 3)
            if name == "exception_in_downstream_node":
                fails = node.pub_motor.local.failures if node.pub_motor.local is not None else {}
                rec["downstream_failures"] = int(sum(fails.values()))
            if name == "stale_joy":
                rec.update(joy_facts)
            results.append(rec)
            if log is not None:
                log(rec)
    finally:
        try:
            node.on_shutdown()
        finally:
            ex.remove_node(node)
            ex.remove_node(commander.node)
            if teleop is not None:
                ex.remove_node(teleop)
                teleop.destroy_node()
            commander.node.destroy_node()
            node.destroy_node()
            if own_context:
                rclpy.shutdown()
    return results


def _inject(name, node, b, lb, commander, can, struct, encode_sample, flag_imu_valid) -> None:
    from std_msgs.msg import Bool

    emu, board = lb.emulator, lb.board
    if name == "e_stop":
        node._on_estop_topic(Bool(data=True))
    elif name == "command_watchdog":
        commander.behaviour = "silent"
    elif name == "nan_command":
        commander.behaviour = "nan"
    elif name == "short_command":
        commander.behaviour = "short"
    elif name == "drive_fault":
        emu.inject_fault(4, 0x2310)
    elif name == "drive_drops_out_of_enabled":
        emu.drop_out(7)
    elif name == "drive_ignores_disable":
        emu.ignore_controlwords(10)
    elif name == "silent_drive":
        emu.silence(1, reaction=True)
    elif name == "bus_error":
        # bus-off on the hr leg's bus for 50 ms, then the controller's automatic recovery
        bus = lb.transport.buses[2]
        send, until = bus.send, time.monotonic() + 0.05

        def bus_off(*a, **k):
            if time.monotonic() < until:
                raise can.CanOperationError("bus-off")
            return send(*a, **k)
        bus.send = bus_off
    elif name == "board_dropout":
        board.alive = False
    elif name == "board_link_invalid":
        def send(t_us, q, gyro, accel):
            board.write_raw(encode_sample(board.seq, t_us, q, gyro, accel, flag_imu_valid))
            board.seq = (board.seq + 1) & 0xFFFF
        board.send = send
    elif name == "board_garbage_bytes":
        rng = np.random.default_rng(7)

        def send(t_us, q, gyro, accel):
            board.write_raw(rng.integers(0, 256, 48, dtype=np.uint8).tobytes())
        board.send = send
    elif name == "exception_in_cycle":
        poll = b.board.poll
        state = {"n": 0}

        def bad_poll():
            state["n"] += 1
            if state["n"] == 1:
                raise struct.error("unpack requires a buffer of 41 bytes")
            return poll()
        b.board.poll = bad_poll
    elif name == "exception_in_downstream_node":
        commander.behaviour = "raise"
    elif name == "future_stamp":
        commander.behaviour = "future"
    else:
        raise ValueError(name)

