"""EtherCAT faults on the real path (pysoem/SOEM against the emulated segment), one run each:
the bridge core cycling at 1 kHz with its drives enabled, a fault injected, and what follows
timed: the bridge leaving ACTIVE (its safe state: hold, quick stop, disable) with the cause it
names, and the emulated drives' own states. Used by test_ethercat_segment.py and by
`ebert-bench ethercat-faults` (and callable from a fault benchmark as `run_all()`).

Faults: link_down (`ip link set` down inside the namespace), emulator_killed (SIGKILL of the
slaves' process), slave_to_safe_op / slave_to_safe_op_with_al_code (one slave leaves OP by
itself, with or without an AL status code), working_counter_mismatch (one slave stops taking
part in process data), bridge_killed (SIGKILL of a bridge process: the slaves' SM watchdog
drops the outputs and the drives quick-stop).

The cycling thread runs at SCHED_FIFO 20 where permitted, as docs/realtime.md sets up the
robot's bridge: on a loaded machine a normal thread can be held off for longer than the
slaves' 100 ms watchdog, which is then a true fault of that set-up."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

FAULTS = {
    "link_down": ("ip link set ecat1 down inside the namespace", lambda seg: seg.set_link(False)),
    "emulator_killed": ("SIGKILL of the slaves' process", lambda seg: seg.kill_emulator()),
    "slave_to_safe_op": ("slave 9 goes to SAFE-OP by itself",
                         lambda seg: seg.command(cmd="al_fault", slave=9, state="SAFE-OP", code=0)),
    "slave_to_safe_op_with_al_code": ("slave 4 goes to SAFE-OP with AL status code 0x001A",
                                      lambda seg: seg.command(cmd="al_fault", slave=4, state="SAFE-OP",
                                                              code=0x001A)),
    "working_counter_mismatch": ("slave 7 stops processing process data",
                                 lambda seg: seg.command(cmd="pd_fault", slave=7)),
}


def _bridge(seg, settings):
    from ebert_control.boards.serial_link import BoardReader
    from ebert_control.bridge.core import Bridge
    from ebert_control.drives.ethercat import EtherCatMaster
    from ebert_control.robot import default

    robot = default()
    s = seg.bridge_settings(settings)
    m = EtherCatMaster.from_settings(s, robot)
    m.configure()
    return Bridge(robot, s, m, BoardReader(seg.board_port, s.sensor_board.baudrate))


CYCLE_PRIORITY = 20       # SCHED_FIFO of the cycling thread where permitted, as the robot's bridge runs


def cycle_until(bridge, seconds: float, until, what: str) -> float:
    """Cycle at 1 kHz, commanding the held position, until `until(bridge)`; returns when (monotonic)."""
    from ebert_control.realtime import fifo

    with fifo(CYCLE_PRIORITY):
        return _cycle_until(bridge, seconds, until, what)


def _cycle_until(bridge, seconds: float, until, what: str) -> float:
    end = time.monotonic() + seconds
    nxt = time.monotonic()
    while time.monotonic() < end:
        bridge.cycle()
        if bridge.state.value == "active":
            bridge.set_command(bridge._output)
        if until(bridge):
            return time.monotonic()
        nxt += 0.001
        time.sleep(max(0.0, nxt - time.monotonic()))
    raise AssertionError(f"{what}: not within {seconds} s; bridge {bridge.state.value}, cause {bridge.cause!r}, "
                         f"events {bridge.events[-5:]}")


def active_bridge(seg, settings):
    bridge = _bridge(seg, settings)
    try:
        cycle_until(bridge, 5.0, lambda b: b.sensors.have_sample, "first sensor-board sample")
        ok, why = bridge.request_enable()
        if not ok:
            raise AssertionError(f"enable refused: {why}")
        cycle_until(bridge, 5.0, lambda b: b.state.value == "active", "drives enabled")
    except AssertionError as exc:
        st = seg.status()
        raise AssertionError(f"{exc}; emulator {seg.scheduling}, longest loop gap {st['max_loop_gap_ms']} ms, "
                             f"{st['loop_gaps_over_5ms']} gaps over 5 ms") from None
    return bridge


def run_fault(name: str, settings: dict | None = None) -> dict:
    """One fault on a fresh segment: the bridge's cause, its times to safe hold and to disabled
    (ms from the injection: to leaving ACTIVE, and to DISABLED or to ERROR, where the bridge names
the drives it cannot confirm disabled) and the emulated drives' final states (None once their
process is gone)."""
    from ebert_control import config
    from ebert_control.realtime import frozen_heap
    from ebert_emulation.drives.ecat_segment import EmulatedSegment

    settings = settings or config.load("bridge")
    what, inject = FAULTS[name]
    with frozen_heap(), EmulatedSegment() as seg:       # the bridge node's heap is frozen once built
        bridge = active_bridge(seg, settings)
        try:
            t0 = time.monotonic()
            inject(seg)
            t_hold = cycle_until(bridge, 5.0, lambda b: b.state.value != "active", "bridge leaves ACTIVE")
            # disabled, or ERROR naming the drives it cannot confirm disabled (it no longer hears them)
            t_off = cycle_until(bridge, 5.0, lambda b: b.state.value in ("disabled", "error"),
                                "bridge disabled (or in error naming the drives)")
            drives = None
            emulator = {"scheduling": seg.scheduling}
            if name != "emulator_killed":
                st = seg.wait_status(lambda st: all(s["drive"] == "switch on disabled" for s in st["slaves"]),
                                     3.0, "every drive disabled")
                drives = [{k: s[k] for k in ("al_state", "al_error", "al_code", "drive", "watchdog_expiries")}
                          for s in st["slaves"]]
                emulator.update(max_loop_gap_ms=st["max_loop_gap_ms"], loop_gaps_over_5ms=st["loop_gaps_over_5ms"])
            return {"fault": name, "what": what, "cause": bridge.cause, "bridge_mode": bridge.state.value,
                    "emulator": emulator,
                    "bridge_error": bridge.error, "joints": list(bridge.names),
                    "ms_to_safe_hold": 1e3 * (t_hold - t0), "ms_to_disabled": 1e3 * (t_off - t0),
                    "drives": drives, "events": list(bridge.events)}
        finally:
            bridge.transport.close()
            bridge.board.close()


BRIDGE_PROCESS = """
import json, sys, time
import numpy as np
from ebert_control import config
settings = config.from_data("bridge", json.loads(sys.argv[1]))
from ebert_control.boards.serial_link import BoardReader
from ebert_control.bridge.core import Bridge
from ebert_control.drives.ethercat import EtherCatMaster
from ebert_control.realtime import fifo, freeze_heap
from ebert_control.robot import default
fifo(20).__enter__()                                # as the robot's bridge runs (where permitted)
robot = default()
m = EtherCatMaster.from_settings(settings, robot)
m.configure()
b = Bridge(robot, settings, m, BoardReader(settings.sensor_board.port, 2000000))
freeze_heap()                                       # as the bridge node, once built
nxt = t0 = time.monotonic(); said = False; start = None
while True:
    b.cycle()
    if b.sensors.have_sample and b.state.value == "disabled" and not said:
        b.request_enable()
    if b.state.value == "active":
        start = b._output.copy() if start is None else start
        b.set_command(start + 0.1 * np.sin(2 * np.pi * (time.monotonic() - t0)))   # moving when killed
        if not said:
            print("active", flush=True); said = True
    nxt += 0.001
    time.sleep(max(0.0, nxt - time.monotonic()))
"""


def run_bridge_killed(settings: dict | None = None) -> dict:
    """SIGKILL of a bridge process with the drives enabled and moving: when each slave's SM
    watchdog expired, when each drive entered quick stop and when it was disabled (ms from the kill)."""
    from ebert_control import config
    from ebert_emulation.drives.ecat_segment import EmulatedSegment

    settings = settings or config.load("bridge")
    with EmulatedSegment() as seg:
        data = json.dumps(config.as_dict(seg.bridge_settings(settings)))
        proc = subprocess.Popen([sys.executable, "-c", BRIDGE_PROCESS, data],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stdout.readline()
            if line.strip() != "active":
                raise AssertionError(f"bridge process did not enable: {line!r} "
                                     f"{proc.stderr.read() if proc.poll() is not None else ''}")
            seg.wait_status(lambda st: all(s["drive"] == "operation enabled" and s["al_state"] == "OP"
                                           for s in st["slaves"]), 5.0, "12 drives enabled in OP")
            n_events = len(seg.events)
            killed = time.monotonic()          # the emulator's event times are CLOCK_MONOTONIC too
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
            st = seg.wait_status(lambda st: all(s["drive"] == "switch on disabled" for s in st["slaves"]),
                                 3.0, "every drive quick-stopped and disabled")
            events = seg.events[n_events:]
        finally:
            if proc.poll() is None:
                proc.kill()

    def times(text):
        return [1e3 * (t - killed) for t, e in events if text in e]

    return {"fault": "bridge_killed", "what": "SIGKILL of the bridge process",
            "watchdog_ms": settings.ethercat.sm_watchdog * 1e3,
            "ms_to_watchdog_expiry": times("SM watchdog expired"),
            "ms_to_quick_stop": times("drive operation enabled -> quick stop active"),
            "ms_to_disabled": times("quick stop done, drive switch on disabled"),
            "slaves": [{k: s[k] for k in ("al_state", "al_error", "al_code", "drive")} for s in st["slaves"]],
            "events": [e for _, e in events]}


def run_all(settings=None) -> list[dict]:
    return [run_fault(name, settings) for name in FAULTS] + [run_bridge_killed(settings)]
