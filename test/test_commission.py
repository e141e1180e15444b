"""ebert-commission end to end against the loopback fake: the bridge core, twelve emulated
CANopen drives and the simulated plant (MuJoCo, feet pinned) or the rigid one, on a step
clock. An offset injected into one link sensor's reading (between the sensor board and the
bridge) is what the zero step must find; a reversed sensor or drive what the direction check
must refuse; a moving step without the user's go must not enable anything."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ebert_control import config
from ebert_control import robot as R
from ebert_control.bridge.core import BridgeState
from ebert_control.cli.commission import confirm_factory, run_steps
from ebert_control.identification import commission as C
from ebert_control.identification.rigs import BridgeRig, StepClock
from ebert_control.robot import N_JOINTS
from ebert_emulation.loopback import make_loopback
from ebert_emulation.plants import RigidPlant, SimPlant

JOINT = 4                 # fl_hip
OFFSET = 0.08             # rad


class OffsetBoard:
    """The sensor board's link readings with `offset` added on `joint` (a hall sensor mounted
    off by that angle); sign -1 reverses the sensor instead (a mirrored magnet)."""

    def __init__(self, board, joint, offset=0.0, sign=1.0):
        self.board, self.joint, self.offset, self.sign = board, joint, offset, sign

    def poll(self):
        out = []
        for s in self.board.poll():
            q = np.array(s.q, float)
            q[self.joint] = self.sign * q[self.joint] + self.offset
            out.append(dataclasses.replace(s, q=q))
        return out

    def __getattr__(self, name):
        return getattr(self.board, name)


def _rig(robot, plant, **board):
    clock = StepClock()
    lb = make_loopback(robot, config.load("bridge"), plant, clock=clock, sleep=clock.advance)
    if board:
        lb.bridge.board = OffsetBoard(lb.bridge.board, **board)
    return lb, BridgeRig(lb.bridge, clock)


@pytest.fixture(scope="module")
def robot():
    return R.load(calibration=None)


class Recorder:
    """A confirm() that records which steps asked for the go."""

    def __init__(self):
        self.asked = []

    def __call__(self, step):
        self.asked.append(step)


def test_sequence_on_the_simulated_plant_finds_the_injected_zero_offset(robot, tmp_path):
    lb, rig = _rig(robot, SimPlant(robot), joint=JOINT, offset=OFFSET)
    try:
        state = C.State(tmp_path / "state.json", robot.name)
        go = Recorder()
        cal = tmp_path / "ebert.yaml"
        assert run_steps(rig, robot, state, list(C.STEPS), "standing", go, cal, log=lambda s: None) == 0
        assert go.asked == ["directions"]                       # the go asked for the moving step only
        assert lb.bridge.state is BridgeState.DISABLED                    # and the drives left disabled
    finally:
        lb.close()
    link = np.array(state.result("zero")["link_offset"])
    # the model's equilibrium ignores the plant's leg masses: up to 25 mrad on every joint;
    # the injected offset stands out by its size
    assert abs(link[JOINT] - OFFSET) < 0.03, link
    others = np.delete(link, JOINT)
    assert np.abs(others).max() < 0.03 and abs(link[JOINT]) > 2 * np.abs(others).max(), link
    assert "motor_offset" not in state.result("zero")        # not observable standing
    d = state.result("directions")["joints"]
    assert set(d) == set(R.JOINT_NAMES)
    for name, v in d.items():
        assert 0.5 < v["motor"] / v["commanded"] < 1.5 and v["link"] > 0, (name, v)
        assert v["torque"] * v["torque_expected"] > 0, (name, v)
    imu = state.result("imu")
    assert max(abs(a) for a in imu["mount_rpy"][:2]) < 0.01 and max(map(abs, imu["gyro_bias"])) < 1e-3
    data = config.load("calibration", cal)
    np.testing.assert_allclose(data.joints.link_offset, link)
    assert list(data.imu_bias.gyro) == list(imu["gyro_bias"])
    assert set(data.drives) == set(R.JOINT_NAMES)
    assert R.load(calibration=cal).link_offset[JOINT] == pytest.approx(link[JOINT])


def test_jig_pose_on_the_rigid_plant_measures_offsets_exactly(robot, tmp_path):
    lb, rig = _rig(robot, RigidPlant(), joint=JOINT, offset=-0.03)
    try:
        state = C.State(tmp_path / "state.json", robot.name)
        assert run_steps(rig, robot, state, ["zero", "imu"], "jig", Recorder(), None, log=lambda s: None) == 0
    finally:
        lb.close()
    z = state.result("zero")
    expect = np.zeros(N_JOINTS)
    expect[JOINT] = -0.03
    np.testing.assert_allclose(z["link_offset"], expect, atol=1e-3)       # one hall-sensor count is 0.38 mrad
    np.testing.assert_allclose(z["motor_offset"], np.zeros(N_JOINTS), atol=1e-3)
    assert state.result("imu")["mount_rpy"][:2] == [0.0, 0.0]


def test_refusals_name_the_joint_and_the_reason(robot, tmp_path):
    lb, rig = _rig(robot, RigidPlant(), joint=7, sign=-1.0, offset=2 * robot.theta0("standing")[7])
    try:
        state = C.State(tmp_path / "state.json", robot.name)
        rc = run_steps(rig, robot, state, ["directions"], "jig", Recorder(), None, log=lambda s: None)
        assert rc == 1
        why = state.data["steps"]["directions"]["reason"]
        assert "hr_hip: the link sensor moved" in why and "reversed" in why, why
        assert lb.bridge.state is BridgeState.DISABLED                   # disabled after the refusal too
        assert state.data["steps"]["directions"]["measured"]["hr_hip"]["link"] < 0
        assert not state.done("directions")
        # a zero far outside the plausible bound: refused, nothing stored as a result
        lb.bridge.board.sign, lb.bridge.board.offset = 1.0, 0.5
        assert run_steps(rig, robot, state, ["zero"], "jig", Recorder(), None, log=lambda s: None) == 1
        assert "hr_hip link +0.500 rad" in state.data["steps"]["zero"]["reason"]
        assert "result" not in state.data["steps"]["zero"]
    finally:
        lb.close()


def test_a_moving_step_without_a_go_enables_nothing(robot, tmp_path):
    lb, rig = _rig(robot, RigidPlant())
    enabled = []
    rig.enable = lambda: enabled.append(True)
    try:
        state = C.State(tmp_path / "state.json", robot.name)

        class NotATerminal:
            def isatty(self):
                return False

        confirm = confirm_factory(set(), stdin=NotATerminal())
        assert run_steps(rig, robot, state, ["directions"], "jig", confirm, None, log=lambda s: None) == 1
        assert "needs the user's go" in state.data["steps"]["directions"]["reason"]
        assert enabled == [] and lb.bridge.state is BridgeState.DISABLED

        class Typed:
            def __init__(self, text):
                self.text = text

            def isatty(self):
                return True

            def readline(self):
                return self.text

        prompt = []
        out = type("Out", (), {"write": lambda self, s: prompt.append(s), "flush": lambda self: None})()
        confirm = confirm_factory(set(), stdin=Typed("yes\n"), stdout=out)
        assert run_steps(rig, robot, state, ["directions"], "jig", confirm, None, log=lambda s: None) == 1
        assert "no go given" in state.data["steps"]["directions"]["reason"] and enabled == []
        assert "MOVES the robot" in prompt[0]
    finally:
        lb.close()


def test_state_file_resumes_and_the_cli_refuses_without_a_go(tmp_path):
    state, cal = tmp_path / "state.json", tmp_path / "ebert.yaml"
    cmd = [sys.executable, "-m", "ebert_control.cli.commission", "--fake", "rigid", "--pose", "jig",
           "--state", str(state), "--out", str(cal)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert r.returncode == 1, r.stderr
    data = json.loads(state.read_text())
    assert [data["steps"][s]["status"] for s in ("drives", "zero", "imu", "directions")] == \
        ["ok", "ok", "ok", "refused"]
    assert "--yes-step directions" in data["steps"]["directions"]["reason"]
    written = yaml.safe_load(cal.read_text())
    assert "joints" in written and "imu_bias" in written
    # resumed: only the step not done runs, with the go given up front
    r = subprocess.run(cmd + ["--yes-step", "directions"], capture_output=True, text=True, timeout=300,
                       stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "step directions done" in r.stdout and "step zero" not in r.stdout
    r = subprocess.run(cmd + ["--status"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.count(" ok ") == 4
    r = subprocess.run(cmd + ["--yes-step", "zero"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not a moving step" in r.stderr


def test_a_re_run_on_a_calibrated_robot_measures_the_whole_offset(robot, tmp_path):
    """The bridge applies the calibration it loaded (raw - offset); the zero step adds it back,
    so commissioning a calibrated robot measures the sensor's whole offset, not the remainder."""
    link = np.zeros(N_JOINTS)
    link[JOINT] = -0.03
    calibrated = dataclasses.replace(robot, link_offset=link)
    clock = StepClock()
    lb = make_loopback(calibrated, config.load("bridge"), RigidPlant(), clock=clock, sleep=clock.advance)
    lb.bridge.board.inner = OffsetBoard(lb.bridge.board.inner, JOINT, offset=-0.03)   # the raw sensor is off
    rig = BridgeRig(lb.bridge, clock)
    try:
        state = C.State(tmp_path / "state.json", robot.name)
        assert run_steps(rig, calibrated, state, ["zero"], "jig", Recorder(), None, log=lambda s: None) == 0
        assert abs(lb.bridge.cycle().q[JOINT] - robot.theta0("standing")[JOINT]) < 2e-3   # reported calibrated
    finally:
        lb.close()
    np.testing.assert_allclose(state.result("zero")["link_offset"], link, atol=1e-3)
