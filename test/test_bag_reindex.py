"""Recording that survives being cut off: a bag cut at any byte, a recorder killed at a random
(seeded) moment of a 1 kHz run, in-process or over DDS, and a disk that fills, are readable by
rosbags and the mcap reader (after `ebert-bag reindex` where the file has no summary), with
every message published up to 1 s before the cut; the in-process recorder adds no DDS traffic."""
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from waiting import EVENT, START, wait_for

from ebert_control.recording import mcap
from ebert_control.recording.bag import BagRecorder, typestore
from ebert_control.recording.reindex import ReindexError, check, reindex
from ebert_control.robot import N_JOINTS

SEED = int(os.environ.get("EBERT_TEST_SEED", "18"))
PUBLISHER = [sys.executable, "-m", "ebert_emulation.bench.synthetic_publisher"]
REINDEX = [sys.executable, "-m", "ebert_control.cli.bag", "reindex"]
TOPICS = ["motor_states", "link_states", "mode_projection", "control_signal"]


def _read_rosbags(bag):
    """topic -> list of (counter, stamp ns) in the bag, by rosbags."""
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(bag)], default_typestore=typestore()) as r:
        for conn, _t, raw in r.messages():
            m = r.deserialize(raw, conn.msgtype)
            k = m.position[0] if conn.msgtype.endswith("JointState") else m.tau_z
            out.setdefault(conn.topic, []).append((int(k), m.header.stamp.sec * 10**9 + m.header.stamp.nanosec))
    return out


def _read_mcap(bag):
    """topic -> list of (counter, stamp ns), by the independent mcap + mcap-ros2-support reader."""
    from mcap_ros2.reader import read_ros2_messages

    out = {}
    for f in sorted(Path(bag).glob("*.mcap")):
        for m in read_ros2_messages(str(f)):
            msg = m.ros_msg
            k = msg.position[0] if hasattr(msg, "position") else msg.tau_z
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            out.setdefault(m.channel.topic, []).append((int(k), stamp))
    return out


def _joint_state(store, k: int) -> bytes:
    T = store.types
    msg = T["sensor_msgs/msg/JointState"](T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](k, 0), ""), [],
                                          np.full(N_JOINTS, float(k)), np.zeros(0), np.zeros(0))
    return bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A complete bag of two topics in many small chunks: (bag, its file's bytes, scan)."""
    store = typestore()
    bag = tmp_path_factory.mktemp("written") / "whole"
    rec = BagRecorder(bag, {"motor_states": "sensor_msgs/msg/JointState", "link_states": "sensor_msgs/msg/JointState"},
                      store=store, flush_period=60.0, chunk_bytes=4_000, fsync=False)
    for k in range(800):
        rec.write("motor_states" if k % 3 else "link_states", 10**18 + k * 10**6, _joint_state(store, k))
    rec.close()
    f = bag / "whole.mcap"
    return bag, f.read_bytes(), mcap.scan(f)


def _cut_bag(tmp_path, name, data: bytes):
    d = tmp_path / name
    d.mkdir()
    (d / f"{name}.mcap").write_bytes(data)
    return d


def _expected_before(scan, cut: int) -> int:
    """Messages in the chunks that end (with their message indexes not needed) before `cut`."""
    return sum(sum(c.counts().values()) for c in scan.chunks if c.offset + c.length <= cut)


def test_a_bag_cut_at_any_byte_keeps_every_complete_chunk(tmp_path, written):
    bag, data, whole = written
    assert whole.complete and len(whole.chunks) > 20
    rng = random.Random(SEED)
    first_chunk = whole.chunks[0].offset
    cuts = sorted({first_chunk, first_chunk + 9, len(data) - 1, len(data) - 37,
                   *rng.sample(range(first_chunk, len(data)), 15)})
    for i, cut in enumerate(cuts):
        for tail in ("", "zeros", "garbage"):      # killed; power lost (a zeroed page); a torn write
            extra = {"": b"", "zeros": bytes(4096), "garbage": rng.randbytes(3000)}[tail]
            d = _cut_bag(tmp_path, f"cut{i}{tail}", data[:cut] + extra)
            assert "cut off" in check(d)
            reports = reindex(d)
            n = _expected_before(whole, cut)
            assert reports[0].rebuilt and reports[0].messages == n, f"cut at {cut} + {tail or 'nothing'}"
            got = _read_rosbags(d)
            assert sum(len(v) for v in got.values()) == n
            assert _read_mcap(d) == got
            counters = sorted(k for v in got.values() for k, _ in v)
            assert counters == list(range(n))      # the first n messages, each once
            assert check(d) == ""


def test_reindex_of_a_complete_bag_changes_no_message(tmp_path, written):
    bag, data, _ = written
    d = _cut_bag(tmp_path, "whole", data)
    (reports,) = [reindex(d)]
    assert reports[0].complete and not reports[0].rebuilt
    assert (d / "whole.mcap").read_bytes() == data
    assert sum(len(v) for v in _read_rosbags(d).values()) == 800


@pytest.fixture
def small_fs(tmp_path):
    """A size-limited file system (tmpfs) mounted for the test; skipped where mount is refused."""
    mounted = []

    def make(size_bytes: int) -> Path:
        d = tmp_path / f"fs{len(mounted)}"
        d.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(d)], capture_output=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.decode().strip()}); "
                        "test_recording's writer-seam test covers ENOSPC")
        mounted.append(d)
        return d

    yield make
    for d in mounted:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def test_reindex_leaves_the_original_untouched_when_the_copy_cannot_be_written(small_fs, written):
    _, data, whole = written
    fs = small_fs(2 * len(data) + 256 * 1024)       # a filler leaves room for the bag, not its repaired copy
    cut = whole.chunks[-3].offset + 100
    d = fs / "cut"
    d.mkdir()
    (d / "cut.mcap").write_bytes(data[:cut])
    filler = fs / "filler"
    free = shutil.disk_usage(fs).free
    filler.write_bytes(bytes(max(0, free - cut // 2)))
    with pytest.raises(ReindexError, match="No space left on device.*original is unchanged"):
        reindex(d)
    assert (d / "cut.mcap").read_bytes() == data[:cut]
    assert sorted(p.name for p in d.iterdir()) == ["cut.mcap"]     # no half-written copy left behind
    filler.unlink()
    assert reindex(d)[0].messages == _expected_before(whole, cut)   # with room, it repairs


def _progress(lines):
    """(K, t_ns) pairs of the publisher's `published K T_NS` lines."""
    return [tuple(int(x) for x in ln.split()[1:3]) for ln in lines if ln.startswith("published ")]


def _kill_after_random_time(proc, rng, lo, hi):
    """Read the publisher's progress until a random (seeded) time after it started publishing,
    then SIGKILL `proc`; (kill time ns, lines read)."""
    lines, started = [], None
    wait = rng.uniform(lo, hi)
    deadline = time.monotonic() + START + 10
    while time.monotonic() < deadline:              # reading its output, not waiting on a sleep
        ln = proc.stdout.readline()
        if not ln:
            break
        lines.append(ln)
        if started is None and ln.startswith("published "):
            started = time.monotonic()
        if started is not None and time.monotonic() - started >= wait:
            break
    assert started is not None, f"the publisher never started: {lines[-5:]}"
    t_kill = time.time_ns()
    return t_kill, lines


def _assert_every_message_published_before(bag, lines, t_kill, transport_loss: float = 0.0):
    """Every topic holds messages 0..K-1, once each and in order, K at least the count the
    publisher had reported published by 1 s before the kill; rosbags and mcap read the same.
    transport_loss: the share of messages a best-effort DDS transport may have dropped on
    the way (scattered: the bag still reaches past kill - 1 s); 0 in-process."""
    needed = max((k for k, t in _progress(lines) if t <= t_kill - 1_000_000_000), default=0)
    assert needed > 500, f"the run was too short to judge ({needed} messages before kill - 1 s)"
    got = _read_rosbags(bag)
    assert _read_mcap(bag) == got
    for topic in TOPICS:
        counters = [k for k, _ in got.get(f"/{topic}", [])]
        assert counters == sorted(set(counters)), f"/{topic}: duplicates or out of order"
        assert counters and counters[-1] >= needed - 1, \
            f"/{topic}: the bag ends at message {counters[-1] if counters else None}, {needed} were published " \
            "before kill - 1 s"
        missing = needed - sum(k < needed for k in counters)
        assert missing <= transport_loss * needed, \
            f"/{topic}: {missing} of the {needed} messages published before kill - 1 s are not in the bag"
        stamps = [t for _, t in got[f"/{topic}"]]
        assert sum(t <= t_kill - 1_000_000_000 for t in stamps) >= needed - missing   # counted by stamp too


def _reindex_cli(bag):
    r = subprocess.run(REINDEX + [str(bag)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "rebuilt from" in r.stdout and "the file ended at byte" in r.stdout
    for topic in TOPICS:
        assert f"/{topic}" in r.stdout
    return r.stdout


@pytest.mark.ros_graph
@pytest.mark.ros_graph
def test_sigkill_of_the_in_process_recorder_at_a_random_moment(tmp_path):
    rng = random.Random(SEED + 1)
    bag = tmp_path / "killed"
    proc = subprocess.Popen(PUBLISHER + ["30", "--progress", "--record", str(bag)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        t_kill, lines = _kill_after_random_time(proc, rng, 2.0, 4.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        lines += proc.stdout.read().splitlines()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert (bag / "metadata.yaml").is_file()          # written at start, refreshed as it went
    assert "cut off" in check(bag)
    _reindex_cli(bag)
    _assert_every_message_published_before(bag, lines, t_kill)


@pytest.mark.ros_graph
@pytest.mark.ros_graph
def test_sigkill_of_a_recorder_process_at_a_random_moment(tmp_path):
    rng = random.Random(SEED + 2)
    bag = tmp_path / "killed_dds"
    rec = subprocess.Popen([sys.executable, "-m", "ebert_control.nodes.recorder", "--ros-args", "-p", f"output:={bag}",
                            "-p", f"topics:=[{','.join(TOPICS)}]"], stderr=subprocess.DEVNULL)
    pub = subprocess.Popen(PUBLISHER + ["30", "--progress"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                           text=True)
    try:
        t_kill, lines = _kill_after_random_time(pub, rng, 2.0, 4.5)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=30)
    finally:
        pub.kill()
        lines += pub.communicate(timeout=30)[0].splitlines()
        if rec.poll() is None:
            rec.kill()
    assert rec.returncode == -signal.SIGKILL
    _reindex_cli(bag)
    # over best-effort DDS on a loaded 2-core machine the transport drops a few messages of a
    # publisher's catch-up bursts before any recorder sees them (the 30 s lossless test of
    # test_recording counts those); what this test judges is that the bag reaches past kill - 1 s
    _assert_every_message_published_before(bag, lines, t_kill, transport_loss=0.01)


@pytest.mark.ros_graph
@pytest.mark.ros_graph
def test_a_disk_that_fills_mid_run_leaves_a_readable_bag(small_fs):
    fs = small_fs(1_200_000)                           # about 2 s of the four 1 kHz topics
    bag = fs / "full"
    proc = subprocess.run(PUBLISHER + ["4", "--record", str(bag)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "No space left on device" in proc.stderr and "recording stopped" in proc.stderr
    published = dict(kv.split("=") for kv in proc.stdout.split())
    assert check(bag) == ""                            # closed with its summary: no reindex needed
    got = _read_rosbags(bag)
    assert _read_mcap(bag) == got
    total = sum(len(v) for v in got.values())
    assert 1000 < total < sum(int(published[t]) for t in TOPICS)
    for topic in TOPICS:
        counters = [k for k, _ in got[f"/{topic}"]]
        assert counters == list(range(len(counters)))  # everything up to the last complete chunk
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == total


def test_analyze_names_a_cut_off_bag_and_the_repair(tmp_path, written):
    _, data, whole = written
    d = _cut_bag(tmp_path, "cut", data[:whole.chunks[5].offset + 50])
    r = subprocess.run([sys.executable, "-m", "ebert_control.cli.analyze", str(d)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert "was cut off" in r.stderr and f"ebert-bag reindex {d}" in r.stderr


def test_reindex_refuses_what_is_not_a_bag(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not an mcap file at all")
    for name, why in (("none", "no such bag directory"), ("empty", "no .mcap file"), ("junk", "not an MCAP file")):
        r = subprocess.run(REINDEX + [str(tmp_path / name)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and why in r.stderr, r.stderr


# ---- the in-process recorder ----------------------------------------------------------------

@pytest.mark.ros_graph
@pytest.mark.ros_graph
def test_in_process_recorder_takes_the_stream_without_dds(tmp_path):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ebert_control.nodes.recorder import RECORD_QOS, RecorderNode
    from ebert_control.nodes.spinning import make_executor, spin_for
    from ebert_control.nodes.streams import StreamNode, stream_publisher

    class Counting:
        def __init__(self, pub):
            self.pub, self.sent = pub, 0

        def publish(self, data):
            self.sent += 1
            self.pub.publish(data)

        def get_subscription_count(self):
            return self.pub.get_subscription_count()

    rclpy.init()
    ex = make_executor("events")
    intra = [Parameter("use_intra_process_comms", value=True)]
    pub_node = StreamNode("pub", parameter_overrides=intra)
    rec = RecorderNode(parameter_overrides=intra + [Parameter("output", value=str(tmp_path / "ip")),
                                                    Parameter("topics", value=["motor_states"])])
    probe = None
    try:
        for n in (pub_node, rec):
            ex.add_node(n)
        pub = stream_publisher(pub_node, JointState, "motor_states")
        pub.pub = Counting(pub.pub)
        spin_for(ex, 0.3)
        store = typestore()
        for k in range(50):
            pub.publish(_joint_state(store, k))
        spin_for(ex, 0.3)
        assert pub.pub.sent == 0                        # the recorder alone adds no DDS traffic
        assert rec.bag.counts["/motor_states"] == 50    # each taken inside publish()
        # a subscriber in another process (here: outside in-process delivery) gets DDS again;
        # the recorder takes each message once (the DDS copies are dropped)
        probe = rclpy.create_node("probe")
        seen = []
        # best effort as the stream, but a queue deep enough that a loaded host's late take
        # does not overwrite a message (the stream's depth 1 would)
        probe_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
        probe.create_subscription(JointState, "motor_states", seen.append, probe_qos, raw=True)
        ex.add_node(probe)
        wait_for(lambda: pub.pub.get_subscription_count() >= 2, START, "the probe matched to the publisher",
                 observe=pub.pub.get_subscription_count, step=lambda: spin_for(ex, 0.05))
        spin_for(ex, 0.3)                               # the probe's side of the match settles
        for k in range(50, 100):
            pub.publish(_joint_state(store, k))
            spin_for(ex, 0.005)
        wait_for(lambda: len(seen) >= 50, EVENT, "the probe received the 50 messages sent over DDS",
                 observe=lambda: len(seen), step=lambda: spin_for(ex, 0.05))
        assert pub.pub.sent == 50 and len(seen) == 50
        rec.on_shutdown()
        assert RECORD_QOS.depth >= 1000
    finally:
        for n in (pub_node, rec, probe):
            if n is not None:
                ex.remove_node(n)
                n.destroy_node()
        rclpy.shutdown()
    got = _read_rosbags(tmp_path / "ip")
    assert [k for k, _ in got["/motor_states"]] == list(range(100))


def _stamp_ns(data: bytes) -> int:
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec


@pytest.mark.ros_graph
def test_composed_graph_killed_while_recording(tmp_path):
    """The issue's case: `ebert-up --composed --record BAG`, kill -9 mid-run, reindex. Every
    /motor_states the bridge published up to 1 s before the kill is in the bag, counted by
    stamp against the cycle count the bridge reports in /diagnostics (recorded in the same bag)."""
    rng = random.Random(SEED + 3)
    bag = tmp_path / "composed"
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--composed", "--excite", "60",
                             "--allow-rigid", "--record",
                             str(bag)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        wait_for(lambda: lines.append(proc.stderr.readline()) or "excite mode" in lines[-1] or proc.poll() is not None,
                 START, "ebert-up exciting", observe=lambda: lines[-3:], step=lambda: None)
        assert proc.poll() is None, f"ebert-up ended before exciting: {lines[-5:]}"
        # the kill comes at a random (seeded) instant of the run: a chosen moment, not a wait
        time.sleep(rng.uniform(2.5, 4.5))
        t_kill = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    r = subprocess.run(REINDEX + [str(bag)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    motor, diag, total = [], [], 0
    with AnyReader([bag], default_typestore=typestore()) as reader:
        topics = {c.topic for c in reader.connections}
        assert "/motor_states" in topics and "/diagnostics" in topics
        for conn, _t, raw in reader.messages():
            total += 1
            if conn.topic == "/motor_states":
                motor.append(_stamp_ns(raw))
            elif conn.topic == "/diagnostics":
                m = reader.deserialize(raw, conn.msgtype)
                for st in m.status:
                    if st.name.startswith("hardware_bridge"):
                        cycles = int({kv.key: kv.value for kv in st.values}["cycles"])
                        diag.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, cycles))
    assert sum(1 for _ in read_ros2_messages(str(bag / "composed.mcap"))) == total
    motor = np.sort(np.array(motor))
    before = [(t, c) for t, c in diag if t <= t_kill - 1_000_000_000]
    assert before, f"no bridge diagnostics before kill - 1 s in the bag ({len(diag)} in all)"
    for t, cycles in before:
        assert int(np.searchsorted(motor, t)) == cycles, \
            f"{int(np.searchsorted(motor, t))} /motor_states stamped before {t}, the bridge had published {cycles}"


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_a_cut_off_bag_of_the_rosbags_writer_is_repaired(tmp_path, compression):
    """The issue's bag: written by rosbags (schemas and channels inside its 1 MiB chunks, no
    metadata.yaml until close), cut off mid-chunk; also with zstd chunk compression."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    store = typestore()
    bag = tmp_path / "rb"
    w = Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP)
    if compression == "zstd":
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    conn = w.add_connection("/motor_states", "sensor_msgs/msg/JointState", typestore=store)
    for k in range(12000):
        w.write(conn, 10**18 + k * 10**6, _joint_state(store, k))
    storage = w.storage
    storage.bio.flush()                            # what a killed process had handed the kernel
    data = (bag / "rb.mcap").read_bytes()
    storage.bio.close()
    d = _cut_bag(tmp_path, "cut", data[:len(data) - 1000] if compression == "none" else data)
    assert not (d / "metadata.yaml").exists()
    (report,) = reindex(d)
    assert report.rebuilt and report.chunks >= 1
    got = _read_rosbags(d)
    assert _read_mcap(d) == got
    counters = [k for k, _ in got["/motor_states"]]
    assert counters == list(range(report.messages)) and report.messages > 1000
