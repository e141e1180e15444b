"""The live view (`ebert-up --foxglove`, nodes/foxglove_bridge.py) seen by an independent
client: a plain websocket client (the `websockets` package, not the Foxglove SDK) speaking the
documented foxglove.websocket.v1 subprotocol, decoding what arrives with rosbags' CDR reader
and the schemas the server advertised. /joint_states and /tf decode into the robot's joints
and frames at their rate, a 1 kHz stream arrives at the node's stream rate, a late subscriber
gets the latched robot description, and the server listens on 127.0.0.1 only."""
import asyncio
import json
import re
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from waiting import START, communicate, wait_for

from ebert_control.robot import JOINT_NAMES

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")

# foxglove-sdk 0.30 accepts the protocol under its current name only (foxglove.sdk.v1, the
# renamed foxglove.websocket.v1: the same operations and binary opcodes)
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01
MESSAGE_HEADER = struct.Struct("<BIQ")          # opcode, subscription id, receive time (ns)


async def _watch(url, topics, seconds):
    """Connect, subscribe to `topics`, collect (receive ns, payload) per topic for `seconds`.
    Returns (channels advertised by topic, messages by topic)."""
    from websockets.asyncio.client import connect

    channels, got = {}, {t: [] for t in topics}
    async with connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        subs, next_id = {}, 1
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                    new = [{"id": next_id + k, "channelId": channels[t]["id"]}
                           for k, t in enumerate(t for t in topics if t in channels and t not in subs.values())]
                    for s in new:
                        subs[s["id"]] = next(t for t, c in channels.items() if c["id"] == s["channelId"])
                    next_id += len(new)
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            op, sub, t_ns = MESSAGE_HEADER.unpack_from(frame)
            if op == OP_MESSAGE_DATA and sub in subs:
                got[subs[sub]].append((t_ns, bytes(frame[MESSAGE_HEADER.size:])))
    return channels, got


def _decoder(channels):
    """rosbags' typestore from the message definitions the server advertised (ros2msg, with
    the dependent types after '=' lines, as rosbag2's MCAP stores them)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    for ch in channels.values():
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        text = ch["schema"]
        parts = re.split(r"^=+\n", text, flags=re.M)
        types = get_types_from_msg(parts[0], ch["schemaName"])
        for part in parts[1:]:
            head, _, body = part.partition("\n")
            name = head.removeprefix("MSG: ").strip()
            types.update(get_types_from_msg(body, name if "/msg/" in name else name.replace("/", "/msg/")))
        store.register(types)
    return store


@pytest.fixture(scope="module")
def live():
    """ebert-up composed on the loopback fake (rigid plant) with --foxglove on any free port."""
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--composed", "--foxglove", "0",
                             "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    found = {}

    def ready():
        for ln in lines:
            if m := re.search(r"Foxglove live view on ws://([\d.]+):(\d+)", ln):
                found["host"], found["port"] = m.group(1), int(m.group(2))
        return ("port" in found and any("drives enabled" in ln for ln in lines)) or proc.poll() is not None

    wait_for(ready, 3 * START, "ebert-up's Foxglove server and the drives enabled", observe=lambda: lines[-5:])
    assert proc.poll() is None, "".join(lines)[-3000:]
    yield found, proc, lines
    proc.send_signal(2)
    communicate(proc, START, "ebert-up to end after SIGINT")
    reader.join(timeout=10)


@pytest.mark.ros_graph
def test_joint_states_and_tf_decode_from_the_live_view(live):
    found, proc, _ = live
    url = f"ws://127.0.0.1:{found['port']}"
    channels, got = asyncio.run(_watch(url, ["/joint_states", "/tf", "/motor_states"], 3.0))
    assert {"/joint_states", "/tf", "/tf_static", "/robot_description", "/motor_states", "/imu/data",
            "/controller_state", "/diagnostics"} <= set(channels)
    assert channels["/joint_states"]["schemaName"] == "sensor_msgs/msg/JointState"
    store = _decoder(channels)
    joints = [store.deserialize_cdr(raw, "sensor_msgs/msg/JointState") for _, raw in got["/joint_states"]]
    # sent at the stream rate (30 Hz), not 100 Hz: the upper bound holds on any host, a loaded one
    # sends fewer (how many is a benchmark's figure)
    assert 3 <= len(joints) <= 100, len(joints)
    last = joints[-1]
    assert list(last.name) == list(JOINT_NAMES) and np.all(np.isfinite(last.position))
    stamps = np.array([j.header.stamp.sec + 1e-9 * j.header.stamp.nanosec for j in joints])
    assert np.all(np.diff(stamps) > 0)                            # each a new sample
    tfs = [store.deserialize_cdr(raw, "tf2_msgs/msg/TFMessage") for _, raw in got["/tf"]]
    frames = {(t.header.frame_id, t.child_frame_id) for m in tfs for t in m.transforms}
    assert ("odom", "base_link") in frames and ("fr_shoulder_link", "fr_thigh") in frames, frames
    quat = [(t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w)
            for t in tfs[-1].transforms]
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-9)
    # a 1 kHz stream arrives at the stream rate (30 Hz by default), the newest sample each time
    motor = [store.deserialize_cdr(raw, "sensor_msgs/msg/JointState") for _, raw in got["/motor_states"]]
    assert 1 <= len(motor) <= 35 * 3.0, len(motor)
    assert len(motor[-1].position) == 12
    assert proc.poll() is None


@pytest.mark.ros_graph
def test_a_late_subscriber_gets_the_robot_description_and_the_server_is_local_only(live):
    found, _, _ = live
    channels, got = asyncio.run(_watch(f"ws://127.0.0.1:{found['port']}", ["/robot_description", "/tf_static"], 2.0))
    store = _decoder(channels)
    assert got["/robot_description"], "no robot_description for a client subscribing after it was published"
    urdf = store.deserialize_cdr(got["/robot_description"][-1][1], "std_msgs/msg/String").data
    assert urdf.startswith("<?xml") and "<robot name=" in urdf
    static = store.deserialize_cdr(got["/tf_static"][-1][1], "tf2_msgs/msg/TFMessage")
    assert "imu_link" in {t.child_frame_id for t in static.transforms}
    # bound to the loopback address only (/proc/net/tcp: local address 0100007F, state 0A LISTEN)
    port = f"{found['port']:04X}"
    rows = [ln.split() for ln in Path("/proc/net/tcp").read_text().splitlines()[1:]]
    listening = [r[1] for r in rows if r[3] == "0A" and r[1].endswith(":" + port)]
    assert listening == [f"0100007F:{port}"], listening
    assert found["host"] == "127.0.0.1"


NPM_PACKAGES = ["@foxglove/ws-protocol@0.8.0", "@foxglove/rosmsg@5.0.5", "@foxglove/rosmsg2-serialization@3.1.0",
                "ws@8.23.0"]


@pytest.fixture(scope="module")
def node_modules(tmp_path_factory):
    """Foxglove's own TypeScript client and decoders, installed with npm into a temporary
    directory (skipped without node and npm, or when the registry cannot be reached)."""
    import shutil

    if not (shutil.which("node") and shutil.which("npm")):
        pytest.skip("node and npm are not installed")
    d = tmp_path_factory.mktemp("js")
    p = subprocess.run(["npm", "install", "--no-save", "--prefer-offline", "--no-audit", "--no-fund", *NPM_PACKAGES],
                       cwd=d, capture_output=True, text=True, timeout=300)
    if p.returncode != 0:
        pytest.skip(f"npm install failed: {p.stderr[-500:]}")
    return d / "node_modules"


@pytest.mark.ros_graph
def test_foxglove_s_own_client_decodes_joint_states_and_tf(live, node_modules):
    """@foxglove/ws-protocol's FoxgloveClient, with @foxglove/rosmsg and rosmsg2-serialization
    decoding the advertised schemas, as the Foxglove app does (test/js/foxglove_client.js)."""
    import os

    found, _, _ = live
    script = Path(__file__).parent / "js" / "foxglove_client.js"
    p = subprocess.run(["node", str(script), f"ws://127.0.0.1:{found['port']}", "3", "/joint_states", "/tf"],
                       capture_output=True, text=True, timeout=60, env={**os.environ, "NODE_PATH": str(node_modules)})
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout)
    assert "error" not in out, out.get("error")
    assert out["subprotocol"] == "foxglove.sdk.v1"
    js, tf = out["topics"]["/joint_states"], out["topics"]["/tf"]
    assert js["count"] >= 3 and tf["count"] >= 3, (js["count"], tf["count"])
    assert js["last"]["name"] == list(JOINT_NAMES) and len(js["last"]["position"]) == 12
    assert all(np.isfinite(js["last"]["position"]))
    children = {t["child_frame_id"] for t in tf["last"]["transforms"]}
    assert {"fr_shoulder_link", "fr_thigh", "fr_shank"} <= children, children


def _value(msg, fields):
    for name in fields:
        m = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", name)
        msg = getattr(msg, m.group(1))
        if m.group(2) is not None:
            msg = msg[int(m.group(2))]
    return msg


@pytest.mark.ros_graph
def test_the_foxglove_layout_reads_its_topics_and_fields_live(live):
    """config/foxglove/ebert.json: every topic it reads is advertised with its type, and every
    plotted message path yields a number from what the live server sends."""
    found, _, _ = live
    layout = json.loads((Path(__file__).resolve().parent.parent / "config" / "foxglove" / "ebert.json").read_text())
    paths, topics = [], set()
    for cfg in layout["configById"].values():
        paths += [p["value"] for p in cfg.get("paths", [])]
        topics |= {layer["topic"] for layer in cfg.get("layers", {}).values() if layer.get("sourceType") == "topic"}
        if "topicToRender" in cfg:
            topics.add(cfg["topicToRender"])
    topics |= {p.split(".")[0] for p in paths}
    channels, got = asyncio.run(_watch(f"ws://127.0.0.1:{found['port']}", sorted(topics), 3.0))
    from ebert_control.recording.bag import STACK_TOPICS

    want = {"/" + t.lstrip("/"): m for t, m in STACK_TOPICS.items()}
    assert {t: channels[t]["schemaName"] for t in topics} == {t: want[t] for t in topics}
    store = _decoder(channels)
    for value in paths:
        topic, *fields = value.split(".")
        assert got[topic], f"{topic}: nothing arrived in 3 s"
        msg = store.deserialize_cdr(got[topic][-1][1], channels[topic]["schemaName"])
        x = _value(msg, fields)
        assert isinstance(x, (int, float, bool, np.integer, np.floating)) and np.isfinite(float(x)), (value, x)


@pytest.mark.ros_graph
def test_as_its_own_process_it_serves_a_stream_once_a_client_subscribes(live):
    """The foxglove node as the launch file runs it (its own process, DDS): a 1 kHz stream is
    subscribed only for a client, then arrives at the stream rate."""
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.nodes.foxglove_bridge", "--ros-args", "-p", "port:=0",
                             "-p", "stream_rate_hz:=20.0"], stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    try:
        wait_for(lambda: any("up: subscribes" in ln for ln in lines) or proc.poll() is not None, START,
                 "the foxglove node's server and its up line", observe=lambda: lines[-3:])
        assert proc.poll() is None, "".join(lines)[-3000:]
        port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", "".join(lines)).group(1))
        up = next(ln for ln in lines if "up: subscribes" in ln)
        assert "/motor_states" not in up                        # no 1 kHz subscription without a client
        _, got = asyncio.run(_watch(f"ws://127.0.0.1:{port}", ["/motor_states", "/joint_states"], 4.0))
        assert 1 <= len(got["/motor_states"]) <= 20 * 4 + 5, len(got["/motor_states"])   # 20 Hz once subscribed
        assert len(got["/joint_states"]) >= 3
    finally:
        proc.send_signal(2)
        communicate(proc, START, "the foxglove node to end after SIGINT")
        reader.join(timeout=10)
    assert proc.returncode == 0, "".join(lines)[-2000:]
