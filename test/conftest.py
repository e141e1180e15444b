"""Shared test set-up: DDS stays on this machine, every run gets its own domain.

Conventions: a test that starts a ROS graph (rclpy nodes in the test process, or node
processes) is marked `@pytest.mark.ros_graph` (a module: `pytestmark = pytest.mark.ros_graph`);
those run after all the others, in their collected order. A test without the marker runs with
ROS_DOMAIN_ID set to a value that is not a number, so rclpy.init fails in it and in every
process it starts: a test that starts a graph without the marker fails. A test that waits for
something uses waiting.wait_for, never a fixed sleep or number of cycles."""
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PROFILE = REPO / "config" / "fastdds_shm_only.xml"

# `make test` exports these; set them too when pytest is started by hand.
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 200)))


def _config_digest() -> dict[str, str]:
    import hashlib

    return {str(f.relative_to(REPO)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted((REPO / "config").rglob("*")) if f.is_file()}


def pytest_configure(config):
    config.addinivalue_line("markers", "ros_graph: starts a ROS graph (rclpy nodes or node processes); runs last")
    config._ebert_config_digest = _config_digest()


def pytest_sessionfinish(session, exitstatus):
    """The suite leaves the repository's config/ as it found it: a test that writes the shipped
    modes, controller or robot files (a tool run without --no-write or its own --out) fails the run."""
    before = getattr(session.config, "_ebert_config_digest", None)
    if before is None:
        return
    after = _config_digest()
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    if changed:
        print(f"\nconftest: the test run changed the repository's config files: {', '.join(changed)}", file=sys.stderr)
        session.exitstatus = 1


# ROS_DOMAIN_ID while a test without the ros_graph marker runs (setup, call and teardown)
NOT_A_GRAPH_DOMAIN = "none-test-not-marked-ros_graph"
UNMARKED_INIT = "ROS_DOMAIN_ID is not an integral number"     # rcl's refusal of that value


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """The domain of the run for a ros_graph test, NOT_A_GRAPH_DOMAIN for any other. Module
    fixtures are set up with their module's first test, so they are checked the same way."""
    domain = os.environ["ROS_DOMAIN_ID"]
    if item.get_closest_marker("ros_graph") is None:
        os.environ["ROS_DOMAIN_ID"] = NOT_A_GRAPH_DOMAIN
    try:
        yield
    finally:
        os.environ["ROS_DOMAIN_ID"] = domain


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Name the cause when a test without the marker failed on rcl's refusal of the domain."""
    outcome = yield
    report = outcome.get_result()
    if report.failed and item.get_closest_marker("ros_graph") is None and UNMARKED_INIT in report.longreprtext:
        report.sections.append(("conftest", "this test starts a ROS graph (rclpy.init here or in a process it "
                                            "starts) but is not marked pytest.mark.ros_graph"))


def pytest_collection_modifyitems(session, config, items):
    """The tests that start ROS graphs run last: the quick, self-contained ones report first."""
    graph = [item for item in items if item.get_closest_marker("ros_graph") is not None]
    if graph:
        marked = {id(item) for item in graph}
        items[:] = [item for item in items if id(item) not in marked] + graph


@pytest.fixture(scope="session")
def robot():
    from ebert_control.robot import default

    return default()


@pytest.fixture(scope="session")
def standing(robot):
    from ebert_control.modes.linear import analyse

    return analyse(robot, "standing")


@pytest.fixture(scope="session")
def stepping(robot):
    from ebert_control.modes.linear import analyse

    return analyse(robot, "stepping")


# Spins until killed, or until its parent is gone (a killed test run leaves no spinner behind).
SPINNER = ("import os, sys\nparent = os.getppid()\nsys.stdout.write('x')\nsys.stdout.flush()\n"
           "while os.getppid() == parent:\n    for _ in range(100000):\n        pass\n")


@pytest.fixture
def busy_core():
    """One core kept busy by a spinning process for the test's duration (a busy host)."""
    proc = subprocess.Popen([sys.executable, "-c", SPINNER], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.read(1) == b"x", "the spinner did not start"
        yield proc
    finally:
        proc.kill()
        proc.wait()


def _children(pid: int) -> list[int]:
    """The live descendants of `pid` (from /proc), children before their own children."""
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z":
            kids.setdefault(int(fields[1]), []).append(int(entry))
    out, todo = [], list(kids.get(pid, []))
    while todo:
        p = todo.pop(0)
        out.append(p)
        todo.extend(kids.get(p, []))
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return "?"


@pytest.fixture(autouse=True, scope="module")
def no_process_outlives_its_module(request):
    """A test module leaves no process behind: one a failed test left running (a timed-out
    `communicate`, an exception before its `finally`) would block on a full pipe or keep
    loading the machine for every later test. Leftovers are killed, and the module fails
    (an error at the teardown of its last test) naming each of them."""
    before = set(_children(os.getpid()))
    yield
    leftovers = [p for p in _children(os.getpid()) if p not in before
                 and "from multiprocessing." not in _cmdline(p)]     # the interpreter's own helpers
    if not leftovers:
        return
    names = {p: _cmdline(p)[:160] for p in leftovers}
    for p in leftovers:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    for p in leftovers:                                              # reap our own children
        try:
            os.waitpid(p, os.WNOHANG)
        except ChildProcessError:
            pass
    pytest.fail(f"{request.module.__name__} left {len(names)} process(es) running (killed): "
                + "; ".join(f"{p}: {name}" for p, name in names.items()), pytrace=False)
