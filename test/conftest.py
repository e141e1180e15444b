"""Shared test set-up: DDS stays on this machine, every run gets its own domain."""
import os
import random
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
