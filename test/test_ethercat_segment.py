"""The EtherCAT master through the real pysoem/SOEM against the emulated segment: 12 slaves
in another process on a veth pair inside a network namespace each test creates and deletes.

Skipped, with the reason printed, only where a capability is missing, decided before anything
starts (not root, no network namespaces, no iproute2, no pysoem). A slave emulator that fails
to start, stalls before it is ready or dies while a test runs is that test's failure, naming
the emulator's exit status and the tail of its stderr; a start that waited for the CPU far
longer than it used it is reported as a warning with its figures."""
import os
import struct
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from waiting import EVENT, START, communicate, wait_for

from ebert_control import config
from ebert_control.drives import cia402
from ebert_control.drives.cia402 import State
from ebert_control.drives.ethercat import RXPDO_ENTRIES, TXPDO_ENTRIES, EtherCatMaster
from ebert_control.drives.interface import DriveError
from ebert_control.robot import N_JOINTS
from ebert_emulation.drives.ecat_segment import FAIL_ENV, EmulatedSegment, unavailable_reason

WHY = unavailable_reason()
if WHY:
    print(f"test_ethercat_segment skipped: {WHY}", file=sys.stderr)
pytestmark = pytest.mark.skipif(WHY is not None, reason=f"emulated EtherCAT segment unavailable: {WHY}")

SETTINGS = config.load("bridge")


@pytest.fixture
def segment():
    """A segment for one test. Nothing is caught here: what goes wrong starting it fails the
    test, and an emulator gone by the test's end fails it too (EmulatorFailed, its stderr)."""
    with EmulatedSegment() as seg:
        if seg.slow_start:
            warnings.warn(seg.slow_start, stacklevel=1)
        yield seg
        seg.check_alive()


def _master(seg, **overrides):
    settings = config.with_values(seg.bridge_settings(SETTINGS), {f"ethercat.{k}": v for k, v in overrides.items()})
    from ebert_control.robot import JOINT_NAMES

    return EtherCatMaster.from_settings(settings, joint_names=list(JOINT_NAMES))


def _namespaces() -> set:
    return set(subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split())


def test_soem_configures_every_slave_over_coe_and_reaches_op(segment):
    m = _master(segment)
    try:
        m.configure()
        assert [s["al_state"] for s in segment.status()["slaves"]] == ["SAFE-OP"] * N_JOINTS
        def cycle():                                     # the first cycles request OP
            m.exchange(m._feedback.theta.copy(), np.zeros(N_JOINTS, dtype=np.int64))
            time.sleep(0.001)

        wait_for(lambda: m.operational, EVENT, "the master to report OP", step=cycle,
                 observe=lambda: [s["al_state"] for s in segment.status()["slaves"]])
        st = segment.status()
        assert [s["al_state"] for s in st["slaves"]] == ["OP"] * N_JOINTS
        for s in st["slaves"]:
            assert not s["al_error"] and s["al_code"] == 0
            # the vendor default mapping (2 entries each way) was replaced by ours, over SDO in config_func
            assert s["rx_map"] == [f"0x{e:08X}" for e in RXPDO_ENTRIES]
            assert s["tx_map"] == [f"0x{e:08X}" for e in TXPDO_ENTRIES]
            assert (s["abort_connection_option"], s["quick_stop_option"]) == (3, 2)    # vendor defaults 0 and 6
            assert s["watchdog_ms"] == pytest.approx(100.0)                          # ESC 0x0400/0x0420 as written
            assert s["mode"] == int(cia402.OperationMode.CSP) and s["drive"] == "switch on disabled"
        assert m.configured_watchdog_s == [pytest.approx(0.1)] * N_JOINTS
        assert m.master.expected_wkc == 36               # LRW: 2 (outputs) + 1 (inputs) per slave
        assert [s.name for s in m.master.slaves][0].startswith("eBert CiA 402 servo")   # SII strings category
    finally:
        m.close()
    assert segment.status()["slaves"][0]["al_state"] == "INIT"


def test_cycle_enables_the_drives_and_tracks_targets_with_the_working_counter_checked(segment):
    m = _master(segment)
    m.configure()
    try:
        from ebert_control.realtime import fifo

        theta0 = m._feedback.theta.copy()
        goal = theta0 + 0.05
        seen = {"cycles": 0, "fresh": 0, "fb": None}

        def cycle(target):
            cw = np.array([cia402.controlword_towards(s, State.OPERATION_ENABLED) for s in m.states()])
            fb = m.exchange(target, cw)
            seen["cycles"] += 1
            seen["fresh"] += bool(fb.fresh.all())
            seen["fb"] = fb
            time.sleep(0.001)

        def enabled():
            return all(s is State.OPERATION_ENABLED for s in m.states())

        def tracking():
            fb = seen["fb"]
            return fb is not None and fb.fresh.all() and np.allclose(fb.theta, goal, atol=2e-3)

        with fifo(20):                                   # as the robot's bridge runs, where permitted
            wait_for(enabled, EVENT, "every drive in OPERATION_ENABLED", step=lambda: cycle(theta0),
                     observe=lambda: [s.name for s in m.states()])
            wait_for(tracking, EVENT, "fresh feedback at the goal", step=lambda: cycle(goal),
                     observe=lambda: (seen["fresh"], seen["cycles"], None if seen["fb"] is None else seen["fb"].theta))
        assert enabled()
        fb = seen["fb"]
        np.testing.assert_allclose(fb.theta, goal, atol=2e-3)
        # every cycle's working counter is checked: a stale answer is flagged, never taken as feedback;
        # how many cycles come back in time is the benchmark's figure, not this test's
        assert seen["fresh"] > 0
        st = segment.status()
        np.testing.assert_allclose([s["theta"] for s in st["slaves"]], goal, atol=2e-3)
    finally:
        m.close()


@pytest.mark.parametrize("register, after, what", [(0x1000, 40, "a mailbox request"),
                                                   (0x0420, 5, "the SM watchdog time"),
                                                   (0x0120, 12, "the last slave's PRE-OP request"),
                                                   (0x0120, 13, "the first slave's SAFE-OP request")])
def test_configuration_outlasts_a_deaf_spell_of_the_slaves(segment, register, after, what):
    """No frame answered for 60 ms from the `after`-th write of `what` on: longer than SOEM's
    own repeats of one datagram (2-6 ms) and its wait for an empty mailbox (20 ms), so the
    master repeats the unanswered access, or the state request, itself; the sync-manager and
    FMMU writes SOEM sends after a SAFE-OP request without checking them are lost with it, so
    that case starts the configuration once more."""
    m = _master(segment)
    segment.deaf(register, after=after, ms=60)
    try:
        m.configure()
        st = segment.status()
        assert st["ignored_frames"] > 0, st
        assert m.config_repeats > 0
        assert m.config_restarts == (1 if (register, after) == (0x0120, 13) else 0)
        assert [s["al_state"] for s in st["slaves"]] == ["SAFE-OP"] * N_JOINTS
        assert all(s["rx_map"] == [f"0x{e:08X}" for e in RXPDO_ENTRIES] and s["watchdog_ms"] == pytest.approx(100.0)
                   for s in st["slaves"])
    finally:
        m.close()


def test_configuration_starts_again_after_an_access_given_up(segment):
    """Deaf for 0.8 s: one access goes unanswered past the master's patience (0.5 s); the
    configuration starts once more from INIT and completes. (A segment deaf for good: SOEM's
    own PDO-assignment reads of every remaining slave wait 700 ms each before the master can
    give up, about a minute; that case is tested at the pysoem boundary, test_ethercat.py.)"""
    m = _master(segment)
    segment.deaf(0x1000, after=40, ms=800)
    try:
        m.configure()
        assert m.config_restarts == 1 and m.config_repeats > 0
        st = segment.status()
        assert st["ignored_frames"] > 0
        assert [s["al_state"] for s in st["slaves"]] == ["SAFE-OP"] * N_JOINTS
    finally:
        m.close()


def test_a_slave_whose_identity_differs_is_refused_and_nothing_is_enabled():
    ident = dict(config.as_dict(SETTINGS.ethercat.identity), product_code=0x00402999)
    with EmulatedSegment(identity=ident) as seg:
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
        assert m.master.config_init() == N_JOINTS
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
    with EmulatedSegment() as seg:
        assert seg.netns in _namespaces()
    assert seg.netns not in _namespaces()
    with pytest.raises(RuntimeError, match="boom"):
        with EmulatedSegment() as seg:
            assert seg.netns in _namespaces()
            raise RuntimeError("boom")
    assert seg.netns not in _namespaces()


# ---- faults on the real path: the bridge reaches its safe state with the cause named ----------

# The shipped values, but for two timeouts: 10 ms of unanswered frames is a fault on the robot;
# on this virtual machine the SCHED_FIFO emulator was seen to stall 10-31 ms before any fault
# was injected. Here the master waits as long as the slaves' SM watchdog (100 ms: a longer
# stall trips the slaves, which the tests would then see as a fault anyway), and the bridge's
# own timeout for drive feedback and sensor frames (50 ms) is longer still, 150 ms, so that a
# bus fault is named by the master first, as on the robot.
FAULT_SETTINGS = config.with_values(SETTINGS, {"ethercat.working_counter_timeout": SETTINGS.ethercat.sm_watchdog,
                                               "safety.sensor_timeout": 1.5 * SETTINGS.ethercat.sm_watchdog})

CAUSES = {
    "link_down": r"EtherCAT: (no frame returned for \d+ cycles .*; )?link no carrier on ecat0",
    "emulator_killed": r"EtherCAT: (no frame returned .*; )?no slave answers on ecat0 \(link up\)",
    "slave_to_safe_op_with_al_code": r"EtherCAT slave 4, fl_hip .* in SAFE-OP \+ ERROR, AL status code 0x001A "
                                     r"\(synchronization error\)",
    "slave_to_safe_op": r"EtherCAT slave 9, hl_shoulder .* in SAFE-OP$",
    # the slave that dropped out of process data trips its own SM watchdog as long after as the
    # master's timeout here: the master's diagnosis then names it
    "working_counter_mismatch": (r"EtherCAT: working counter 33 != expected 36 for \d+ cycles .*; "
                                 r"(every slave reports OP|EtherCAT slave 7, hr_hip .* in SAFE-OP \+ ERROR, "
                                 r"AL status code 0x001B \(sync manager watchdog\))$"),
}


@pytest.mark.parametrize("fault", sorted(CAUSES))
def test_fault_brings_the_bridge_to_its_safe_state_with_the_cause_named(fault):
    import re

    from ebert_emulation.bench.ecat_faults import FAULTS, run_fault

    assert set(CAUSES) == set(FAULTS)
    r = run_fault(fault, FAULT_SETTINGS)
    assert any(e.startswith("safe hold") for e in r["events"]), r["events"]
    # disabled, or (drives the master no longer hears) the error state naming every one of them
    assert r["bridge_mode"] == "disabled" or all(n in r["bridge_error"] for n in r["joints"]), r["bridge_error"]
    # a slave sent to SAFE-OP: its drive's own reaction (0x6007: leaving operation enabled) may
    # show in its statusword before the master's AL state check; the bridge then names that drive
    dropped = {"slave_to_safe_op": "hl_shoulder", "slave_to_safe_op_with_al_code": "fl_hip"}.get(fault)
    assert re.search(CAUSES[fault], r["cause"]) or (
        dropped and r["cause"].startswith(f"drive left operation enabled: {dropped} ")), r["cause"]
    # order, not speed (how fast is ebert-bench ethercat-faults' figure): after the injection the
    # bridge held first, and was at rest after the hold
    assert 0 <= r["ms_to_safe_hold"] <= r["ms_to_disabled"], r
    holds = [k for k, e in enumerate(r["events"]) if e.startswith("safe hold")]
    rest = [k for k, e in enumerate(r["events"]) if e.startswith(("disabled", "error"))]
    assert holds and rest and holds[0] < rest[-1], r["events"]
    if fault != "emulator_killed":
        # every drive ends disabled, by the bridge's quick stop and disable or by its own reaction
        # to the lost outputs (abort connection option 3, quick stop option 2)
        assert all(d["drive"] == "switch on disabled" for d in r["drives"])
    if fault == "link_down":
        assert all(d["al_code"] == 0x001B and d["watchdog_expiries"] == 1 for d in r["drives"])
    print(f"{fault}: safe hold after {r['ms_to_safe_hold']:.0f} ms, "
          f"{r['bridge_mode']} after {r['ms_to_disabled']:.0f} ms: {r['cause']}; emulator {r['emulator']}",
          file=sys.stderr)


def test_bridge_process_killed_the_slaves_watchdog_drops_outputs_and_the_drives_quick_stop():
    from ebert_emulation.bench.ecat_faults import run_bridge_killed

    r = run_bridge_killed(FAULT_SETTINGS)
    assert all(s["al_state"] == "SAFE-OP" and s["al_error"] and s["al_code"] == 0x001B for s in r["slaves"])
    assert all(s["drive"] == "switch on disabled" for s in r["slaves"])
    assert (len(r["ms_to_watchdog_expiry"]) == len(r["ms_to_quick_stop"]) == len(r["ms_to_disabled"])
            == N_JOINTS), r["events"]
    wd = r["watchdog_ms"]
    # no watchdog expires before its time has passed since the last frame; then, in order, the
    # drives quick-stop and are disabled (how long after is the benchmark's figure)
    assert wd - 1 <= min(r["ms_to_watchdog_expiry"]), r
    assert min(r["ms_to_watchdog_expiry"]) <= min(r["ms_to_quick_stop"]) <= min(r["ms_to_disabled"]), r
    assert max(r["ms_to_watchdog_expiry"]) <= max(r["ms_to_quick_stop"]) <= max(r["ms_to_disabled"]), r
    print(f"bridge SIGKILLed: SM watchdog ({wd:.0f} ms) expired after {min(r['ms_to_watchdog_expiry']):.0f}-"
          f"{max(r['ms_to_watchdog_expiry']):.0f} ms, all 12 drives disabled after {max(r['ms_to_disabled']):.0f} ms",
          file=sys.stderr)


@pytest.mark.ros_graph
def test_ebert_up_composed_runs_mode_3_on_the_emulated_segment_and_cleans_up(tmp_path):
    """The whole composed graph at normal priority on this shared 2-core machine, where other
    engineers' runs load it: the slaves' SM watchdog (100 ms), the master's bus timeout (10 ms)
    and the sensor timeout (50 ms) are widened to 0.5 s, 0.2 s and 0.2 s here (EBERT_CONFIG_DIR),
    so that a scheduling stall of the graph is not taken for a fault."""
    import shutil

    import yaml

    cfg = tmp_path / "config"
    shutil.copytree(Path(config.__file__).resolve().parent.parent / "config", cfg)
    bridge = yaml.safe_load((cfg / "bridge.yaml").read_text())
    bridge["ethercat"]["sm_watchdog"] = 0.5
    bridge["ethercat"]["working_counter_timeout"] = 0.2
    bridge["safety"]["sensor_timeout"] = 0.2
    (cfg / "bridge.yaml").write_text(yaml.safe_dump(bridge, sort_keys=False))
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--transport", "ethercat",
                             "--emulated-segment", "--mode", "3", "--excite", "2", "--duration", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, EBERT_CONFIG_DIR=str(cfg)))
    _, err = communicate(proc, START, "ebert-up on the emulated segment to finish its 3 s run")
    assert proc.returncode == 0, err[-2000:]
    assert "emulated EtherCAT segment: 12 slaves on ecat1" in err
    assert "active: all drives operation enabled" in err and "excite mode 3: ok" in err, err[-2000:]
    assert "hardware_bridge: drives disabled at shutdown" in err
    assert "fault" not in err, err[-2000:]
    assert not any(ns.startswith(f"ebert-ecat-{proc.pid}-") for ns in _namespaces())


def test_ebert_up_emulated_segment_needs_the_ethercat_transport():
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--transport", "can", "--emulated-segment",
                           "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--emulated-segment needs --transport ethercat" in proc.stderr


CHILD = """
from waiting import EVENT, wait_for
from test_ethercat_segment import segment  # noqa: F401 - the fixture under test


def test_with_a_failing_emulator(segment):
    # an emulator that dies after it was ready dies here, while the test runs
    wait_for(lambda: segment.proc.poll() is not None, EVENT, "the emulator to exit")
"""


@pytest.mark.parametrize("when, shows", [("start", "exited with status 1 after"),
                                         ("ready", "exited with status 3 while the segment ran")])
def test_a_crashing_emulator_fails_the_test_naming_its_stderr_and_never_skips(tmp_path, when, shows):
    """The segment fixture in a pytest of its own, the emulator made to fail (FAIL_ENV): at
    start (an exception in its main) or just after it reported ready."""
    (tmp_path / "test_child.py").write_text(CHILD)
    here = Path(__file__).resolve().parent
    env = dict(os.environ, **{FAIL_ENV: when}, PYTHONPATH=os.pathsep.join(
        [str(here), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider",
                             "--rootdir", str(tmp_path), str(tmp_path / "test_child.py")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path, env=env)
    out, _ = communicate(proc, START, f"the child pytest with {FAIL_ENV}={when}")
    assert proc.returncode == 1, out[-3000:]
    assert "skipped" not in out and ("1 error" in out or "1 failed" in out), out[-3000:]
    assert "EmulatorFailed" in out and shows in out, out[-3000:]
    wanted = {"start": f"failing at start ({FAIL_ENV}=start)", "ready": f"exiting after ready ({FAIL_ENV}=ready)"}
    assert wanted[when] in out, out[-3000:]                          # the emulator's own stderr, quoted
    assert not [ns for ns in _namespaces() if ns.startswith("ebert-ecat-") and ns.split("-")[2] == str(proc.pid)]
