"""ebert-bench faults' core: each fault injected into the running hardware_bridge node on the
loopback fake ends with the drives disabled (or, for a drive that ignores disable, the error
state naming it), the cause reported and no motor outside its commanded span."""
import pytest

pytest.importorskip("rclpy")

from ebert_emulation.bench.faults import FAULTS, run_faults

pytestmark = pytest.mark.ros_graph

REQUIRED = {"e_stop", "command_watchdog", "nan_command", "short_command", "drive_fault", "drive_drops_out_of_enabled",
            "drive_ignores_disable", "silent_drive", "bus_error", "board_dropout", "board_link_invalid",
            "board_garbage_bytes", "exception_in_cycle", "exception_in_downstream_node", "e_stop_during_enabling",
            "drive_enables_itself", "drive_drops_during_enabling", "future_stamp", "long_safe_hold_shutdown",
            "stale_joy"}


def test_every_fault_ends_disabled_with_the_cause_and_no_uncommanded_motion():
    assert REQUIRED <= set(FAULTS)
    results = {r["name"]: r for r in run_faults()}
    assert set(results) == set(FAULTS)
    for name, r in results.items():
        assert r["cause_reported"], (name, r["cause"], r["error"])
        assert r["uncommanded_motion_rad"] < 1e-3, (name, r["uncommanded_motion_rad"])
        assert r["detected_ms"] is not None, name
        if name == "drive_ignores_disable":
            assert r["end_mode"] == "error" and r["drives_powered"] == ["hl_hip"] and "hl_hip" in r["error"], r
        else:
            assert r["drives_disabled"], (name, r["end_mode"], r["drives_powered"], r["cause"])
        assert r["passed"], r
    # the reactions' timing: the e-stop and exceptions at once, the watchdog after disable_timeout
    assert results["e_stop"]["detected_ms"] < 50
    assert results["command_watchdog"]["detected_ms"] >= 400 or "dropout" in results["command_watchdog"]["cause"]
    # a drive that enabled itself: named as such; one that fell back while enabling: named as such
    assert "powered while disabled: fl_knee" in results["drive_enables_itself"]["cause"]
    assert "left the enabling path: hr_hip" in results["drive_drops_during_enabling"]["cause"]
    # commands an hour ahead are refused at once, and the watchdog stops the drives
    assert results["future_stamp"]["cause"].startswith("command watchdog")
    # shutdown with a 2.5 s hold: it holds, then disables every drive before it returns
    r = results["long_safe_hold_shutdown"]
    assert r["drives_disabled"] and 2.5 <= r["shutdown_s"], r
    # a Joy 10 s old with the deadman and excite held: ignored by teleop, the bridge stopped on request only
    assert results["stale_joy"]["cause"] == "deactivate", results["stale_joy"]
    assert len(FAULTS) == 20
