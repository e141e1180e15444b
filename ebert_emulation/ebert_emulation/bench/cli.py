"""ebert-bench: benchmarks that print figures, each against a baseline measured in the same run.

  ebert-bench modes [--energies N] [--workers W] [--json]
  ebert-bench bridge [--duration S] [--json]
  ebert-bench estimation [--duration S] [--json]
  ebert-bench recorder [--duration S] [--json]
  ebert-bench loop [--duration S] [--setups S1,S2] [--transport ethercat] [--json]
  ebert-bench soak [--minutes N] [--json]
  ebert-bench ethercat-faults [--json]
  ebert-bench can-wire [--cycles N] [--json]
  ebert-bench cycle-cost [--transport loopback|can|ethercat] [--cycles N] [--warmup N] [--blocks N]
                         [--no-callgrind] [--json]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from ebert_control.cli import print_json
from ebert_control.robot import N_JOINTS


def bench_modes(args) -> dict:
    from concurrent.futures import ProcessPoolExecutor

    from ebert_control.cli.modes import solve_mode
    from ebert_control.model.conservative import PinnedTrunkModel
    from ebert_control.modes import nnm
    from ebert_control.modes.linear import analyse
    from ebert_control.robot import default

    robot = default()
    t0 = time.perf_counter()
    analyses = {p: analyse(robot, p) for p in ("standing", "stepping")}
    t_linear = (time.perf_counter() - t0) / 2

    # Baseline for the corrector: plain Newton (fresh finite-difference Jacobian every
    # iteration) against Newton-Broyden, same mode, same energies.
    model = PinnedTrunkModel.for_posture(robot, "standing")
    times = {}
    for name, broyden in (("newton", False), ("broyden", True)):
        solver = nnm.BrakeOrbitSolver(model, analyses["standing"], broyden=broyden)
        e_max = nnm.default_max_energy(solver, 4)
        t0 = time.perf_counter()
        nnm.continue_family(solver, 4, e_max * np.arange(1, 6) / 5)
        times[name] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        list(pool.map(solve_mode, [None] * 6, ["standing"] * 6, range(1, 7), [args.energies] * 6,
                      [0.02] * 6, [200] * 6))
    t_nnm = time.perf_counter() - t0
    return {"linear_analysis_s": t_linear, "nnm_6_modes_s": t_nnm, "energies_per_mode": args.energies,
            "workers": args.workers, "corrector_mode4_5_energies_s": times,
            "broyden_speedup_vs_newton": times["newton"] / times["broyden"]}


def cmd_modes(args) -> int:
    r = bench_modes(args)
    if args.json:
        print_json(r)
        return 0
    print("modal analysis benchmark")
    print(f"  linear analysis (equilibrium + eigenproblem), per posture: {r['linear_analysis_s'] * 1e3:8.1f} ms")
    print(f"  NNM, 6 modes x {r['energies_per_mode']} energies, {r['workers']} workers:   {r['nnm_6_modes_s']:8.1f} s")
    c = r["corrector_mode4_5_energies_s"]
    print(f"  corrector, M4 x 5 energies: Newton (baseline) {c['newton']:.2f} s, Newton-Broyden {c['broyden']:.2f} s"
          f"  -> {r['broyden_speedup_vs_newton']:.2f}x")
    return 0


COMMANDER = """
import sys, time, numpy as np, rclpy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from ebert_control.nodes.spinning import ShutdownFlag, make_executor, spin_until_shutdown
from ebert_control.nodes.streams import STREAM_QOS
from ebert_control.robot import JOINT_NAMES, default
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
flag = ShutdownFlag()
node = rclpy.create_node("bench_commander")
pub = node.create_publisher(JointState, "motor_commands", STREAM_QOS)
theta0 = default().theta0("standing")
msg = JointState(name=list(JOINT_NAMES))
t0 = time.perf_counter()
def tick():
    msg.position = (theta0 + 0.05 * np.sin(2 * np.pi * (time.perf_counter() - t0))).tolist()
    pub.publish(msg)
node.create_timer(0.001, tick)
ex = make_executor("events"); ex.add_node(node)
spin_until_shutdown(ex, flag)
"""


def _bridge_run(duration: float, executor_kind: str) -> dict:
    """The hardware_bridge node on the loopback fake in this process; a 1 kHz commander in another."""
    import resource
    import signal
    import subprocess

    from ebert_control.nodes.hardware_bridge import HardwareBridgeNode
    from ebert_control.nodes.spinning import make_executor, spin_for

    commander = subprocess.Popen([sys.executable, "-c", COMMANDER], env=dict(os.environ))
    node = HardwareBridgeNode()
    stamps = []
    inner = node._cycle

    def timed_cycle():
        stamps.append(time.perf_counter())
        inner()

    for t in list(node.timers):                      # re-point the 1 kHz timer at the timed cycle
        if abs(t.timer_period_ns - 1e9 / node.settings.rate_hz) < 1:
            t.callback = timed_cycle
    ex = make_executor(executor_kind)
    ex.add_node(node)
    try:
        spin_for(ex, 2.0)
        ok, why = node.enable()
        if not ok:
            raise RuntimeError(f"bridge did not enable: {why}")
        spin_for(ex, 0.1)
        stamps.clear()
        lost0 = node.bridge.counters.feedback_frames_lost
        board0 = node.bridge.board.parser.lost + node.bridge.board.parser.crc_errors
        cmd0 = node.bridge.counters.commands_accepted
        ru0, w0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        spin_for(ex, duration)
        ru1, w1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    finally:
        commander.send_signal(signal.SIGINT)
        commander.wait(timeout=20)
    periods = np.diff(stamps) * 1e3
    result = {
        "executor": executor_kind, "duration_s": w1 - w0, "cycles": len(stamps),
        "rate_hz": (len(stamps) - 1) / (stamps[-1] - stamps[0]),
        "period_ms": {"p50": float(np.percentile(periods, 50)), "p99": float(np.percentile(periods, 99)),
                      "max": float(periods.max())},
        "feedback_frames_lost": node.bridge.counters.feedback_frames_lost - lost0,
        "board_frames_lost": node.bridge.board.parser.lost + node.bridge.board.parser.crc_errors - board0,
        "commands_per_s": (node.bridge.counters.commands_accepted - cmd0) / (w1 - w0),
        "mode_at_end": node.bridge.state.value,
        "cpu_percent": 100.0 * ((ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)) / (w1 - w0),
    }
    node.on_shutdown()
    ex.remove_node(node)
    node.destroy_node()
    return result


def cmd_bridge(args) -> int:
    import rclpy

    rclpy.init()
    try:
        runs = [_bridge_run(args.duration, "events"), _bridge_run(args.duration, "single")]
    finally:
        rclpy.shutdown()
    record = {"runs": runs, "jitter_p99_ratio_single_over_events":
              (runs[1]["period_ms"]["p99"] - 1.0) / max(runs[0]["period_ms"]["p99"] - 1.0, 1e-6)}
    if args.json:
        print_json(record)
        return 0
    print(f"hardware_bridge on the loopback fake, {args.duration:.0f} s per executor, "
          "commander at 1 kHz in another process")
    print(f"{'executor':>8} {'rate Hz':>9} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'fb lost':>8} "
          f"{'board lost':>10} {'CPU %':>6}  mode")
    for r in runs:
        p = r["period_ms"]
        print(f"{r['executor']:>8} {r['rate_hz']:9.1f} {p['p50']:7.3f} {p['p99']:7.3f} {p['max']:7.2f} "
              f"{r['feedback_frames_lost']:8d} {r['board_frames_lost']:10d} {r['cpu_percent']:6.1f}  "
              f"{r['mode_at_end']}")
    print(f"period p99 excess over 1 ms, stock SingleThreadedExecutor / EventsExecutor: "
          f"{record['jitter_p99_ratio_single_over_events']:.1f}x")
    return 0


ESTIMATION_INPUTS = {"sea_torque": ("motor_states", "link_states"), "imu_fusion": ("imu/data_raw", "link_states"),
                     "tau_z": ("joint_torques", "trunk/twist")}


def _estimation_run(duration: float, pin: bool, depth: int = 1) -> dict:
    """The three estimation nodes composed in this process, the bridge (loopback) in its own;
    pin: the bridge on CPU 0 (its cpu_affinity parameter), this process on CPU 1; depth: the
    nodes' input queue depth (qos_overrides parameters)."""
    import resource
    import subprocess

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ebert_control.bringup.graph import Graph, NodeSpec
    from ebert_control.nodes.affinity import pin_process

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    times: dict = {}
    allowed = os.sched_getaffinity(0)
    graph = Graph([NodeSpec(n, {f"qos_overrides./{t}.subscription.depth": depth for t in topics})
                   for n, topics in ESTIMATION_INPUTS.items()],
                  processes=[NodeSpec("hardware_bridge", {"cpu_affinity": [0]} if pin else {})],
                  process_stderr=subprocess.DEVNULL)
    try:
        # callbacks are bound at subscription time: instrument before they are created
        import ebert_control.nodes.imu_fusion as imf
        import ebert_control.nodes.sea_torque as sea
        import ebert_control.nodes.tau_z as tz

        originals = {}
        for cls, names in ((sea.SeaTorqueNode, ("_on_motor", "_on_link")), (imf.ImuFusionNode, ("_on_imu", "_on_link")),
                           (tz.TauZNode, ("_on_torques",))):
            for name in names:
                fn = getattr(cls, name)
                originals[(cls, name)] = fn

                def timed(self, *a, _fn=fn):
                    t0 = time.perf_counter()
                    _fn(self, *a)
                    times.setdefault(self.get_name(), []).append(time.perf_counter() - t0)

                setattr(cls, name, timed)
        graph.build()                                         # the estimation nodes, then the bridge's process
        nodes = graph.nodes
        for (cls, name), fn in originals.items():
            setattr(cls, name, fn)
        # the input rate: what the bridge delivered (raw subscription, no deserialization)
        from sensor_msgs.msg import JointState

        from ebert_control.nodes.streams import STREAM_QOS

        probe = rclpy.create_node("estimation_probe")
        inputs = [0]
        probe.create_subscription(JointState, "link_states", lambda _d: inputs.__setitem__(0, inputs[0] + 1),
                                  STREAM_QOS, raw=True)
        graph.executor.add_node(probe)
        if pin:
            pin_process([1])                                  # every thread, DDS's included, now that they exist
        graph.spin_for(3.0)                                   # discovery and warm-up
        times.clear()
        inputs[0] = 0
        c0 = {n.get_name(): n.reporter.ok_count + n.reporter.stale_count for n in nodes}
        s0 = {n.get_name(): n.reporter.stale_count for n in nodes}
        ru0, w0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        graph.spin_for(duration)
        ru1, w1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        wall = w1 - w0
        cpu = 100.0 * ((ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)) / wall
        rows = []
        for n in nodes:
            name = n.get_name()
            d = np.array(times.get(name, [0.0])) * 1e6
            outputs = n.reporter.ok_count + n.reporter.stale_count - c0[name]
            rows.append({"node": name, "callbacks": len(times.get(name, [])), "output_rate_hz": outputs / wall,
                         "stale_share": (n.reporter.stale_count - s0[name]) / max(outputs, 1),
                         "callback_us": {"p50": float(np.percentile(d, 50)), "p99": float(np.percentile(d, 99))},
                         "cpu_share_percent": 100.0 * d.sum() * 1e-6 / wall})
        graph.executor.remove_node(probe)
        probe.destroy_node()
    finally:
        graph.close()
        rclpy.shutdown()
        if pin:
            pin_process(allowed)
    return {"pinned": pin, "input_depth": depth, "process_cpu_percent": cpu, "duration_s": wall,
            "input_rate_hz": inputs[0] / wall, "nodes": rows}


def cmd_estimation(args) -> int:
    """The three estimation nodes composed in one process, the bridge (loopback) in its own:
    each process pinned to its own CPU and the inputs queued 5 deep (sensor-data QoS: what a
    deployment that must not lose samples sets), then the defaults (unpinned, depth 1)."""
    pin_ok = {0, 1} <= os.sched_getaffinity(0)
    runs = [_estimation_run(args.duration, pin=True, depth=5)] if pin_ok else []
    runs.append(_estimation_run(args.duration, pin=False, depth=1))
    if args.json:
        print_json({"runs": runs})
        return 0
    for counts in runs:
        where = ("bridge pinned to CPU 0 (cpu_affinity), estimation process to CPU 1" if counts["pinned"]
                 else "unpinned: the scheduler places both") + f"; input queue depth {counts['input_depth']}"
        print(f"estimation nodes composed (EventsExecutor), hardware_bridge on the loopback fake in its own process, "
              f"{counts['duration_s']:.0f} s; {where}")
        print(f"bridge delivered link_states at {counts['input_rate_hz']:.1f} Hz")
        print(f"{'node':>11} {'callbacks':>9} {'out Hz':>8} {'stale':>6} {'cb p50 us':>9} {'cb p99 us':>9} "
              f"{'CPU %':>6}")
        for r in counts["nodes"]:
            print(f"{r['node']:>11} {r['callbacks']:9d} {r['output_rate_hz']:8.1f} {r['stale_share']:6.1%} "
                  f"{r['callback_us']['p50']:9.1f} {r['callback_us']['p99']:9.1f} {r['cpu_share_percent']:6.1f}")
        print(f"whole estimation process CPU: {counts['process_cpu_percent']:.1f} % of one core "
              "(callbacks plus executor, DDS and message (de)serialisation)")
    return 0


def _proc_cpu_seconds(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _published(stdout: str) -> dict:
    """The synthetic publisher's result line: topic counts, cpu_s, wall_s."""
    out = {}
    for kv in stdout.split():
        k, _, v = kv.partition("=")
        out[k] = float(v) if "." in v else int(v)
    return out


def cmd_recorder(args) -> int:
    """The recorder at 4 topics x 1 kHz: as its own process over DDS, against a subscriber that
    only counts (baseline), and composed with the publisher (in-process delivery), against
    the same publisher with nobody recording (baseline); bytes/s and CPU per message."""
    import shutil
    import signal
    import subprocess
    import tempfile
    import textwrap

    from .synthetic_publisher import TOPICS

    counter = textwrap.dedent("""
        import sys, rclpy
        from rclpy.signals import SignalHandlerOptions
        from ebert_control.nodes.spinning import ShutdownFlag, make_executor, spin_until_shutdown
        from ebert_control.nodes.recorder import RECORD_QOS, message_class
        from ebert_control.recording.bag import STACK_TOPICS
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        flag = ShutdownFlag()
        node = rclpy.create_node("count_only")
        n = [0]
        for t in ["motor_states", "link_states", "mode_projection", "control_signal"]:
            node.create_subscription(message_class(STACK_TOPICS[t]), t, lambda d: n.__setitem__(0, n[0] + 1),
                                     RECORD_QOS, raw=True)
        ex = make_executor("events"); ex.add_node(node)
        spin_until_shutdown(ex, flag)
        print(n[0], file=sys.stderr)
    """)
    publisher = [sys.executable, "-m", "ebert_emulation.bench.synthetic_publisher", str(args.duration)]
    tmp = tempfile.mkdtemp(prefix="ebert-bench-rec-")
    results = {}

    def bag_bytes(bag):
        return sum(f.stat().st_size for f in Path(bag).glob("*"))

    try:
        for name, cmd in (("count_only", [sys.executable, "-c", counter]),
                          ("recorder", [sys.executable, "-m", "ebert_control.nodes.recorder", "--ros-args", "-p",
                                        f"output:={tmp}/bag", "-p", f"topics:=[{','.join(TOPICS)}]"])):
            proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
            time.sleep(2.0)
            c0, w0 = _proc_cpu_seconds(proc.pid), time.perf_counter()
            pub = subprocess.run(publisher, capture_output=True, text=True, timeout=args.duration + 120)
            c1, w1 = _proc_cpu_seconds(proc.pid), time.perf_counter()
            proc.send_signal(signal.SIGINT)
            err = proc.communicate(timeout=60)[1]
            published = sum(_published(pub.stdout)[t] for t in TOPICS)
            results[name] = {"cpu_percent": 100.0 * (c1 - c0) / (w1 - w0), "cpu_s": c1 - c0, "published": published,
                             "stderr": err[-300:]}
        rec = results["recorder"]
        rec["bag_bytes"] = bag_bytes(Path(tmp, "bag"))
        # in-process: the publisher with the recorder composed, then alone (in-process delivery on)
        for name, extra in (("in_process_publisher_alone", ["--intra"]),
                            ("in_process_recorder", ["--record", f"{tmp}/bag_ip"])):
            pub = subprocess.run(publisher + extra, capture_output=True, text=True, timeout=args.duration + 120)
            if pub.returncode != 0:
                raise RuntimeError(f"{name}: {pub.stderr[-500:]}")
            r = _published(pub.stdout)
            results[name] = {"cpu_s": r["cpu_s"], "wall_s": r["wall_s"],
                             "cpu_percent": 100.0 * r["cpu_s"] / r["wall_s"], "published": sum(r[t] for t in TOPICS)}
        ip = results["in_process_recorder"]
        ip["bag_bytes"] = bag_bytes(Path(tmp, "bag_ip"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rec, base = results["recorder"], results["count_only"]
    ip, ip_base = results["in_process_recorder"], results["in_process_publisher_alone"]
    summary = {
        "dds_recorder": {"bytes_per_s": rec["bag_bytes"] / args.duration,
                         "messages_per_s": rec["published"] / args.duration,
                         "cpu_us_per_message": 1e6 * rec["cpu_s"] / max(rec["published"], 1),
                         "cpu_us_per_message_over_count_only": 1e6 * (rec["cpu_s"] - base["cpu_s"])
                         / max(rec["published"], 1),
                         "cpu_ratio_over_count_only": rec["cpu_percent"] / max(base["cpu_percent"], 1e-6)},
        "in_process_recorder": {"bytes_per_s": ip["bag_bytes"] / ip["wall_s"],
                                "messages_per_s": ip["published"] / ip["wall_s"],
                                "cpu_us_per_message": 1e6 * (ip["cpu_s"] - ip_base["cpu_s"] * ip["wall_s"]
                                                             / ip_base["wall_s"]) / max(ip["published"], 1)},
    }
    if args.json:
        print_json({"runs": results, **summary})
        return 0
    d, i = summary["dds_recorder"], summary["in_process_recorder"]
    print(f"4 topics at 1 kHz for {args.duration:.0f} s ({rec['published']} messages over DDS, "
          f"{ip['published']} in-process)")
    print(f"  over DDS, a subscriber that only counts (baseline): {base['cpu_percent']:5.1f} % CPU")
    print(f"  over DDS, the recorder process:                     {rec['cpu_percent']:5.1f} % CPU "
          f"({d['cpu_ratio_over_count_only']:.2f}x the baseline), {d['cpu_us_per_message']:.1f} us CPU per message "
          f"({d['cpu_us_per_message_over_count_only']:.1f} above the baseline), "
          f"{d['messages_per_s']:.0f} msg/s, {d['bytes_per_s'] / 1e6:.2f} MB/s")
    print(f"  in-process, the publisher alone (baseline):         {ip_base['cpu_percent']:5.1f} % CPU")
    print(f"  in-process, the publisher with the recorder:        {ip['cpu_percent']:5.1f} % CPU: the recorder "
          f"{i['cpu_us_per_message']:.1f} us CPU per message, {i['messages_per_s']:.0f} msg/s, "
          f"{i['bytes_per_s'] / 1e6:.2f} MB/s")
    return 0


# composed_foxglove's viewer: subscribes to every channel the foxglove node advertises and
# reads what arrives (the websockets package, foxglove.sdk.v1) until killed
FOXGLOVE_VIEWER = """
import asyncio, json, sys
from websockets.asyncio.client import connect
async def main(port):
    async with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        while True:
            frame = await ws.recv()
            if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                chs = json.loads(frame)["channels"]
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": i + 1, "channelId": c["id"]} for i, c in enumerate(chs)]}))
asyncio.run(main(int(sys.argv[1])))
"""


def _loop_setup(name: str, duration: float) -> dict:
    """bridge -> sea_torque -> imu_fusion -> tau_z -> controller -> bridge on the loopback fake.

    name: composed (one process, EventsExecutor, in-process delivery), composed_recording (the
    same with the in-process recorder writing every topic to disk), composed_dds (composed
    with every message over DDS), processes (each node its own process, EventsExecutor),
    baseline (one process, stock SingleThreadedExecutor, every message over DDS),
    composed_ethercat (composed, the bridge on transport ethercat through pysoem/SOEM to the
    emulated segment: 12 slaves in their own process on a veth pair in a network namespace;
    this process's CPU is then what the robot's would be, less the emulated board's pty)."""
    import resource
    import shutil
    import subprocess
    import tempfile

    from rclpy.parameter import Parameter

    from ebert_control.bringup.graph import Graph, chain_specs, in_process
    from ebert_control.realtime import freeze_heap

    recording = tempfile.mkdtemp(prefix="ebert-bench-loop-") if name == "composed_recording" else None
    viewer = None
    overrides = {"recorder": {"output": f"{recording}/bag"}} if recording else {}
    segment = None
    if name == "composed_ethercat":
        from ebert_control import config
        from ebert_emulation.drives.ecat_segment import EmulatedSegment

        segment = EmulatedSegment()
        segment.__enter__()
        tmp = Path(tempfile.mkdtemp(prefix="ebert-bench-ecat-"))
        overrides["hardware_bridge"] = {"bridge_config": str(segment.write_bridge_yaml(config.load("bridge"),
                                                                                         tmp / "bridge.yaml"))}
    specs = chain_specs(mode=3, posture="standing", profile="sim",
                        extra=("recorder",) if recording else (), overrides=overrides)
    if name == "composed_foxglove":
        from ebert_control.bringup.graph import NodeSpec
        from ebert_control.nodes.foxglove_bridge import FoxgloveNode

        specs.append(NodeSpec("foxglove", {"port": 0}, factory=FoxgloveNode))
    if name in ("composed", "composed_recording", "composed_ethercat", "composed_foxglove"):
        in_process(specs)          # the baseline is stock rclpy: every message over DDS
    executor = "single" if name == "baseline" else "events"
    separate = name == "processes"
    graph = Graph(specs[:1] if separate else specs, executor=executor, processes=specs[1:] if separate else (),
                  process_stderr=subprocess.DEVNULL)
    timer = None
    try:
        graph.build()
        bridge, nodes = graph.nodes[0], graph.nodes[1:]
        procs = graph.processes
        if name in ("composed", "composed_ethercat", "composed_foxglove"):
            from .timing import PartTimer

            timer = PartTimer()
            timer.instrument(bridge, "bridge", 1e9 / bridge.settings.rate_hz)
            for n, s in zip(nodes, specs[1:], strict=True):
                if s.name in PartTimer.PARTS:
                    timer.instrument(n, s.name)
        if name == "composed_foxglove":       # a viewer subscribed to every channel, in its own process
            viewer = subprocess.Popen([sys.executable, "-c", FOXGLOVE_VIEWER, str(graph.node("foxglove").port)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        freeze_heap()
        spin = graph.spin_for
        spin(3.0 if name == "processes" else 1.0)
        ok, why = bridge.enable()
        if not ok:
            raise RuntimeError(f"{name}: bridge did not enable: {why}")
        spin(0.5)
        controller = next((n for n in nodes if n.get_name() == "controller"), None)
        if controller is not None:
            controller.set_parameters([Parameter("operating_mode", value="excite")])
        spin(1.0)
        bridge.loop_cycles = bridge.loop_fresh = 0
        bridge.loop_latency.clear()
        if timer is not None:
            timer.reset()
        cpu0 = {"bridge" + ("" if name == "processes" else "+graph"): resource.getrusage(resource.RUSAGE_SELF)}
        pcpu0 = {n: _proc_cpu_seconds(p.pid) for n, p in procs}
        w0 = time.perf_counter()
        spin(duration)
        wall = time.perf_counter() - w0
        ru = resource.getrusage(resource.RUSAGE_SELF)
        r0 = next(iter(cpu0.values()))
        cpu = {next(iter(cpu0)): 100.0 * ((ru.ru_utime + ru.ru_stime) - (r0.ru_utime + r0.ru_stime)) / wall}
        for n, p in procs:
            cpu[n] = 100.0 * (_proc_cpu_seconds(p.pid) - pcpu0[n]) / wall
        lat = bridge.loop_latency.values() * 1e6
        recorded = {}
        if recording:
            rec = graph.node("recorder")
            graph.close_node("recorder")        # the last chunk, summary and metadata.yaml
            recorded = {"recorded_messages": sum(rec.bag.counts.values()),
                        "bag_bytes": sum(f.stat().st_size for f in Path(recording, "bag").glob("*")),
                        "recorder_failed": rec.bag.failed}
        cycles = max(bridge.loop_cycles, 1)
        out = {"name": name, "executor": executor, "cycles": int(bridge.loop_cycles), **recorded,
               "cycles_per_s": bridge.loop_cycles / wall,
               "fresh_command_ratio": bridge.loop_fresh / cycles,
               "latency_us": {"p50": float(np.percentile(lat, 50)) if len(lat) else None,
                              "p99": float(np.percentile(lat, 99)) if len(lat) else None,
                              "max": float(lat.max()) if len(lat) else None},
               "cpu_percent": cpu, "bridge_mode": bridge.bridge.state.value}
        if timer is not None:
            process_us = ((ru.ru_utime + ru.ru_stime) - (r0.ru_utime + r0.ru_stime)) * 1e6 / cycles
            by_part = {k: v / 1e3 / cycles for k, v in timer.ns.items()}
            # the rest: executor, the nodes' other timers, DDS and rclpy's threads
            out.update(cpu_us_per_cycle=process_us, cpu_us_per_cycle_by_part=by_part,
                       cpu_us_per_cycle_other=process_us - sum(by_part.values()))
        return out
    finally:
        if viewer is not None:
            viewer.kill()
            viewer.wait()
        if timer is not None:
            timer.restore()
        graph.close()
        if recording:
            shutil.rmtree(recording, ignore_errors=True)
        if segment is not None:
            segment.close()
            shutil.rmtree(tmp, ignore_errors=True)


class HostShare:
    """The host's CPU over an interval, from /proc/stat: steal (time the hypervisor gave this
    VM's CPUs to others), busy (user + system of every process) and idle, in % of all CPUs."""

    def __init__(self):
        self._start = self._read()

    @staticmethod
    def _read():
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        # user nice system idle iowait irq softirq steal ...
        return {"busy": v[0] + v[1] + v[2] + v[5] + v[6], "idle": v[3] + v[4], "steal": v[7] if len(v) > 7 else 0}

    def shares(self) -> dict | None:
        end = self._read()
        if self._start is None or end is None:
            return None
        d = {k: end[k] - self._start[k] for k in end}
        total = sum(d.values()) or 1
        return {f"{k}_percent": 100.0 * v / total for k, v in d.items()} | {"load_average": list(os.getloadavg())}


def host_text(h: dict | None) -> str:
    if not h:
        return "host CPU shares unknown (no /proc/stat)"
    la = "/".join(f"{x:.1f}" for x in h["load_average"])
    return (f"host during the run: steal {h['steal_percent']:.1f} %, busy {h['busy_percent']:.1f} %, "
            f"idle {h['idle_percent']:.1f} % of all CPUs; load average {la}")


def _rss_mb() -> float:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


# The machine's own jitter, as a baseline for the soak: a bare 1 kHz loop (absolute deadlines,
# time.sleep, nothing else) in its own process reports, per minute, its largest gap between
# two wake-ups and how many exceeded 5 ms. A gap it sees is the scheduler's, not the stack's.
TICKS = """
import json, sys, time
minutes = int(sys.argv[1])
period = 0.001
for m in range(minutes):
    end = time.monotonic() + 60.0
    last = nxt = time.monotonic()
    worst, over = 0.0, 0
    while last < end:
        nxt += period
        delay = nxt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            nxt = time.monotonic()          # late: start again from now, as a timer does
        now = time.monotonic()
        gap, last = now - last, now
        worst = max(worst, gap)
        over += gap > 0.005
    print(json.dumps({"minute": m + 1, "max_gap_ms": worst * 1e3, "gaps_over_5ms": over}), flush=True)
"""


def cmd_soak(args) -> int:
    """The composed graph on the fake for N minutes: memory, command gaps, missed cycles."""
    import json
    import subprocess

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ebert_control.bringup.graph import Graph, chain_specs, in_process
    from ebert_control.realtime import freeze_heap

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    graph = Graph(in_process(chain_specs(mode=3)))
    minutes = []
    ticks = None
    try:
        graph.build()
        bridge = graph.node("hardware_bridge")
        freeze_heap()
        spin = graph.spin_for
        spin(1.0)
        bridge.enable()
        spin(0.5)
        graph.node("controller").set_parameters([Parameter("operating_mode", value="excite")])
        spin(args.warmup)
        rss_start = _rss_mb()
        bridge.max_command_gap = 0.0
        bridge.command_gaps_over_5ms = 0
        ticks = subprocess.Popen([sys.executable, "-c", TICKS, str(args.minutes)], stdout=subprocess.PIPE, text=True)
        for m in range(args.minutes):
            c0, t0 = bridge.loop_cycles, time.perf_counter()
            spin(60.0)
            rate = (bridge.loop_cycles - c0) / (time.perf_counter() - t0)
            tick = json.loads(ticks.stdout.readline() or "{}")
            minutes.append({"minute": m + 1, "rss_mb": _rss_mb(), "cycles_missed": max(0.0, 60.0 * (1000.0 - rate)),
                            "max_command_gap_ms": bridge.max_command_gap * 1e3,
                            "command_gaps_over_5ms": bridge.command_gaps_over_5ms,
                            "bare_loop_max_gap_ms": tick.get("max_gap_ms"),
                            "bare_loop_gaps_over_5ms": tick.get("gaps_over_5ms")})
            print(f"  minute {m + 1}: RSS {minutes[-1]['rss_mb']:.1f} MB, "
                  f"cycles missed {minutes[-1]['cycles_missed']:.0f}, "
                  f"largest command gap so far {bridge.max_command_gap * 1e3:.1f} ms "
                  f"({bridge.command_gaps_over_5ms} over 5 ms); bare loop this minute: largest gap "
                  f"{tick.get('max_gap_ms', float('nan')):.1f} ms, {tick.get('gaps_over_5ms')} over 5 ms",
                  file=sys.stderr)
        ticks.wait(timeout=120)
        rss_end = _rss_mb()
    finally:
        if ticks is not None and ticks.poll() is None:
            ticks.kill()
        graph.close()
        rclpy.shutdown()
    bare = [m["bare_loop_max_gap_ms"] for m in minutes if m["bare_loop_max_gap_ms"] is not None]
    record = {"rss_start_mb": rss_start, "rss_end_mb": rss_end,
              "rss_growth_percent": 100.0 * (rss_end - rss_start) / rss_start,
              "max_command_gap_ms": bridge.max_command_gap * 1e3,
              "command_gaps_over_5ms": bridge.command_gaps_over_5ms,
              "bare_loop_max_gap_ms": max(bare) if bare else None,
              "bare_loop_gaps_over_5ms": sum(m["bare_loop_gaps_over_5ms"] or 0 for m in minutes), "minutes": minutes}
    if args.json:
        print_json(record)
    else:
        print(f"soak, composed graph on the loopback fake, {args.minutes} min after {args.warmup:.0f} s warm-up")
        print(f"  resident memory {rss_start:.1f} -> {rss_end:.1f} MB ({record['rss_growth_percent']:+.1f} %)")
        print(f"  largest gap between two commands {record['max_command_gap_ms']:.1f} ms, "
              f"{record['command_gaps_over_5ms']} gaps over 5 ms")
        if bare:
            print(f"  baseline, a bare 1 kHz sleep loop in another process in the same minutes: largest gap "
                  f"{record['bare_loop_max_gap_ms']:.1f} ms, {record['bare_loop_gaps_over_5ms']} gaps over 5 ms")
        print("  cycles missed per minute " + ", ".join(f"{m['cycles_missed']:.0f}" for m in minutes))
    return 0


def cmd_loop(args) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    if args.transport not in ("loopback", "ethercat"):
        print(f"ebert-bench loop: --transport {args.transport!r}: loopback or ethercat", file=sys.stderr)
        return 2
    names = ["composed", "composed_recording", "processes", "baseline"] + \
        (["composed_dds"] if args.composed_over_dds else []) + \
        (["composed_ethercat"] if args.transport == "ethercat" else [])
    if args.setups:
        wanted = args.setups.split(",")
        known = {"composed_dds", "composed_ethercat", "composed_foxglove"}
        unknown = sorted(set(wanted) - set(names) - known)
        if unknown:
            print(f"ebert-bench loop: --setups: unknown setup(s) {', '.join(unknown)} "
                  f"(composed, composed_recording, processes, baseline, composed_dds, composed_ethercat, "
                  f"composed_foxglove)",
                  file=sys.stderr)
            return 2
        names = [n for n in names + sorted(known - set(names)) if n in wanted]
    if "composed_ethercat" in names:
        from ebert_emulation.drives.ecat_segment import unavailable_reason

        why = unavailable_reason()
        if why:
            print(f"ebert-bench loop: composed_ethercat: the emulated segment is unavailable: {why}", file=sys.stderr)
            return 2
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    host = HostShare()
    try:
        setups = [_loop_setup(n, args.duration) for n in names]
    finally:
        rclpy.shutdown()
    record = {"setups": setups, "host": host.shares()}
    if args.json:
        print_json(record)
        return 0
    print(f"closed loop bridge -> sea_torque -> imu_fusion -> tau_z -> controller -> bridge, loopback fake "
          f"(composed_ethercat: emulated EtherCAT segment in another process), {args.duration:.0f} s each")
    print(f"{'setup':>18} {'cycles':>7} {'per s':>7} {'fresh':>7} {'lat p50':>8} {'p99':>8} {'max':>8}  CPU %")
    def f(v):
        return "   -" if v is None else f"{v:8.0f}"

    for s in setups:
        la = s["latency_us"]
        print(f"{s['name']:>18} {s['cycles']:7d} {s['cycles_per_s']:7.1f} {s['fresh_command_ratio']:7.1%} "
              f"{f(la['p50'])} {f(la['p99'])} {f(la['max'])}  " +
              ", ".join(f"{k} {v:.0f}" for k, v in s["cpu_percent"].items()))
    print(f"  {host_text(record['host'])}")
    for s in setups:
        if "cpu_us_per_cycle" in s:
            print(f"  {s['name']}: {s['cpu_us_per_cycle']:.0f} us CPU per cycle: " +
                  ", ".join(f"{k} {v:.0f}" for k, v in s["cpu_us_per_cycle_by_part"].items()) +
                  f", other (executor, timers, DDS threads) {s['cpu_us_per_cycle_other']:.0f}")
    by = {s["name"]: s for s in setups}
    base = by["baseline"]["latency_us"]["p99"] if "baseline" in by else None
    for s in setups:
        p99 = s["latency_us"]["p99"]
        if p99 and base and s["name"] != "baseline":
            print(f"  {s['name']}: p99 latency {base / p99:.1f}x better than the stock-executor baseline")
    if not {"composed", "composed_recording"} <= set(by):
        return 0
    c, r = by["composed"], by["composed_recording"]
    cpu_c, cpu_r = next(iter(c["cpu_percent"].values())), next(iter(r["cpu_percent"].values()))
    print(f"  composed_recording: the in-process recorder wrote {r.get('recorded_messages', 0)} messages, "
          f"{r.get('bag_bytes', 0) / 1e6:.1f} MB ({r.get('bag_bytes', 0) / 1e6 / args.duration:.2f} MB/s)"
          + (f", stopped early: {r['recorder_failed']}" if r.get("recorder_failed") else ""))
    # per cycle too: on a loaded machine the two setups do not run the same number of cycles
    per_c = 1e4 * cpu_c / max(c["cycles_per_s"], 1e-6)
    per_r = 1e4 * cpu_r / max(r["cycles_per_s"], 1e-6)
    print(f"  composed_recording against composed: {r['fresh_command_ratio']:.2%} fresh (target >= 99.9 %), "
          f"p99 {r['latency_us']['p99'] or 0:.0f} us (target < 1000), CPU {cpu_r:.0f} % against {cpu_c:.0f} % "
          f"({100.0 * (cpu_r / max(cpu_c, 1e-6) - 1):+.1f} %, target within 15 %); CPU per cycle {per_r:.0f} us "
          f"against {per_c:.0f} us ({100.0 * (per_r / max(per_c, 1e-6) - 1):+.1f} %)")
    return 0


def cmd_ethercat_faults(args) -> int:
    """EtherCAT faults through pysoem/SOEM on the emulated segment: cause named, times to the
    bridge's safe state; the bridge process killed: the slaves' watchdog and the drives' quick stop."""
    from ebert_emulation.drives.ecat_segment import unavailable_reason

    from .ecat_faults import run_all

    why = unavailable_reason()
    if why:
        print(f"ebert-bench ethercat-faults: the emulated segment is unavailable: {why}", file=sys.stderr)
        return 2
    runs = run_all()
    for r in runs:
        r.pop("events", None)
    if args.json:
        print_json({"faults": runs})
        return 0
    print("EtherCAT faults, pysoem/SOEM against the emulated segment (12 slaves in another process)")
    for r in runs:
        if r["fault"] == "bridge_killed":
            print(f"  {r['fault']:>30}: SM watchdog ({r['watchdog_ms']:.0f} ms) expired after "
                  f"{min(r['ms_to_watchdog_expiry']):.0f}-{max(r['ms_to_watchdog_expiry']):.0f} ms, quick stop "
                  f"{min(r['ms_to_quick_stop']):.0f}-{max(r['ms_to_quick_stop']):.0f} ms, 12 drives disabled after "
                  f"{max(r['ms_to_disabled']):.0f} ms")
        else:
            print(f"  {r['fault']:>30}: safe hold after {r['ms_to_safe_hold']:5.0f} ms, {r['bridge_mode']} after "
                  f"{r['ms_to_disabled']:5.0f} ms; cause: {r['cause']}"
                  + (f"; {r['bridge_error']}" if r.get("bridge_error") else ""))
    return 0


def cmd_cycle_cost(args) -> int:
    """The composed chain's cycle work: instructions per cycle (callgrind) and thread CPU per
    cycle, each against a reference workload in the same run (bench/cycle_cost.py says how)."""
    from . import cycle_cost

    if args.transport not in cycle_cost.TRANSPORTS:
        print(f"ebert-bench cycle-cost: --transport {args.transport}: one of {', '.join(cycle_cost.TRANSPORTS)}",
              file=sys.stderr)
        return 2
    why = cycle_cost.unavailable(args.transport)
    if why:
        print(f"ebert-bench cycle-cost: transport {args.transport} unavailable here: {why}", file=sys.stderr)
        return 2
    host = HostShare()
    record = cycle_cost.measure(args.transport, args.cycles, args.warmup, args.blocks,
                                callgrind=not args.no_callgrind)
    record["host"] = host.shares()
    if args.json:
        print_json(record)
    else:
        cycle_cost.print_record(record)
        print(f"  {host_text(record['host'])}")
    return 1 if cycle_cost.problems(record) else 0


def cmd_sim(args) -> int:
    """Headless simulation speed (controller in the loop, one core) and the optimisation's wall time."""
    import tempfile

    from ebert_control.robot import default
    from ebert_control.sim import experiments
    from ebert_control.sim import optimise as opt
    from ebert_control.sim.simulator import Simulation

    robot = default()
    rec = {"seconds": args.seconds}
    # physics alone: the ceiling for any controller in the loop
    sim = Simulation(robot, "standing", feet="pinned")
    w0 = time.perf_counter()
    for _ in range(int(args.seconds / sim.dt)):
        sim.step()
    rec["physics_only_x"] = args.seconds / (time.perf_counter() - w0)
    # the default step, and the 0.2 ms step as the baseline
    speeds = {dt: experiments.excite(robot, 3, seconds=args.seconds, physics_dt=dt)["realtime_factor"]
              for dt in (1e-3, 2e-4)}
    rec["excite_x"], rec["excite_baseline_0p2ms_x"] = speeds[1e-3], speeds[2e-4]
    rec["step_x"] = experiments.step(robot, 3, excite_seconds=args.seconds / 4,
                                     step_seconds=args.seconds * 3 / 4)["realtime_factor"]
    if args.trials:
        with tempfile.TemporaryDirectory() as tmp:
            base_trials = max(2, args.trials // 10)
            one = opt.optimise(3, base_trials, opt.default_storage(Path(tmp) / "one"), workers=1, progress=False)
            many = opt.optimise(3, args.trials, opt.default_storage(Path(tmp) / "many"), workers=args.workers,
                                progress=False)
        rec["optimise"] = {"trials": args.trials, "workers": args.workers, "wall_s": many["wall_s"],
                           "baseline_trials": base_trials, "baseline_wall_s": one["wall_s"],
                           "speedup_vs_one_worker": (one["wall_s"] / base_trials) / (many["wall_s"] / args.trials)}
    if args.json:
        print_json(rec)
        return 0
    print(f"headless simulation, one core, {args.seconds:g} s of simulated time per run")
    print(f"  physics only (1 ms step)                    {rec['physics_only_x']:6.1f}x real time")
    print(f"  excite mode 3, controller in the loop       {rec['excite_x']:6.1f}x real time (target 20x)")
    print(f"  same with the 0.2 ms physics step (baseline) {rec['excite_baseline_0p2ms_x']:5.1f}x  "
          f"-> {rec['excite_x'] / rec['excite_baseline_0p2ms_x']:.1f}x faster")
    print(f"  step mode 3, free feet                      {rec['step_x']:6.1f}x real time")
    if args.trials:
        o = rec["optimise"]
        print(f"  optimisation: {o['trials']} trials on {o['workers']} workers {o['wall_s']:.0f} s "
              f"({o['wall_s'] / o['trials']:.2f} s/trial); "
              f"one worker {o['baseline_wall_s'] / o['baseline_trials']:.2f} s/trial "
              f"-> {o['speedup_vs_one_worker']:.2f}x")
    return 0


def cmd_faults(args) -> int:
    """Each fault injected into the running bridge on the loopback fake, and what happened."""
    from .faults import FAULTS, run_faults

    names = args.only.split(",") if args.only else FAULTS
    try:
        results = run_faults(names)
    except ValueError as exc:
        print(f"ebert-bench faults: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print_json({"faults": results})
        return 0
    print("faults injected into the running hardware_bridge (loopback fake); what each must lead to: "
          "test/test_fault_bench.py")
    print(f"  {'fault':30s} {'detected':>9s} {'cycles':>6s} {'disabled':>8s} {'motion':>8s}  end")
    for r in results:
        det = "-" if r["detected_ms"] is None else f"{r['detected_ms']:.1f} ms"
        cyc = "-" if r["detected_cycles"] is None else str(r["detected_cycles"])
        print(f"  {r['name']:30s} {det:>9s} {cyc:>6s} {str(r['drives_disabled']):>8s} "
              f"{r['uncommanded_motion_rad']:8.1e}  {r['end_mode']}: {r['cause']}")
    return 0


# subcommand -> (function, help, {option: (type, default, help)})
def cmd_can_wire(args) -> int:
    """The emulated drives in their own process behind the pty CAN wires (can.emulator:
    process): per cycle the master sends its 16 frames (4 SYNC, 12 RPDO1) and waits for the 12
    TPDO1; the round trip of the 28 frames against the 1 ms period; the in-process virtual bus
    (the default) in the same run as the baseline."""
    from ebert_control import config
    from ebert_control.robot import default
    from ebert_emulation.loopback import make_loopback

    robot = default()
    theta0 = robot.theta0("standing")
    runs = {}
    for where in ("in_process", "process"):
        settings = config.with_values(config.load("bridge"), {"can.emulator": where})
        lb = make_loopback(robot, settings, "rigid")
        try:
            m = lb.transport
            m.feedback_timeout = 0.02
            if where == "in_process":
                lb.emulator.board = None            # nobody reads the board here: do not fill its pty
            cws = np.zeros(N_JOINTS, dtype=np.int64)
            rtt, lost = [], 0
            next_t = time.perf_counter()
            for _ in range(args.cycles):
                t0 = time.perf_counter()
                fb = m.exchange(theta0, cws)
                rtt.append(time.perf_counter() - t0)
                lost += int(fb.lost_frames)
                next_t += 0.001
                time.sleep(max(0.0, next_t - time.perf_counter()))
        finally:
            lb.close()
        r = np.array(rtt[50:]) * 1e3
        runs[where] = {"cycles": len(r), "round_trip_ms": {"p50": float(np.percentile(r, 50)),
                                                           "p99": float(np.percentile(r, 99)), "max": float(r.max())},
                       "within_period": float(np.mean(r < 1.0)), "tpdo1_lost": lost}
    if args.json:
        print_json(runs)
        return 0
    print(f"28 frames a cycle (4 SYNC, 12 RPDO1 out, 12 TPDO1 back), {args.cycles} cycles at 1 kHz")
    print(f"{'emulated drives':>16} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'< 1 ms':>7} {'TPDO1 lost':>10}")
    for where, r in runs.items():
        q = r["round_trip_ms"]
        print(f"{where:>16} {q['p50']:7.3f} {q['p99']:7.3f} {q['max']:7.2f} {r['within_period']:7.1%} "
              f"{r['tpdo1_lost']:10d}")
    return 0



SUBCOMMANDS = {
    "modes": (cmd_modes, "time of the linear analysis and of a 6-mode NNM run",
              {"--energies": (int, 20, "energy levels per mode"), "--workers": (int, 2, "processes")}),
    "bridge": (cmd_bridge, "hardware_bridge rate, jitter and frame loss on the loopback fake",
               {"--duration": (float, 60.0, "seconds per executor")}),
    "estimation": (cmd_estimation, "sea_torque, imu_fusion, tau_z callback times and CPU share",
                   {"--duration": (float, 30.0, "seconds")}),
    "recorder": (cmd_recorder, "recorder bytes/s and CPU per message at 4 x 1 kHz, over DDS and in-process",
                 {"--duration": (float, 20.0, "seconds")}),
    "loop": (cmd_loop,
             "the closed 1 kHz loop: composed, composed with the recorder, processes, stock-executor baseline",
             {"--duration": (float, 60.0, "seconds per setup"),
              "--composed-over-dds": (bool, False, "also run the composed graph without in-process delivery "
                                                   "(setup composed_dds)"),
              "--setups": (str, "", "only these setups, comma-separated (default: all)"),
              "--transport": (str, "loopback", "ethercat: also the composed graph on the emulated EtherCAT segment "
                                               "(setup composed_ethercat; root)")}),
    "ethercat-faults": (cmd_ethercat_faults,
                        "EtherCAT faults on the emulated segment: cause and time to the safe state", {}),
    "can-wire": (cmd_can_wire, "the 28 frames of a cycle over the pty CAN wires to the drives' own process",
                 {"--cycles": (int, 3000, "cycles")}),
    "cycle-cost": (cmd_cycle_cost, "the composed chain's work per cycle: instructions (callgrind) and CPU, "
                                   "each against a reference workload in the same run",
                   {"--transport": (str, "loopback", "loopback (emulated drives and board in the process), can "
                                                     "(the drives' own process over pty CAN wires) or ethercat "
                                                     "(SOEM to the emulated segment; root)"),
                    "--cycles": (int, 500, "measured cycles (per pass)"), "--warmup": (int, 200, "cycles before"),
                    "--blocks": (int, 20, "timed blocks, each beside a reference run"),
                    "--no-callgrind": (bool, False, "thread CPU only (no valgrind run)")}),
    "sim": (cmd_sim, "headless simulation speed and a 150-trial optimisation's wall time",
            {"--seconds": (float, 20.0, "simulated seconds per speed run"),
             "--trials": (int, 150, "optimisation trials (0: skip)"), "--workers": (int, 2, "optimisation workers")}),
    "faults": (cmd_faults, "each fault injected into the running bridge on the loopback fake, and what happened",
               {"--only": (str, "", "comma-separated fault names (default: all)")}),
    "soak": (cmd_soak, "the composed graph for N minutes: memory, command gaps, missed cycles",
             {"--minutes": (int, 30, "minutes"), "--warmup": (float, 30.0, "seconds before the first sample")}),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ebert-bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    for name, (func, text, options) in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=text)
        for opt, (kind, default, helptext) in options.items():
            if kind is bool:
                sp.add_argument(opt, action="store_true", help=helptext)
            else:
                sp.add_argument(opt, type=kind, default=default, help=helptext)
        sp.add_argument("--json", action="store_true", help="print the record as JSON on stdout")
        sp.set_defaults(func=func)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
