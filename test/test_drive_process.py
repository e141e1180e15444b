"""The emulated drives in a process of their own (bridge.yaml can.emulator: process), behind
python-can serial-interface CAN wires over pseudo-terminals: a dead bridge (SIGKILL) or a cut
wire stops the master's heartbeat, and every drive quick-stops and disables by itself within
its consumer heartbeat time (0x1016), with EMCY 0x8130. The drives' own event log (monotonic
clock, shared by the processes) gives the times."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from waiting import EVENT, START, wait_for

from ebert_control import config
from ebert_control.bridge.core import BridgeState
from ebert_control.drives.cia402 import State
from ebert_control.robot import JOINT_NAMES, N_JOINTS
from ebert_emulation.loopback import make_loopback

pytest.importorskip("rclpy")
import rclpy
from std_srvs.srv import Trigger


def events(path):
    if not os.path.exists(path):
        return []
    out = []
    for line in open(path):
        try:
            out.append(json.loads(line))
        except ValueError:
            pass                       # a line being written
    return out


def first(evs, joint, text, after):
    return next((e["t"] for e in evs if e.get("joint") == joint and text in e["event"] and e["t"] >= after), None)


def stopped_by_themselves(log, t0, consumer):
    """Per drive: (heartbeat lost, quick stop active, switch on disabled) times after t0; every
    drive must reach all three, in that order. How soon after the consumer time is a timing
    figure (printed by the callers, measured by `ebert-bench faults`), not asserted here."""
    def complete():
        evs = events(log)
        return all(first(evs, j, "switch on disabled", t0) is not None for j in JOINT_NAMES)

    wait_for(complete, EVENT, "every drive to disable itself", observe=lambda: events(log)[-15:])
    evs = events(log)
    times = {}
    for j in JOINT_NAMES:
        lost = first(evs, j, "heartbeat of node 127 lost", t0)
        qs = first(evs, j, "quick stop active", t0)
        off = first(evs, j, "switch on disabled", t0)
        assert lost is not None and qs is not None and off is not None, (j, evs[-20:])
        assert lost <= qs <= off, (j, lost, qs, off)
        times[j] = (lost - t0, qs - t0, off - t0)
    return times


@pytest.fixture
def process_settings():
    return config.with_values(config.load("bridge"), {"can.emulator": "process"})


def test_a_cut_wire_stops_every_drive_and_the_bridge(robot, process_settings, tmp_path, monkeypatch):
    log = str(tmp_path / "drives.log")
    monkeypatch.setenv("EBERT_DRIVE_EMULATOR_LOG", log)
    lb = make_loopback(robot, process_settings, "rigid")
    try:
        b = lb.bridge
        theta0 = robot.theta0("standing")

        def cycle():
            b.set_command(theta0)
            b.cycle()
            time.sleep(0.0005)

        wait_for(lambda: b.board.parser.frames > 0
                 and all(s is State.SWITCH_ON_DISABLED for s in lb.transport.states()),
                 START, "a sensor-board frame and every drive switch-on disabled", step=cycle,
                 observe=lambda: (b.board.parser.frames, [s.name for s in lb.transport.states()]))
        ok, why = b.request_enable()
        assert ok, why
        wait_for(lambda: b.state is BridgeState.ACTIVE, EVENT, "the bridge to become active", step=cycle,
                 observe=lambda: (b.state, b.cause))
        consumer = process_settings.can.consumer_heartbeat_ms * 1e-3
        t_cut = time.monotonic()
        lb.emulator.cut()
        wait_for(lambda: b.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING, BridgeState.DISABLED), EVENT,
                 "the bridge to see the cut wire", step=cycle, observe=lambda: (b.state, b.cause))
        times = stopped_by_themselves(log, t_cut, consumer)
        print(f"cut wire: every drive disabled itself {max(t[2] for t in times.values()) * 1e3:.0f} ms after the "
              f"cut (consumer heartbeat time {consumer * 1e3:.0f} ms); bridge: {b.cause}")
        assert "heartbeat lost" in b.cause or "no feedback" in b.cause, b.cause
    finally:
        lb.close()
    assert lb.emulator.process.poll() is not None          # the drives' process ended with the bridge


@pytest.mark.ros_graph
def test_the_drives_stop_when_the_bridge_process_is_killed(tmp_path):
    data = yaml.safe_load((config.config_dir() / "bridge.yaml").read_text())
    data["can"]["emulator"] = "process"
    data["drives"]["eds"] = str(config.config_dir() / data["drives"]["eds"])
    cfg = tmp_path / "bridge.yaml"
    cfg.write_text(yaml.safe_dump(data))
    log = str(tmp_path / "drives.log")
    env = dict(os.environ, EBERT_DRIVE_EMULATOR_LOG=log)
    out = open(tmp_path / "bridge.log", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.nodes.hardware_bridge", "--ros-args",
                             "-p", f"bridge_config:={cfg}"], stderr=out, env=env)
    rclpy.init()
    node = rclpy.create_node("drive_process_test")
    try:
        cli = node.create_client(Trigger, "/hardware_bridge/enable")
        assert cli.wait_for_service(timeout_sec=60), "no /hardware_bridge/enable"
        fut = cli.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, fut, timeout_sec=60)      # a loaded host: seconds
        assert fut.done(), "no answer from /hardware_bridge/enable within 60 s"
        assert fut.result().success, fut.result().message
        wait_for(lambda: all(first(events(log), j, "operation enabled", 0) for j in JOINT_NAMES), EVENT,
                 "every drive operation enabled", observe=lambda: events(log)[-5:])
        t_kill = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        consumer = data["can"]["consumer_heartbeat_ms"] * 1e-3
        times = stopped_by_themselves(log, t_kill, consumer)
        evs = events(log)
        assert any(e.get("event") == "parent gone" for e in evs)
        worst_qs = max(t[1] for t in times.values())
        worst = max(t[2] for t in times.values())
        print(f"SIGKILL: every drive in quick stop within {worst_qs * 1e3:.0f} ms and disabled within "
              f"{worst * 1e3:.0f} ms of the kill (consumer heartbeat time {consumer * 1e3:.0f} ms)")
    finally:
        node.destroy_node()
        rclpy.shutdown()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        out.close()
    # the orphaned drives' process ends by itself once its drives are off
    wait_for(lambda: any(e.get("event") == "parent gone" for e in events(log)), EVENT, "parent gone logged",
             observe=lambda: events(log)[-5:])


def test_the_pty_wire_carries_a_cycle_of_frames_in_both_directions(robot, process_settings):
    # 28 frames a cycle (4 SYNC, 12 RPDO1, 12 TPDO1) over four wires: every TPDO1 of 200 cycles
    # arrives (the time each cycle takes is a benchmark's business: ebert-bench bridge)
    lb = make_loopback(robot, process_settings, "rigid")
    try:
        m = lb.transport
        m.feedback_timeout = 0.05
        for _ in range(200):
            fb = m.exchange(np.tile(robot.theta0("standing"), 1), np.zeros(N_JOINTS, dtype=np.int64))
            assert fb.fresh.all(), fb.fresh
        assert all(s is State.SWITCH_ON_DISABLED for s in m.states())
    finally:
        lb.close()


def test_the_emulated_drives_step_once_per_sync_round_whatever_order_the_buses_come_in(robot):
    """A process of its own sees the buses' SYNCs one at a time: the physics (and the board's
    sample) steps once the round has every bus's SYNC, not once per SYNC; a bus that falls
    silent does not stop the others (its next SYNC ends the round so far)."""
    import uuid

    import can

    from ebert_control.drives.canopen import SYNC, assign_nodes
    from ebert_emulation.drives.emulator import CanDriveEmulator
    from ebert_emulation.drives.loopback_bus import LoopbackBus
    from ebert_emulation.plants import make_plant

    cfg = config.load("bridge").can
    tag = uuid.uuid4().hex[:8]
    channels = [f"{b.channel}-{tag}" for b in cfg.buses]
    master = [LoopbackBus(channel=c) for c in channels]
    drives = [LoopbackBus(channel=c) for c in channels]
    try:
        emulator = CanDriveEmulator(drives, assign_nodes(cfg.buses, cfg.node_id_base), robot,
                                    make_plant("rigid", robot), robot.theta0("standing"))
        sync = can.Message(arbitration_id=SYNC, is_extended_id=False, data=b"")
        for _ in range(3):                               # each bus's SYNC in a poll of its own
            for bus in master:
                bus.send(sync)
                emulator.poll()
        assert emulator.cycles == 3
        for bus in master:                               # all four in one poll (the in-process fake)
            bus.send(sync)
        emulator.poll()
        assert emulator.cycles == 4
        for _ in range(2):                               # bus 2 silent: the others still step, once a round
            for b, bus in enumerate(master):
                if b != 2:
                    bus.send(sync)
                    emulator.poll()
        assert emulator.cycles == 5                      # the second round's first SYNC ended the first
    finally:
        for bus in master + drives:
            bus.shutdown()


def test_the_pty_wire_parses_frames_split_anywhere_and_resynchronises_after_garbage():
    """python-can's serial framing (0xAA, stamp, DLC, id, data, 0xBB) back into the frames sent,
    as python-can's keyword constructor makes them, whatever the chunks the pty hands over;
    garbage and a bad delimiter are skipped and counted."""
    import can

    from ebert_emulation.drives.pty_bus import FrameParser, encode

    rng = np.random.default_rng(3)
    sent = [can.Message(arbitration_id=int(rng.integers(0, 0x800)), is_extended_id=False,
                        data=bytes(rng.integers(0, 256, size=int(rng.integers(0, 9))).tolist()), timestamp=0.5 + i)
            for i in range(200)]
    sent.append(can.Message(arbitration_id=0x1ABCDEF, is_extended_id=True, data=b"\x01\x02", timestamp=7.0))
    stream = b"".join(encode(m) for m in sent)
    for _ in range(20):
        parser, got, pos = FrameParser(), [], 0
        while pos < len(stream):                           # chunks of 1 to 64 bytes
            k = int(rng.integers(1, 65))
            got += parser.feed(stream[pos:pos + k])
            pos += k
        assert parser.bad == 0 and len(got) == len(sent)
        for a, b in zip(got, sent, strict=True):
            want = can.Message(timestamp=b.timestamp, arbitration_id=b.arbitration_id, is_extended_id=b.is_extended_id,
                               dlc=b.dlc, data=bytes(b.data), check=False)
            assert a.equals(want, timestamp_delta=None) and a.timestamp == want.timestamp and a.is_rx
    bad = bytearray(encode(sent[0]))
    bad[-1] = 0x00                                         # its delimiter lost
    parser = FrameParser()
    got = parser.feed(b"\x11\x22" + bytes(bad) + encode(sent[1]) + encode(sent[2]))
    assert [m.arbitration_id for m in got] == [sent[1].arbitration_id, sent[2].arbitration_id] and parser.bad >= 2
