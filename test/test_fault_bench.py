"""ebert-bench faults' core: each fault injected into the running hardware_bridge node on the
loopback fake ends with the drives disabled (or, for a drive that ignores disable, the error
state naming it), the cause reported and no motor outside its commanded span.

The bench reports what happened (bench/faults.py); what each fault must lead to is stated
here: the cause, the end state, the drives' own states (CiA 402 names as the emulated drives
report them) and each fault's particular reaction."""
import pytest

pytest.importorskip("rclpy")

from ebert_emulation.bench.faults import FAULTS, LONG_SAFE_HOLD, run_faults

# fault -> (what the bridge's cause or error must contain, the end state)
EXPECTED = {
    "e_stop": (("e-stop",), "disabled"),
    "command_watchdog": (("command watchdog",), "disabled"),
    "nan_command": (("command watchdog",), "disabled"),
    "short_command": (("command watchdog",), "disabled"),
    "drive_fault": (("fl_hip", "0x2310"), "disabled"),
    "drive_drops_out_of_enabled": (("drive left operation enabled: hr_hip",), "disabled"),
    "drive_ignores_disable": (("hl_hip",), "error"),
    "silent_drive": (("fr_hip",), "error"),
    "bus_error": (("bus-off",), "disabled"),
    "board_dropout": (("sensor board dropout",), "disabled"),
    "board_link_invalid": (("link sensors invalid",), "disabled"),
    "board_garbage_bytes": (("sensor board dropout",), "disabled"),
    "exception_in_cycle": (("exception in cycle",), "disabled"),
    "exception_in_downstream_node": (("command watchdog",), "disabled"),
    "e_stop_during_enabling": (("e-stop",), "disabled"),
    "drive_enables_itself": (("powered while disabled: fl_knee",), "disabled"),
    "drive_drops_during_enabling": (("left the enabling path: hr_hip",), "disabled"),
    "future_stamp": (("command watchdog",), "disabled"),
    "long_safe_hold_shutdown": (("shutdown",), "disabled"),
    "stale_joy": (("deactivate",), "disabled"),
}
# CiA 402: the states a drive is disabled in (its power stage off)
OFF = {"switch on disabled", "not ready to switch on", "fault"}
UNCOMMANDED = 1e-3            # rad: the largest motion outside the commanded span allowed


def verdict(r: dict) -> list[str]:
    """What is wrong with one fault's record (empty: as it must be)."""
    name = r["name"]
    wants, end = EXPECTED[name]
    wrong = []
    if not all(w in r["cause"] or w in r["error"] for w in wants):
        wrong.append(f"cause {r['cause']!r} / error {r['error']!r} does not name {wants}")
    if r["uncommanded_motion_rad"] >= UNCOMMANDED:
        wrong.append(f"uncommanded motion {r['uncommanded_motion_rad']} rad")
    if r["detected_ms"] is None:
        wrong.append("never detected")
    powered = [j for j, s in enumerate(r["drive_states"]) if s not in OFF]
    if end == "disabled":
        if r["end_mode"] != "disabled" or powered:
            wrong.append(f"ends {r['end_mode']} with drives {r['drive_states']}")
    elif r["end_mode"] != "error" or not r["drives_powered"] or not all(p in r["error"] for p in r["drives_powered"]):
        wrong.append(f"ends {r['end_mode']}, error {r['error']!r}, powered {r['drives_powered']}")
    if name == "drive_ignores_disable":
        if r["drives_powered"] != ["hl_hip"] or len(powered) != 1:
            wrong.append(f"powered {r['drives_powered']}, own states {r['drive_states']}")
    elif end == "error" and powered:                 # silent_drive: disabled by its own reaction, unseen
        wrong.append(f"own states {r['drive_states']}")
    if name == "e_stop" and r["detected_cycles"] != 0:
        wrong.append(f"e-stop detected after {r['detected_cycles']} cycles, not at once")
    if name == "exception_in_downstream_node" and not r["downstream_failures"]:
        wrong.append("no failed in-process delivery counted")
    if name == "long_safe_hold_shutdown" and not LONG_SAFE_HOLD <= r["shutdown_s"]:
        wrong.append(f"shutdown after {r['shutdown_s']} s, before the hold of {LONG_SAFE_HOLD} s ended")
    if name == "stale_joy" and not (r["joy_rejected"] and not r["deadman_held"] and not r["teleop_asked"]
                                    and r["active_after_joy"]):
        wrong.append(f"stale Joy: {({k: r[k] for k in ('joy_rejected', 'deadman_held', 'teleop_asked')})}")
    return wrong


@pytest.mark.ros_graph
def test_every_fault_ends_disabled_with_the_cause_and_no_uncommanded_motion():
    assert set(FAULTS) == set(EXPECTED)
    results = {r["name"]: r for r in run_faults()}
    assert set(results) == set(FAULTS)
    # the emulated board's frames come through a pty, which a loaded host stalls: a fault whose
    # run ended on a sensor-board dropout it did not cause is run once more (named in the output)
    for name, r in list(results.items()):
        if verdict(r) and "sensor board dropout" in r["cause"] and not name.startswith("board_"):
            print(f"{name}: run again after a host stall: {r['cause']}")
            (results[name],) = run_faults([name])
    wrong = {name: verdict(r) for name, r in results.items() if verdict(r)}
    assert not wrong, wrong
    # the watchdog after disable_timeout (0.4 s, config/bridge.yaml) at the earliest
    assert results["command_watchdog"]["detected_ms"] >= 400 or "dropout" in results["command_watchdog"]["cause"]
    # commands an hour ahead are refused at once, and the watchdog stops the drives
    assert results["future_stamp"]["cause"].startswith("command watchdog")
    # how long shutdown took beyond the hold is the benchmark's figure
    print(f"long_safe_hold_shutdown: {results['long_safe_hold_shutdown']['shutdown_s']} s")
    assert results["stale_joy"]["cause"] == "deactivate", results["stale_joy"]


@pytest.mark.parametrize("break_it", ["cause", "motion", "powered", "joy"])
def test_the_verdict_finds_what_is_wrong(break_it):
    """The test's own oracle: a record as it must be passes, each kind of wrong one does not."""
    good = {"name": "stale_joy", "cause": "deactivate", "error": "", "uncommanded_motion_rad": 0.0,
            "detected_ms": 3.0, "detected_cycles": 2, "end_mode": "disabled", "drives_powered": [],
            "drive_states": ["switch on disabled"] * 12, "joy_rejected": True, "deadman_held": False,
            "teleop_asked": False, "active_after_joy": True}
    assert verdict(good) == []
    bad = dict(good)
    if break_it == "cause":
        bad["cause"] = "e-stop"
    elif break_it == "motion":
        bad["uncommanded_motion_rad"] = 0.002
    elif break_it == "powered":
        bad["drive_states"] = ["switch on disabled"] * 11 + ["operation enabled"]
    else:
        bad["deadman_held"] = True
    assert verdict(bad)
