"""Recorder: lossless at 1 kHz, readable by rosbags and by the independent mcap readers,
finalised on SIGTERM, refusing an unwritable path; analysis of a synthetic bag."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from waiting import EVENT, START, communicate, wait_for

from ebert_control.recording.bag import BagRecorder, typestore
from ebert_control.robot import N_JOINTS

PUBLISHER = ["-m", "ebert_emulation.bench.synthetic_publisher"]

RECORDER = [sys.executable, "-m", "ebert_control.nodes.recorder"]
TOPICS = ["motor_states", "link_states", "mode_projection", "control_signal"]


def _start_recorder(bag, topics=TOPICS):
    args = RECORDER + ["--ros-args", "-p", f"output:={bag}", "-p", f"topics:=[{','.join(topics)}]"]
    return subprocess.Popen(args, stderr=subprocess.PIPE, text=True)


def _wait_started(proc, bag):
    wait_for(lambda: Path(bag).exists() or proc.poll() is not None, START, "the recorder's bag created",
             observe=lambda: proc.poll())
    assert Path(bag).exists(), f"recorder did not create its bag (exit {proc.poll()})"


def _recorded_so_far(bag, topic) -> int:
    """Messages of `topic` the recorder's metadata.yaml says are on disk (0 before it exists)."""
    import yaml

    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0
    return sum(t["message_count"] for t in info.get("topics_with_message_count") or []
               if t["topic_metadata"]["name"] == topic)


def _rosbags_counts(bag):
    from rosbags.highlevel import AnyReader

    out, last = {}, {}
    with AnyReader([Path(bag)], default_typestore=typestore()) as r:
        for conn, _t, raw in r.messages():
            out[conn.topic] = out.get(conn.topic, 0) + 1
            last[conn.topic] = r.deserialize(raw, conn.msgtype)
    return out, last


def _mcap_counts(bag):
    from mcap_ros2.reader import read_ros2_messages

    files = sorted(Path(bag).glob("*.mcap"))
    out, last = {}, {}
    for f in files:
        for m in read_ros2_messages(str(f)):
            out[m.channel.topic] = out.get(m.channel.topic, 0) + 1
            last[m.channel.topic] = m.ros_msg
    return out, last


@pytest.mark.ros_graph
def test_one_kilohertz_for_10_s_loses_nothing(tmp_path):
    bag = tmp_path / "lossless"
    rec = _start_recorder(bag)
    try:
        _wait_started(rec, bag)
        pub = subprocess.run([sys.executable, *PUBLISHER, "10"], capture_output=True, text=True, timeout=120)
        assert pub.returncode == 0, pub.stderr[-2000:]
        published = dict(kv.split("=") for kv in pub.stdout.split())
        # the recorder has drained its queues: its metadata (rewritten with each chunk, at least
        # every flush period) counts every published message
        wait_for(lambda: all(_recorded_so_far(bag, f"/{t}") >= int(published[t]) for t in TOPICS), EVENT,
                 "the recorder's metadata to count every published message",
                 observe=lambda: ({t: _recorded_so_far(bag, f"/{t}") for t in TOPICS}, published, rec.poll()))
    finally:
        rec.send_signal(signal.SIGINT)
        err = communicate(rec, START, "the recorder to end after SIGINT")[1]
    assert rec.returncode == 0, err[-2000:]
    counts, last = _rosbags_counts(bag)
    assert set(counts) == {f"/{t}" for t in TOPICS}         # stored fully qualified, as rosbag2 does
    for topic in TOPICS:
        assert int(published[topic]) == 10000               # paced by the clock: 1 kHz average
        assert counts[f"/{topic}"] == int(published[topic]), \
            f"{topic}: {counts[f'/{topic}']} of {published[topic]} recorded"
    mcounts, mlast = _mcap_counts(bag)
    assert mcounts == counts                                # the independent reader agrees
    n = int(published["motor_states"]) - 1
    assert last["/motor_states"].position[0] == n and mlast["/motor_states"].position[0] == n
    assert mlast["/control_signal"].tau_z == last["/control_signal"].tau_z


@pytest.mark.ros_graph
def test_sigterm_leaves_a_readable_bag(tmp_path):
    rclpy = pytest.importorskip("rclpy")
    from sensor_msgs.msg import JointState

    from ebert_control.nodes.recorder import RECORD_QOS

    bag = tmp_path / "interrupted"
    rec = _start_recorder(bag, ["motor_states"])
    pub = None
    rclpy.init()
    try:
        _wait_started(rec, bag)
        probe = rclpy.create_node("interrupted_probe")       # a second subscriber, there before the stream
        seen = []
        probe.create_subscription(JointState, "motor_states", lambda data: seen.append(1), RECORD_QOS, raw=True)
        pub = subprocess.Popen([sys.executable, *PUBLISHER, "20", "motor_states"], stdout=subprocess.PIPE, text=True)
        wait_for(lambda: len(seen) >= 2000, START + EVENT, "2000 motor_states streamed (2 s of it)",
                 observe=lambda: (len(seen), pub.poll(), rec.poll()),
                 step=lambda: rclpy.spin_once(probe, timeout_sec=0.05))
        # the recorder matches the publisher on its own discovery: wait until its own
        # metadata.yaml (refreshed as chunks reach the disk) shows the stream being written
        wait_for(lambda: _recorded_so_far(bag, "/motor_states") > 500, START + EVENT,
                 "the recorder's metadata.yaml to count 500 /motor_states",
                 observe=lambda: (_recorded_so_far(bag, "/motor_states"), pub.poll(), rec.poll()),
                 step=lambda: rclpy.spin_once(probe, timeout_sec=0.05))
        probe.destroy_node()
        rec.send_signal(signal.SIGTERM)                   # interrupted mid-stream
        err = communicate(rec, START, "the recorder to end after SIGTERM")[1]
    finally:
        rclpy.shutdown()
        if pub is not None:
            pub.kill()
            pub.wait()
    assert rec.returncode == 0, err[-2000:]
    assert (bag / "metadata.yaml").is_file()
    # the calibration the robot description merged (none here) is named in the metadata
    import yaml

    custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert custom["ebert_robot"] == "ebert" and "ebert_calibration" in custom and "ebert_calibration_sha256" in custom
    counts, _ = _rosbags_counts(bag)                      # rosbags reads the custom_data map too
    assert counts["/motor_states"] > 500
    assert _mcap_counts(bag)[0] == counts


@pytest.mark.ros_graph
def test_unwritable_path_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):                             # root ignores permissions
        target = Path("/proc/ebert_cannot_write/bag")
    else:
        target = ro / "bag"
    proc = subprocess.run(RECORDER + ["--ros-args", "-p", f"output:={target}"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert str(target.parent) in proc.stderr


def test_split_by_size_gives_complete_bags(tmp_path):
    store = typestore()
    JointState = store.types["sensor_msgs/msg/JointState"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    rec = BagRecorder(tmp_path / "split", {"motor_states": "sensor_msgs/msg/JointState"}, split_bytes=20_000,
                      store=store)
    for k in range(1000):
        msg = JointState(Header(Time(k, 0), ""), [], np.full(N_JOINTS, float(k)), np.zeros(0), np.zeros(0))
        rec.write("motor_states", k * 1_000_000, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    rec.close()
    assert len(rec.paths) > 3
    total = sum(_rosbags_counts(p)[0]["/motor_states"] for p in rec.paths)
    assert total == 1000


def _synthetic_bag(path, f=2.5, seconds=10.0, eta_true=0.7, amp_theta=0.05, amp_q=0.075):
    store = typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    topics = {"mode_projection": "ebert_msgs/msg/ModeProjection", "sea_power": "ebert_msgs/msg/SeaPower",
              "motor_states": "sensor_msgs/msg/JointState", "link_states": "sensor_msgs/msg/JointState"}
    rec = BagRecorder(path, topics, store=store)
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        hdr = Header(Time(int(t), int(round((t % 1) * 1e9))), "")
        ns = int(t * 1e9)
        xd = 0.1 * np.sin(2 * np.pi * f * t) + 0.02 * np.sin(2 * np.pi * 2 * f * t)
        rec.write("mode_projection", ns, store.serialize_cdr(
            T["ebert_msgs/msg/ModeProjection"](hdr, 3, 0.0, xd, False), topics["mode_projection"]))
        link_p = 2.0 * np.sin(2 * np.pi * f * t)           # the springs' power, positive half each cycle
        rec.write("sea_power", ns, store.serialize_cdr(
            T["ebert_msgs/msg/SeaPower"](hdr, (1 - eta_true) * link_p, link_p, False), topics["sea_power"]))
        th = np.full(N_JOINTS, amp_theta * np.sin(2 * np.pi * f * t))
        q = np.full(N_JOINTS, amp_q * np.sin(2 * np.pi * f * t - 0.3))
        for topic, pos in (("motor_states", th), ("link_states", q)):
            rec.write(topic, ns, store.serialize_cdr(T["sensor_msgs/msg/JointState"](hdr, [], pos, np.zeros(N_JOINTS),
                                                                                     np.zeros(0)), topics[topic]))
    rec.close()


def test_analysis_of_a_synthetic_bag(tmp_path):
    bag = tmp_path / "synthetic"
    _synthetic_bag(bag)
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.analyze", str(bag), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout)
    assert r["dominant_frequency_hz"] == pytest.approx(2.5, rel=0.01)
    assert r["secondary_frequency_hz"] == pytest.approx(5.0, rel=0.01)
    assert r["eta"] == pytest.approx(0.7, abs=1e-3)
    assert all(v == pytest.approx(1.5, rel=0.01) for v in r["amplification"].values())
    assert Path(r["report"]).is_file() and len(r["plots"]) >= 2


def test_analyze_refuses_missing_bag(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.analyze", str(tmp_path / "none")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no such bag" in proc.stderr


def test_full_disk_at_the_writer_seam_truncates_to_the_last_chunk(tmp_path, monkeypatch):
    """ENOSPC simulated at the writer seam (bag._write_all), part-way through a chunk's write:
    the file is cut back to its last complete chunk and closed; the bag reads directly.
    (test_bag_reindex fills a real, size-limited file system.)"""
    import errno

    import ebert_control.recording.bag as bagmod

    store = typestore()
    T = store.types
    rec = BagRecorder(tmp_path / "full", {"motor_states": "sensor_msgs/msg/JointState"}, store=store,
                      flush_period=60.0, chunk_bytes=10_000)
    real = bagmod._write_all
    state = {"chunks": 0}

    def filling(fd, data):
        if isinstance(data, list) and bytes(data[0][:1]) == b"\x06":   # a chunk record
            state["chunks"] += 1
            if state["chunks"] == 4:                           # the fourth fills the disk half-way
                whole = b"".join(bytes(b) for b in data)
                real(fd, whole[:len(whole) // 2])
                raise OSError(errno.ENOSPC, "No space left on device")
        real(fd, data)

    monkeypatch.setattr(bagmod, "_write_all", filling)
    msgs = []
    for k in range(200):
        msg = T["sensor_msgs/msg/JointState"](T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](k, 0), ""),
                                              [], np.full(N_JOINTS, float(k)), np.zeros(0), np.zeros(0))
        msgs.append(store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    written = [0]

    def write_some():
        """50 more messages; the error they raise once the writer thread has met the full disk."""
        for _ in range(50):
            k = written[0]
            try:
                rec.write("motor_states", (k + 1) * 1_000_000, msgs[k % 200])
            except Exception as exc:                           # noqa: BLE001 - the one we wait for
                return exc
            written[0] += 1
        return None

    failed = wait_for(write_some, EVENT, "the full disk reported by write()", observe=lambda: written[0])
    k = written[0]
    assert "No space left on device" in str(failed) and "full" in str(failed)
    assert rec.writer is None and rec.failed
    rec.write("motor_states", 10**12, msgs[0])                 # further messages are ignored, no crash
    rec.close()
    counts, last = _rosbags_counts(tmp_path / "full")
    mcounts, _ = _mcap_counts(tmp_path / "full")
    assert counts == mcounts == {"/motor_states": rec.counts["motor_states"]}
    assert 0 < rec.counts["motor_states"] < k                  # the three complete chunks, not the torn one
    assert last["/motor_states"].position[0] == (rec.counts["motor_states"] - 1) % 200


def _qos_of(profiles):
    """(history, depth, reliability, durability) of rosbags' parsed profiles, as rmw numbers."""
    return [(q.history.value, q.depth, q.reliability.value, q.durability.value) for q in profiles]


def test_offered_qos_in_metadata_and_mcap_channels_as_rosbag2_reads_them(tmp_path):
    """Each topic's offered QoS, as rosbag2 stores it: metadata.yaml (version 8: the enums as
    rmw's numbers, which is what `ros2 bag play` decodes for version 8) and the MCAP channel's
    offered_qos_profiles; robot_description and /tf_static transient local and reliable."""
    import yaml
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as String

    from ebert_control.recording.bag import OFFERED_QOS, STACK_TOPICS, qualified

    store = typestore()
    bag = tmp_path / "qos"
    rec = BagRecorder(bag, STACK_TOPICS, store=store, qos=OFFERED_QOS)
    rec.write("robot_description", 5, store.serialize_cdr(String(data="<robot/>"), "std_msgs/msg/String"))
    rec.close()
    want = {qualified(t): [q] for t, q in OFFERED_QOS.items() if t in STACK_TOPICS}
    with Reader(bag) as r:                                    # metadata.yaml
        got = {c.topic: _qos_of(c.ext.offered_qos_profiles) for c in r.connections}
    assert got == want
    for topic in ("/robot_description", "/tf_static"):
        assert got[topic] == [(1, 1, 1, 1)]                   # keep_last 1, reliable, transient_local
    assert got["/motor_states"] == [(1, 1, 2, 2)]             # best effort, volatile: the 1 kHz streams
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 8
    text = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
            for t in info["topics_with_message_count"]}
    plain = yaml.safe_load(text["/tf_static"])                # a YAML list of one profile, as rosbag2 writes
    assert plain[0]["durability"] == 1 and plain[0]["reliability"] == 1 and plain[0]["depth"] == 1
    assert plain[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    with open(bag / "qos.mcap", "rb") as f:                   # the MCAP channels, read independently
        summary = make_reader(f).get_summary()
    channels = {c.topic: c.metadata for c in summary.channels.values()}
    assert {t: _qos_of(parse_qos(m["offered_qos_profiles"])) for t, m in channels.items()} == want
    assert all(m["offered_qos_profiles"] == text[t] for t, m in channels.items())
    assert channels["/robot_description"]["topic_type_hash"].startswith("RIHS01_")


@pytest.mark.ros_graph
def test_a_sim_run_logs_simulation_time_records_clock_and_offers_what_the_graph_offers(tmp_path):
    """ebert-up --plant sim --record: the log time of every message is the simulation's (the
    newest /clock), not the wall clock, /clock is in the bag, and the QoS the bag stores for
    each topic is what the graph's publishers offer (reliability, durability), read from the
    ROS graph while it runs."""
    import threading
    import time

    import rclpy
    from rosbags.highlevel import AnyReader

    from ebert_control.recording.bag import OFFERED_QOS, qualified

    bag = tmp_path / "sim"
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--composed", "--plant", "sim",
                             "--duration", "6", "--record", str(bag)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    rclpy.init()
    live = {}
    try:
        node = rclpy.create_node("qos_probe")
        try:
            wait_for(lambda: any("drives enabled" in ln for ln in lines) or proc.poll() is not None, 3 * START,
                     "the drives enabled", observe=lambda: lines[-5:])
            topics = [qualified(t) for t in OFFERED_QOS]

            def offered():
                for t in topics:
                    if t not in live:
                        pubs = node.get_publishers_info_by_topic(t)
                        if pubs:
                            live[t] = {(p.qos_profile.reliability.value, p.qos_profile.durability.value)
                                       for p in pubs}
                return len(live) == len(topics) or proc.poll() is not None

            wait_for(offered, START, "a publisher on every recorded topic",
                     observe=lambda: sorted(set(topics) - set(live)))
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()
        out = communicate(proc, 3 * START, "ebert-up to end after --duration")[0]
        reader.join(timeout=10)
    assert proc.returncode in (0, 1), "".join(lines)[-3000:]   # 1: not excited, so not a valid oscillation
    for t, (_h, _d, reliability, durability) in OFFERED_QOS.items():
        # /diagnostics has several publishers (one per node): all offer the same
        assert live[qualified(t)] == {(reliability, durability)}, t
    log, stamps = {}, {}
    with AnyReader([bag], default_typestore=typestore()) as r:
        qos = {c.topic: _qos_of(c.ext.offered_qos_profiles) for c in r.connections}
        for conn, t, raw in r.messages():
            log.setdefault(conn.topic, []).append(t)
            if conn.topic in ("/clock", "/joint_states", "/motor_states"):
                msg = r.deserialize(raw, conn.msgtype)
                stamp = msg.clock if conn.topic == "/clock" else msg.header.stamp
                stamps.setdefault(conn.topic, []).append(stamp.sec * 10**9 + stamp.nanosec)
    assert qos["/robot_description"] == [(1, 1, 1, 1)] and qos["/tf_static"] == [(1, 1, 1, 1)]
    assert len(log["/clock"]) > 500, {k: len(v) for k, v in log.items()}
    assert log["/clock"] == stamps["/clock"]                   # /clock logged at its own time
    for topic in ("/joint_states", "/motor_states"):
        lag = np.array(log[topic]) - np.array(stamps[topic])
        # logged at the newest /clock received: a cycle or two from the header stamp
        # (wall receive time was seconds away from the simulation's stamps)
        assert np.median(np.abs(lag)) < 20e6 and np.max(np.abs(lag)) < 0.5e9, (topic, np.percentile(lag, [0, 50, 100]))
    wall = time.time_ns()
    assert all(wall - max(v) > 0 for v in log.values())
    first = min(min(v) for v in log.values())
    assert first >= stamps["/clock"][0] - 1, "a message logged before the first /clock"
    assert "recorded" in out


def test_the_qos_table_is_the_publishers_profiles():
    """History and depth are not visible over discovery (a remote endpoint reports history
    unknown, depth 0): the table is held to the profiles the nodes create their publishers with."""
    pytest.importorskip("rclpy")
    from ebert_control.nodes.state_publisher import TF_QOS, TF_STATIC_QOS
    from ebert_control.nodes.streams import LATCHED_QOS, STREAM_QOS
    from ebert_control.recording.bag import OFFERED_QOS

    def rmw(q):
        return (q.history.value, q.depth, q.reliability.value, q.durability.value)

    assert OFFERED_QOS["motor_states"] == rmw(STREAM_QOS) == (1, 1, 2, 2)
    assert OFFERED_QOS["robot_description"] == OFFERED_QOS["controller_state"] == rmw(LATCHED_QOS)
    assert OFFERED_QOS["/tf_static"] == rmw(TF_STATIC_QOS) and OFFERED_QOS["/tf"] == rmw(TF_QOS)
    assert OFFERED_QOS["/diagnostics"] == OFFERED_QOS["/clock"] == (1, 10, 1, 2)   # create_publisher(..., 10)
