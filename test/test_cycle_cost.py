"""ebert-bench cycle-cost's pieces that decide what is measured (no timing asserted): the
virtual clock, the callgrind requests outside valgrind, the checks that the measured
cycles were the whole chain's work."""
import shutil
import sys
import time

import pytest

from ebert_emulation.bench import cycle_cost


def test_virtual_clock_is_real_until_frozen_then_moves_only_by_reads_and_advance():
    clock = cycle_cost.VirtualClock(per_read=1e-6)
    real = clock.real["monotonic"]
    a = clock.monotonic()
    assert abs(a - real()) < 0.5                      # real time before freeze()
    clock.freeze()
    t0 = clock.monotonic()
    t1 = clock.monotonic()
    assert abs((t1 - t0) - 1e-6) < 1e-9               # one read: 1 us (to the float's precision at t0)
    clock.advance(0.001)
    assert abs((clock.monotonic() - t1) - 0.001 - 1e-6) < 1e-9
    w0 = clock.wall()
    assert abs(w0 - clock.real["time"]()) < 0.5       # wall time starts at the real one
    assert time.monotonic is clock.real["monotonic"]  # install() was not called: nothing replaced


def test_callgrind_requests_outside_valgrind_answer_the_default():
    cg = cycle_cost.Callgrind()
    assert not cg.running()
    assert cg.request(cg.DUMP, 7) == 7
    ran = []
    cg.measured(lambda: ran.append(1))
    assert ran == [1]


def test_reference_workload_is_fixed():
    assert cycle_cost.reference_workload() == cycle_cost.reference_workload()
    assert cycle_cost.REFERENCE_ROUNDS == 100         # the unit of every recorded ratio


def test_problems_name_what_was_not_the_whole_chain():
    good = {"bridge_mode": "active", "fresh_ratio": 1.0, "stale_outputs": {"tau_z": 0}}
    assert cycle_cost.problems({"checks": good}) == []
    bad = {"bridge_mode": "safe hold", "fresh_ratio": 0.5, "stale_outputs": {"tau_z": 3}}
    text = " ".join(cycle_cost.problems({"checks": good, "checks_callgrind": bad}))
    assert "safe hold" in text and "50.00%" in text and "tau_z" in text


# ---- a short run under callgrind, per transport: the record's shape and the split's sum ----------

VALGRIND = shutil.which("valgrind")
if VALGRIND is None:
    print("test_cycle_cost: the callgrind runs are skipped: valgrind is not installed", file=sys.stderr)
SHORT = {"cycles": 50, "warmup": 50}


def _why_not(transport: str) -> str | None:
    if VALGRIND is None:
        return "valgrind is not installed"
    return cycle_cost.unavailable(transport)


@pytest.mark.ros_graph                                # the child process starts rclpy
@pytest.mark.parametrize("transport", cycle_cost.VALIDATED)
def test_a_short_callgrind_run_splits_the_cycle_into_parts_within_the_ceiling(transport):
    why = _why_not(transport)
    if why:
        pytest.skip(f"cycle-cost {transport}: {why}")
    record = cycle_cost.measure(transport, timed=False, **SHORT)
    assert cycle_cost.problems(record) == []
    per = record["instructions_per_cycle"]
    assert set(per) == {"total", "robot_side", "by_part"}
    assert set(per["by_part"]) == set(cycle_cost.PARTS)
    ins = record["instructions"]
    print(f"\ncycle-cost {transport}, {SHORT['cycles']} cycles: total {per['total']}, robot side "
          f"{per['robot_side']} (budget {record['robot_side_budget']}), parts "
          f"{ins['parts_vs_total']:+.2%} off the total: {per['by_part']}")
    emulated = per["by_part"]["emulated"]
    if transport == "loopback":
        assert emulated > 0 and per["robot_side"] == pytest.approx(per["total"] - emulated, abs=1)
    else:                                             # the emulator's process is not under callgrind
        assert emulated is None and per["robot_side"] == per["total"] and "emulated" in ins["not_measured"]
    assert all(v > 0 for k, v in per["by_part"].items() if k != "emulated")
    assert abs(ins["parts_vs_total"]) < 0.05
    assert 0 < record["reference_ratio"] < 10
    assert record["robot_side_budget"] == cycle_cost.ROBOT_SIDE_BUDGET.get(transport)
    # the guard: callgrind's count does not depend on the load, so a change that makes the
    # robot's side of the cycle dearer than its ceiling (plus the margin) fails here
    ceiling = cycle_cost.ROBOT_SIDE_CEILING[transport]
    assert per["robot_side"] <= ceiling * (1 + cycle_cost.CEILING_MARGIN), (
        f"cycle-cost {transport}: robot side {per['robot_side']} instructions per cycle, over its ceiling "
        f"{ceiling} + {cycle_cost.CEILING_MARGIN:.0%}; by part: {per['by_part']}")


def _hammer_shared_clock(path: str, seconds: float) -> None:
    clock = cycle_cost.SharedClock(path)
    end, t = time.monotonic() + seconds, 0.0
    while time.monotonic() < end:
        t += 1e-3
        clock.write(1234.5, t)


def test_the_shared_clock_is_never_read_half_written(tmp_path):
    """A reader in another process, while the bridge's process writes as fast as it can,
    sees only whole writes: the freeze time unchanged, never (0, 0) ("not frozen"), and the
    virtual time never going back."""
    import multiprocessing

    path = str(tmp_path / "clock")
    shared = cycle_cost.SharedClock(path, create=True)
    shared.write(1234.5, 0.0)
    writer = multiprocessing.get_context("spawn").Process(target=_hammer_shared_clock, args=(path, 1.5))
    writer.start()
    reads, torn, back, last = 0, 0, 0, 0.0
    while writer.is_alive() or reads == 0:
        mono0, t = shared.read()
        reads += 1
        torn += mono0 != 1234.5
        back += t < last
        last = t
    writer.join()
    assert writer.exitcode == 0
    assert reads > 10_000 and last > 0.0
    assert (torn, back) == (0, 0), f"{torn} reads without the freeze time, {back} going back, of {reads}"
