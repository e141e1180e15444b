"""The EtherCAT master through the real pysoem/SOEM against the emulated segment: 12 slaves
in another process on a veth pair inside a network namespace each test creates and deletes.

Skipped, with the reason printed, where namespaces or raw sockets are not available (not root,
no iproute2, no pysoem)."""
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from ebert_control import config
from ebert_control.drives import cia402
from ebert_control.drives.cia402 import State
from ebert_control.drives.ecat_segment import EmulatedSegment, SegmentUnavailable, unavailable_reason
from ebert_control.drives.ethercat import RXPDO_ENTRIES, TXPDO_ENTRIES, EtherCatMaster
from ebert_control.drives.interface import DriveError

WHY = unavailable_reason()
if WHY:
    print(f"test_ethercat_segment skipped: {WHY}", file=sys.stderr)
pytestmark = pytest.mark.skipif(WHY is not None, reason=f"emulated EtherCAT segment unavailable: {WHY}")

SETTINGS = config.load("bridge")


@pytest.fixture
def segment():
    try:
        with EmulatedSegment() as seg:
            yield seg
    except SegmentUnavailable as exc:
        print(f"emulated EtherCAT segment unavailable: {exc}", file=sys.stderr)
        pytest.skip(str(exc))


def _master(seg, **overrides):
    cfg = dict(seg.bridge_settings(SETTINGS)["ethercat"], **overrides)
    from ebert_control.robot import JOINT_NAMES

    return EtherCatMaster.from_settings(cfg, 1000, list(JOINT_NAMES))


def _namespaces() -> set:
    return set(subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split())


def test_soem_configures_every_slave_over_coe_and_reaches_op(segment):
    m = _master(segment)
    try:
        m.configure()
        assert [s["al_state"] for s in segment.status()["slaves"]] == ["SAFE-OP"] * 12
        for _ in range(100):                             # the first cycles request OP
            m.exchange(m._feedback.theta.copy(), np.zeros(12, dtype=np.int64))
            time.sleep(0.001)
            if m.operational:
                break
        st = segment.status()
        assert [s["al_state"] for s in st["slaves"]] == ["OP"] * 12
        for s in st["slaves"]:
            assert not s["al_error"] and s["al_code"] == 0
            # the vendor default mapping (2 entries each way) was replaced by ours, over SDO in config_func
            assert s["rx_map"] == [f"0x{e:08X}" for e in RXPDO_ENTRIES]
            assert s["tx_map"] == [f"0x{e:08X}" for e in TXPDO_ENTRIES]
            assert (s["abort_connection_option"], s["quick_stop_option"]) == (3, 2)    # vendor defaults 0 and 6
            assert s["watchdog_ms"] == pytest.approx(100.0)                          # ESC 0x0400/0x0420 as written
            assert s["mode"] == int(cia402.OpMode.CSP) and s["drive"] == "switch on disabled"
        assert m.configured_watchdog_s == [pytest.approx(0.1)] * 12
        assert m.master.expected_wkc == 36               # LRW: 2 (outputs) + 1 (inputs) per slave
        assert [s.name for s in m.master.slaves][0].startswith("eBert CiA 402 servo")   # SII strings category
    finally:
        m.close()
    assert segment.status()["slaves"][0]["al_state"] == "INIT"


def test_cycle_enables_the_drives_and_tracks_targets_with_the_working_counter_checked(segment):
    m = _master(segment)
    m.configure()
    try:
        theta0 = m._feedback.theta.copy()
        goal = theta0 + 0.05
        fresh = 0
        for k in range(400):
            cw = np.array([cia402.controlword_towards(s, State.OPERATION_ENABLED) for s in m.states()])
            fb = m.exchange(theta0 if k < 50 else goal, cw)
            fresh += bool(fb.fresh.all())
            time.sleep(0.001)
        assert all(s is State.OPERATION_ENABLED for s in m.states())
        np.testing.assert_allclose(fb.theta, goal, atol=2e-3)
        assert fresh >= 390, f"only {fresh} of 400 cycles returned the expected working counter"
        st = segment.status()
        np.testing.assert_allclose([s["theta"] for s in st["slaves"]], goal, atol=2e-3)
    finally:
        m.close()


def test_a_slave_whose_identity_differs_is_refused_and_nothing_is_enabled():
    ident = dict(SETTINGS["ethercat"]["identity"], product_code=0x00402999)
    try:
        seg = EmulatedSegment(identity=ident)
    except SegmentUnavailable as exc:
        pytest.skip(str(exc))
    with seg:
        m = _master(seg)
        with pytest.raises(DriveError, match=r"EtherCAT slave 0, fr_shoulder .*identity vendor 0x00000EBE "
                                             r"product 0x00402999 does not match .*product_code 0x00402001"):
            m.configure()
        m.close()
        st = seg.status()
        assert all(s["al_state"] != "OP" and s["drive"] == "switch on disabled" for s in st["slaves"])


def test_sdo_expedited_normal_and_segmented_transfers_and_aborts(segment):
    m = _master(segment)
    m.configure()
    try:
        slave = m.master.slaves[5]
        assert slave.sdo_read(0x1008, 0) == b"eBert CiA 402 servo (emulated EtherCAT slave)"   # normal upload
        assert struct.unpack("<I", slave.sdo_read(0x1000, 0))[0] == cia402.DEVICE_TYPE_SERVO  # expedited
        table = bytes((7 * k) & 0xFF for k in range(300))            # beyond one 128-byte mailbox
        slave.sdo_write(0x2100, 0, table)                              # segmented download
        assert slave.sdo_read(0x2100, 0, 300) == table                 # segmented upload
        with pytest.raises(DriveError, match=r"slave 5, fl_knee.*0x1000:0 failed: abort 0x06010002"):
            m._sdo_write(5, 0x1000, 0, struct.pack("<I", 0))           # read-only
        with pytest.raises(DriveError, match=r"0x6099:0 failed: abort 0x06020000"):
            m._sdo_read(5, 0x6099, 0, "<I")                            # no such object
        with pytest.raises(DriveError, match=r"0x1600:1 failed: abort 0x08000022"):
            m._sdo_write(5, 0x1600, 1, struct.pack("<I", RXPDO_ENTRIES[0]))   # mapping outside PRE-OP
    finally:
        m.close()


def test_al_state_machine_refuses_a_skipped_transition_with_its_status_code(segment):
    import pysoem

    m = _master(segment)
    m.master = pysoem.Master()
    m._open()
    try:
        assert m.master.config_init() == 12
        assert m.master.state_check(pysoem.PREOP_STATE, 50_000) == pysoem.PREOP_STATE
        slave = m.master.slaves[2]
        slave.state = pysoem.OP_STATE                    # PRE-OP -> OP skips SAFE-OP
        slave.write_state()
        slave.state_check(pysoem.OP_STATE, 20_000)
        assert slave.state == pysoem.PREOP_STATE | 0x10 and slave.al_status == 0x0011
        slave.state = pysoem.INIT_STATE | 0x10           # acknowledged: back to INIT without the error
        slave.write_state()
        slave.state_check(pysoem.INIT_STATE, 50_000)
        assert slave.state == pysoem.INIT_STATE and slave.al_status == 0
    finally:
        m.close()


def test_namespace_is_deleted_after_use_and_after_a_failure():
    before = _namespaces()
    with pytest.raises(RuntimeError, match="boom"):
        with EmulatedSegment() as seg:
            assert seg.netns in _namespaces()
            raise RuntimeError("boom")
    assert _namespaces() <= before


# ---- faults on the real path: the bridge reaches its safe state with the cause named ----------

def _bridge(seg):
    from ebert_control.boards.serial_link import BoardReader
    from ebert_control.bridge.core import Bridge
    from ebert_control.robot import default

    robot = default()
    settings = seg.bridge_settings(SETTINGS)
    m = EtherCatMaster.from_settings(settings["ethercat"], settings["rate_hz"], list(robot.joint_names))
    m.configure()
    return Bridge(robot, settings, m, BoardReader(seg.board_port, settings["sensor_board"]["baudrate"]))


def _run(bridge, seconds, until, what):
    """Cycle at 1 kHz with a fresh command (the held position) until `until(bridge)`."""
    end = time.monotonic() + seconds
    nxt = time.monotonic()
    while time.monotonic() < end:
        bridge.cycle()
        if bridge.mode.value == "active":
            bridge.set_command(bridge._output)
        if until(bridge):
            return
        nxt += 0.001
        time.sleep(max(0.0, nxt - time.monotonic()))
    raise AssertionError(f"{what}: not within {seconds} s; bridge {bridge.mode.value}, cause {bridge.cause!r}, "
                         f"events {bridge.events[-5:]}")


def _active_bridge(seg):
    bridge = _bridge(seg)
    _run(bridge, 5.0, lambda b: b._have_sample, "first sensor-board sample")
    ok, why = bridge.request_enable()
    assert ok, why
    _run(bridge, 5.0, lambda b: b.mode.value == "active", "drives enabled")
    return bridge


FAULTS = {
    "link_down": (lambda seg: seg.set_link(False), r"EtherCAT: (no frame returned for \d+ cycles .*; )?link no carrier on ecat0"),
    "emulator_killed": (lambda seg: seg.kill_emulator(), r"EtherCAT: (no frame returned .*; )?no slave answers on ecat0 \(link up\)"),
    "slave_to_safe_op_with_al_code": (lambda seg: seg.command(cmd="al_fault", slave=4, state="SAFE-OP", code=0x001A),
                                      r"EtherCAT slave 4, fl_hip .* in SAFE-OP \+ ERROR, AL status code 0x001A "
                                      r"\(synchronization error\)"),
    "slave_to_safe_op": (lambda seg: seg.command(cmd="al_fault", slave=9, state="SAFE-OP", code=0),
                         r"EtherCAT slave 9, hl_shoulder .* in SAFE-OP$"),
    "working_counter_mismatch": (lambda seg: seg.command(cmd="pd_fault", slave=7),
                                 r"EtherCAT: working counter 33 != expected 36 for \d+ cycles .*; every slave reports OP"),
}


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_fault_brings_the_bridge_to_its_safe_state_with_the_cause_named(segment, fault):
    inject, cause = FAULTS[fault]
    bridge = _active_bridge(segment)
    try:
        inject(segment)
        # disabled, or (drives the master no longer hears) the error state naming them
        _run(bridge, 5.0, lambda b: b.mode.value in ("disabled", "error"), "safe state (hold, quick stop, disabled)")
        assert bridge.mode.value == "disabled" or all(n in bridge.error for n in bridge.names), bridge.error
        assert any(e.startswith("safe hold") for e in bridge.events) or bridge.cause
        import re
        # a slave sent to SAFE-OP: its drive's own reaction (leaving operation enabled) may show
        # before the master's AL state check; the bridge then names that drive
        dropped = {"slave_to_safe_op": "hl_shoulder", "slave_to_safe_op_with_al_code": "fl_hip"}.get(fault)
        assert re.search(cause, bridge.cause) or (
            dropped and bridge.cause.startswith(f"drive left operation enabled: {dropped} ")), bridge.cause
        if fault != "emulator_killed":
            # the drives end disabled whatever reached them: the bridge's quick stop and disable, or
            # their own reaction (abort connection option on a lost master, quick stop option 2)
            st = segment.wait_status(lambda st: all(s["drive"] == "switch on disabled" for s in st["slaves"]),
                                     3.0, "every drive disabled")
            if fault == "link_down":
                assert all(s["al_code"] == 0x001B and s["watchdog_expiries"] == 1 for s in st["slaves"])
    finally:
        bridge.transport.close()
        bridge.board.close()


BRIDGE_PROCESS = """
import json, sys, time
settings = json.loads(sys.argv[1])
from ebert_control.boards.serial_link import BoardReader
from ebert_control.bridge.core import Bridge
from ebert_control.drives.ethercat import EtherCatMaster
from ebert_control.robot import default
robot = default()
m = EtherCatMaster.from_settings(settings["ethercat"], 1000, list(robot.joint_names))
m.configure()
b = Bridge(robot, settings, m, BoardReader(settings["sensor_board"]["port"], 2000000))
import numpy as np
nxt = t0 = time.monotonic(); said = False; start = None
while True:
    b.cycle()
    if b._have_sample and b.mode.value == "disabled" and not said:
        b.request_enable()
    if b.mode.value == "active":
        start = b._output.copy() if start is None else start
        b.set_command(start + 0.1 * np.sin(2 * np.pi * (time.monotonic() - t0)))   # moving when killed
        if not said:
            print("active", flush=True); said = True
    nxt += 0.001
    time.sleep(max(0.0, nxt - time.monotonic()))
"""


def test_bridge_process_killed_the_slaves_watchdog_drops_outputs_and_the_drives_quick_stop(segment):
    import json

    proc = subprocess.Popen([sys.executable, "-c", BRIDGE_PROCESS, json.dumps(segment.bridge_settings(SETTINGS))],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "active", proc.stderr.read() if proc.poll() is not None else line
        segment.wait_status(lambda st: all(s["drive"] == "operation enabled" and s["al_state"] == "OP"
                                           for s in st["slaves"]), 5.0, "12 drives enabled in OP")
        n_events = len(segment.events)
        killed = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        st = segment.wait_status(lambda st: all(s["drive"] == "switch on disabled" for s in st["slaves"]),
                                 3.0, "every drive quick-stopped and disabled")
        assert all(s["al_state"] == "SAFE-OP" and s["al_error"] and s["al_code"] == 0x001B for s in st["slaves"])
        events = segment.events[n_events:]
        expired = [t for t, e in events if "SM watchdog expired" in e]
        stopped = [t for t, e in events if "drive operation enabled -> quick stop active" in e]
        disabled = [t for t, e in events if "quick stop done, drive switch on disabled" in e]
        assert len(expired) == len(stopped) == len(disabled) == 12, events
        # the emulator's clock is CLOCK_MONOTONIC too: times from the kill
        print(f"bridge SIGKILLed: SM watchdog (100 ms) expired after {1e3 * (min(expired) - killed):.0f}-"
              f"{1e3 * (max(expired) - killed):.0f} ms, all 12 drives disabled after "
              f"{1e3 * (max(disabled) - killed):.0f} ms", file=sys.stderr)
        assert 0.09 <= min(expired) - killed and max(expired) - killed < 0.6
    finally:
        if proc.poll() is None:
            proc.kill()


def test_ebert_up_composed_runs_mode_3_on_the_emulated_segment_and_cleans_up():
    before = _namespaces()
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--transport", "ethercat",
                           "--emulated-segment", "--mode", "3", "--excite", "2", "--duration", "3"],
                          capture_output=True, text=True, timeout=120)
    err = proc.stderr
    assert proc.returncode == 0, err[-2000:]
    assert "emulated EtherCAT segment: 12 slaves on ecat1" in err
    assert "active: all drives operation enabled" in err and "excite mode 3: ok" in err, err[-2000:]
    assert "hardware_bridge: drives disabled at shutdown" in err
    assert "fault" not in err, err[-2000:]
    assert _namespaces() <= before


def test_ebert_up_emulated_segment_needs_the_ethercat_transport():
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--transport", "can", "--emulated-segment",
                           "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--emulated-segment needs --transport ethercat" in proc.stderr
