"""The tests' wait helper: returns as soon as the condition holds, fails at the deadline with
what it waited for and what it saw."""
import time

import pytest
from waiting import WaitTimeout, wait_for


def test_returns_the_value_as_soon_as_the_condition_holds():
    calls = []
    value = wait_for(lambda: len(calls) >= 3 and calls, 5.0, "three steps", step=lambda: calls.append(1))
    assert value == [1, 1, 1] and len(calls) == 3


def test_a_condition_already_true_takes_no_step():
    assert wait_for(lambda: 42, 5.0, "nothing", step=lambda: pytest.fail("stepped")) == 42


def test_timeout_names_what_and_what_was_seen():
    seen = {"mode": "enabling"}
    t0 = time.monotonic()
    with pytest.raises(WaitTimeout) as exc:
        wait_for(lambda: seen["mode"] == "active", 0.2, "the bridge active", observe=lambda: seen)
    assert 0.2 <= time.monotonic() - t0 < 5.0
    text = str(exc.value)
    assert "the bridge active" in text and "'mode': 'enabling'" in text and "steps" in text
    assert isinstance(exc.value, AssertionError)


def test_without_observe_the_last_value_is_reported():
    with pytest.raises(WaitTimeout, match=r"saw: \[\]"):
        wait_for(lambda: [], 0.05, "a non-empty list")


def test_a_step_that_outlasts_the_deadline_still_gets_its_check():
    t_end = time.monotonic() + 0.1
    assert wait_for(lambda: time.monotonic() >= t_end, 0.1, "the deadline", step=lambda: time.sleep(0.2))


def test_errors_in_the_predicate_propagate():
    with pytest.raises(ZeroDivisionError):
        wait_for(lambda: 1 / 0, 1.0, "never")
