"""Every launch file, checked statically (`launch` is not installable here): arguments read are
declared, executables exist in the install layout, parameters are declared by their node,
ebert-up's options are its own, referenced files exist, included files take what they get."""
import ast
import os
import re
import signal

import pytest

from ebert_control.cli import launch_check as LC

FILES = LC.launch_files()


def test_all_launch_files_are_checked():
    assert sorted(p.name for p in FILES) == ["description.launch.py", "fake.launch.py", "foxglove.launch.py",
                                             "record.launch.py",
                                             "robot.launch.py", "teleop.launch.py"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_launch_file(path):
    assert LC.LaunchFile(path).problems() == []


@pytest.mark.parametrize("old,new,needle", [
    ('"--no-enable"', '"--no-enabled"', "ebert-up does not accept --no-enabled"),
    ('a["posture"]}', 'a["postur"]}', "reads launch argument 'postur', which it does not declare"),
    ('node("sea_torque")', 'node("sea_torqe")', "Node 'sea_torqe': no such executable"),
    ('{"mode": mode, "posture": a["posture"]}', '{"mode": mode, "postur": a["posture"]}',
     "Node 'tau_z': parameter 'postur' is not one it declares"),
    ('"description.launch.py"', '"descriptio.launch.py"',
     "ebert_description/launch/descriptio.launch.py: no such file"),
    ('ebert_up = PathJoinSubstitution([FindPackagePrefix("ebert_control"), "lib", "ebert_control", "ebert-up"])',
     'ebert_up = "ebert-up"', "a bare name is not on PATH"),
    ('launch_arguments={"namespace": a["namespace"],', 'launch_arguments={"namespac": a["namespace"],',
     "passes 'namespac' to description.launch.py, which does not declare it"),
])
def test_a_broken_launch_file_is_caught(tmp_path, old, new, needle):
    source = LC.REPO / "ebert_bringup" / "launch" / "robot.launch.py"
    text = source.read_text()
    assert old in text
    broken = tmp_path / "ebert_bringup" / "launch" / "robot.launch.py"
    broken.parent.mkdir(parents=True)
    broken.write_text(text.replace(old, new, 1))
    (tmp_path / "ebert_bringup" / "package.xml").write_text((LC.REPO / "ebert_bringup" / "package.xml").read_text())
    lf = LC.LaunchFile(broken)
    lf.package = "ebert_bringup"
    problems = lf.problems()
    assert any(needle in p for p in problems), problems


def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and LC._name(n) == name]


def test_robot_launch_shuts_down_when_the_bridge_exits():
    """robot.launch.py (and fake.launch.py, which includes it) registers an OnProcessExit on
    the bridge's process, separate or composed, whose handler emits Shutdown; the handlers
    are in the launch description."""
    path = LC.REPO / "ebert_bringup" / "launch" / "robot.launch.py"
    tree = ast.parse(path.read_text())
    helper = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "shutdown_when_exits")
    (register,) = _calls(helper, "RegisterEventHandler")
    (on_exit,) = _calls(register, "OnProcessExit")
    assert {k.arg for k in on_exit.keywords} == {"target_action", "on_exit"}
    assert _calls(helper, "Shutdown") and _calls(helper, "EmitEvent") and _calls(helper, "LogInfo")
    targets = {ast.unparse(c.args[0]) for c in _calls(tree, "shutdown_when_exits")}
    assert targets == {"bridge", "up_process"}
    gen = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "generate_launch_description")
    assigned = {t.id: s.value for s in ast.walk(gen) if isinstance(s, ast.Assign)
                for t in s.targets if isinstance(t, ast.Name)}
    assert ast.unparse(assigned["bridge"]).startswith("node('hardware_bridge'")
    loop = next(c for c in ast.walk(assigned["handlers"]) if isinstance(c, ast.ListComp))
    assert ast.unparse(loop.generators[0].iter) == "composed"          # both ebert-up variants
    (ret,) = [s for s in gen.body if isinstance(s, ast.Return)]
    assert "handlers" in {n.id for n in ast.walk(ret) if isinstance(n, ast.Name)}
    fake = (LC.REPO / "ebert_bringup" / "launch" / "fake.launch.py").read_text()
    assert '"robot.launch.py"' in fake


RUN_LAUNCH = """
import sys
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
path, *args = sys.argv[1:]
ls = LaunchService(argv=args)
ls.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(path), launch_arguments=[a.split(":=", 1) for a in args])]))
sys.exit(ls.run())
"""


@pytest.mark.ros_graph
@pytest.mark.parametrize("composed", ["false", "true"])
def test_under_jazzy_launch_a_bridge_without_drives_ends_the_launch(composed, tmp_path):
    """Under Jazzy's launch (skipped where `launch_ros` is not importable: it is not on PyPI),
    transport:=can with no drive answering: the bridge says why and exits 2, and the launch
    stops every other process and ends instead of running on without it."""
    pytest.importorskip("launch_ros")
    import subprocess
    import sys

    path = LC.REPO / "ebert_bringup" / "launch" / "robot.launch.py"
    # a session of its own: a launch that never ends is killed with every process it started
    proc = subprocess.Popen([sys.executable, "-c", RUN_LAUNCH, str(path), "transport:=can", f"composed:={composed}",
                             "robot_state_publisher:=false", "record:=true"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=tmp_path, start_new_session=True)  # runs/ there
    try:
        out = proc.communicate(timeout=120)[0]
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out = proc.communicate()[0]
        pytest.fail(f"the launch did not end within 120 s after the bridge exited: {out[-3000:]}")
    who = "hardware_bridge" if composed == "false" else "ebert-up (the composed graph)"
    assert "No SDO response received" in out, out[-3000:]                  # the bridge's own message
    assert f"{who} exited (status 2): shutting the launch down" in out, out[-3000:]
    started = set(re.findall(r"\[INFO\] \[([\w-]+-\d+)\]: process started with pid", out))
    assert len(started) == (7 if composed == "false" else 2), started      # 6 nodes + recorder; ebert-up + recorder
    ended = set(re.findall(r"\[(?:INFO|ERROR)\] \[([\w-]+-\d+)\]: process (?:has finished cleanly|has died)", out))
    assert ended == started, (started, ended)


@pytest.mark.ros_graph
def test_under_jazzy_launch_the_foxglove_launch_file_serves_the_stack(tmp_path):
    """foxglove.launch.py under Jazzy's launch (skipped without launch_ros): the foxglove node
    comes up on the port given, bound to 127.0.0.1, and advertises the stack's topics."""
    pytest.importorskip("launch_ros")
    pytest.importorskip("websockets")
    import asyncio
    import json
    import subprocess
    import sys

    from ebert_control.recording.bag import STACK_TOPICS

    async def advertised(url):
        from websockets.asyncio.client import connect

        async with connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
            while True:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
                if msg["op"] == "advertise":
                    return {c["topic"]: c["schemaName"] for c in msg["channels"]}

    path = LC.REPO / "ebert_bringup" / "launch" / "foxglove.launch.py"
    proc = subprocess.Popen([sys.executable, "-c", RUN_LAUNCH, str(path), "port:=0"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=tmp_path, start_new_session=True)
    out = []
    try:
        for line in iter(proc.stdout.readline, ""):
            out.append(line)
            if m := re.search(r"Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)", line):
                channels = asyncio.run(advertised(f"ws://127.0.0.1:{m.group(1)}"))
                break
        else:
            pytest.fail("".join(out)[-3000:])
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert channels == {"/" + t.lstrip("/"): m for t, m in STACK_TOPICS.items()}
