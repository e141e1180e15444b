"""ebert-up: the venv-native launcher (launch/launch_ros are not installable from PyPI).

Starts the same graph as ebert_bringup's launch files, from the same YAML:
  ebert-up                      composed: every node in this process on the EventsExecutor
  ebert-up --processes          one process per node (each on its EventsExecutor)
Options: --mode, --posture, --profile, --transport, --plant, --controller-config FILE,
--cmd-vel MPS (the gait node drives at that forward speed), --excite S (excite for S
seconds, then stop), --duration S (exit after S seconds), --emulated-segment (with --transport
ethercat: the EtherCAT drives emulated in another process on a veth pair in a network namespace
of their own, deleted at exit). On the loopback fake and the emulated segment the drives are
enabled at start; with a real transport (can, ethercat) only with --enable, otherwise they stay
disabled until `ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger`, as with the
launch files. --foxglove [PORT] serves the graph's topics live to Foxglove (WebSocket, bound
to --foxglove-host, 127.0.0.1 by default; nodes/foxglove_bridge.py). Ctrl-C / SIGTERM:
controller to hold, drives disabled, every process stopped.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..bringup.graph import GENERATED_INPUT_NODES, NODES, Graph, NodeBuildError, chain_specs, in_process
from ..errors import EXIT_INTERRUPTED, EXIT_INVALID, UsageError, check_output_file, check_range, one_line
from ..params import choices

SEGMENTS = "ebert_control.segments"   # entry points: emulated segments by transport (ebert_emulation)


def _client_calls(node, ex, flag):
    """Helpers that talk to the graph through ROS only (same in both modes)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    def wait(future, timeout=10.0):
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end and not flag.set:
            ex.spin_once(timeout_sec=0.01)
        return future.result() if future.done() else None

    def trigger(name):
        cli = node.create_client(Trigger, name)
        end = time.monotonic() + 30
        while not cli.service_is_ready() and time.monotonic() < end and not flag.set:
            ex.spin_once(timeout_sec=0.05)
        return wait(cli.call_async(Trigger.Request()))

    def set_params(target, **params):
        cli = node.create_client(SetParameters, f"{target}/set_parameters")
        end = time.monotonic() + 30
        while not cli.service_is_ready() and time.monotonic() < end and not flag.set:
            ex.spin_once(timeout_sec=0.05)
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
        res = wait(cli.call_async(req))
        return res is not None and all(r.successful for r in res.results), res

    return trigger, set_params


def effective_transport(args) -> str:
    """--transport, else bridge.yaml's."""
    from .. import config

    return args.transport or config.load("bridge").transport


def enable_at_start(args, transport: str) -> bool:
    """Enable the drives at start: on the loopback fake and the emulated EtherCAT segment unless
    --no-enable; on real drives only with --enable (a robot must not move because a launcher started)."""
    fake = transport == "loopback" or getattr(args, "emulated_segment", False)
    return args.enable if args.enable is not None else fake


def start_emulated_segment(args, overrides: dict, transport: str):
    """--emulated-segment: a network namespace with a veth pair and the 12 emulated slaves on
    it in another process; the bridge gets a bridge.yaml pointing at them. None without it."""
    if not getattr(args, "emulated_segment", False):
        return None
    import tempfile
    from importlib.metadata import entry_points
    from pathlib import Path

    from .. import config

    if transport != "ethercat":
        raise UsageError("--emulated-segment needs --transport ethercat")
    found = {ep.name: ep for ep in entry_points(group=SEGMENTS)}
    if "ethercat" not in found:
        raise UsageError(f"--emulated-segment: no installed package provides an emulated EtherCAT segment "
                         f"(entry point group {SEGMENTS}; ebert_emulation has it)")
    segment_class = found["ethercat"].load()
    settings = config.load("bridge")
    try:
        seg = segment_class(plant=args.plant or settings.plant)
    except segment_class.Unavailable as exc:
        raise UsageError(str(exc)) from None
    try:
        seg.start()
        path = seg.write_bridge_yaml(settings, Path(tempfile.mkdtemp(prefix="ebert-ecat-")) / "bridge.yaml")
    except segment_class.Unavailable as exc:
        seg.close()
        raise UsageError(str(exc)) from None
    except BaseException:
        seg.close()
        raise
    overrides.setdefault("hardware_bridge", {})["bridge_config"] = str(path)
    print(f"ebert-up: emulated EtherCAT segment: 12 slaves on {seg.slave_if} in network namespace {seg.netns}, "
          f"the master on {seg.master_if}, sensor board on {seg.board_port}", file=sys.stderr)
    return seg


def _exit_status(graph) -> int | None:
    """A composed node's request to end the process (the bridge after an unrecoverable error)."""
    asked = graph.exit_status()
    if asked is None:
        return None
    print(f"ebert-up: {asked[0]} ended the run (status {asked[1]})", file=sys.stderr)
    return asked[1]


def run_graph(args) -> int:
    extra = ([] if args.no_state_publisher else ["state_publisher"]) + list(args.extra)
    if args.cmd_vel is not None:
        extra.append("gait")
        args.posture = "stepping"                    # the gaits are the stepping posture's
    overrides = {}
    if args.record:
        extra.append("recorder")
        overrides["recorder"] = {"output": str(args.record)}
    from ..schema import ConfigError

    try:
        transport = effective_transport(args)
        check_arguments(args, transport)
    except (ConfigError, UsageError) as exc:
        print(f"ebert-up: {one_line(exc)}", file=sys.stderr)
        return 2
    enable = enable_at_start(args, transport)
    if args.excite and not enable:
        print("ebert-up: --excite needs the drives enabled at start (--enable)", file=sys.stderr)
        return 2
    try:
        check_excite_plant(args)
    except UsageError as exc:
        print(f"ebert-up: {exc}", file=sys.stderr)
        return 2
    if args.transport:
        overrides["hardware_bridge"] = {"transport": args.transport}
    if args.controller_config:
        overrides["controller"] = {"controller_config": str(Path(args.controller_config).resolve())}
    if args.thread_priority:
        overrides.setdefault("hardware_bridge", {})["thread_priority"] = args.thread_priority
    from ..nodes.configuration import StartupError, checked_parameter_files

    try:        # a bad parameter file: exit 2 before anything starts
        checked_parameter_files([a for f in args.params_file for a in ("--ros-args", "--params-file", f)])
    except StartupError as exc:
        print(f"ebert-up: {exc}", file=sys.stderr)
        return 2
    try:
        segment = start_emulated_segment(args, overrides, transport)
    except (UsageError, ConfigError) as exc:
        print(f"ebert-up: emulated segment: {exc}", file=sys.stderr)
        return 2
    try:
        return _run_graph(args, extra, overrides, transport, enable)
    finally:
        if segment is not None:
            import shutil

            segment.close()
            shutil.rmtree(Path(overrides["hardware_bridge"]["bridge_config"]).parent, ignore_errors=True)


def _run_graph(args, extra, overrides, transport, enable) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ..nodes.configuration import StartupError, checked_parameter_files
    from ..nodes.spinning import ShutdownFlag
    from ..realtime import freeze_heap

    files = checked_parameter_files([a for f in args.params_file for a in ("--ros-args", "--params-file", f)])
    specs = chain_specs(args.mode, args.posture, args.profile, args.velocity_limit, args.plant,
                        extra=tuple(dict.fromkeys(extra)), overrides=overrides)
    for spec in specs:
        spec.params_files, spec.namespace = list(args.params_file), args.namespace
    if args.plant == "sim":
        # the bridge publishes /clock from the physics: everything else runs on it
        for spec in specs:
            if spec.name != "hardware_bridge":
                spec.params["use_sim_time"] = True
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    flag = ShutdownFlag()
    graph = Graph([] if args.processes else in_process(specs), executor=args.executor,
                  processes=specs if args.processes else (), files=files, flag=flag)
    stats: dict = {}
    try:
        try:
            graph.build()
        except NodeBuildError as exc:
            print(f"ebert-up: {exc}", file=sys.stderr)
            return 2                          # the nodes made so far are shut down
        if flag.set:                          # Ctrl-C while the nodes were being made
            print("ebert-up: interrupted during start-up", file=sys.stderr)
            return EXIT_INTERRUPTED
        try:
            live = start_foxglove(args, graph)
        except StartupError as exc:               # the port taken, the address not this machine's
            print(f"ebert-up: foxglove: {exc}", file=sys.stderr)
            return 2
        if not args.processes:
            freeze_heap()
        client = rclpy.create_node("ebert_up", namespace=args.namespace or None)
        graph.executor.add_node(client)
        try:
            status, ran = _drive(args, graph, client, flag, transport, enable, stats)
            if not ran:
                return status
        finally:
            if live is not None:
                graph.executor.remove_node(live)
                live.on_shutdown()
                live.destroy_node()
            # Ctrl-C: controller to hold, then the bridge disables the drives as it shuts down
            flag.set = False                      # let the last calls through
            if args.processes or graph.has_node("controller"):
                try:
                    _client_calls(client, graph.executor, flag)[1]("controller", operating_mode="hold")
                except Exception:  # noqa: BLE001 - the graph may already be gone; shutdown goes on
                    pass
            graph.executor.remove_node(client)
            client.destroy_node()
    finally:
        try:
            graph.close()
        finally:
            if rclpy.ok():
                rclpy.shutdown()
    if graph.killed:                          # a node process did not end on SIGINT
        status = 1
    if args.record and status == 0:
        status = summarise(args, stats)
    if getattr(args, "interrupted", False) and args.excite_requested and \
            getattr(args, "excited_s", 0.0) < args.excite_requested:
        # Ctrl-C is the ordinary way to stop the graph (status 0); the summary says how long it ran
        print(f"ebert-up: interrupted after {args.excited_s:.1f} s of the {args.excite_requested:g} s excitation",
              file=sys.stderr)
    return status


def start_foxglove(args, graph):
    """--foxglove: the foxglove node (nodes/foxglove_bridge.py) in this process, on the graph's
    executor: composed, it takes the 1 kHz streams in-process (their newest sample, sent at
    its stream rate); with --processes it subscribes over DDS while a client watches. None
    without the option."""
    if args.foxglove is None:
        return None
    from rclpy.parameter import Parameter

    from ..nodes.foxglove_bridge import FoxgloveNode
    from ..nodes.streams import INTRA_PROCESS_PARAMETER

    overrides = [Parameter("host", value=args.foxglove_host), Parameter("port", value=args.foxglove),
                 Parameter(INTRA_PROCESS_PARAMETER, value=not args.processes),
                 Parameter("use_sim_time", value=args.plant == "sim")]
    node = FoxgloveNode(parameter_overrides=overrides, namespace=args.namespace or None)
    graph.executor.add_node(node)
    print(f"ebert-up: Foxglove live view on ws://{args.foxglove_host}:{node.port}", file=sys.stderr)
    return node


def _drive(args, graph, client, flag, transport, enable, stats) -> tuple[int, bool]:
    """The run itself, on a built graph: enable (or not), excite, drive, until the end.
    (status, whether the enabled run went to its end: then the summary follows)."""
    from diagnostic_msgs.msg import DiagnosticArray

    ex = graph.executor
    diag: dict = {}

    def on_diag(msg):
        for st in msg.status:
            if st.name.startswith("hardware_bridge"):
                diag.update({kv.key: kv.value for kv in st.values}, _t=time.monotonic())

    client.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    trigger, set_params = _client_calls(client, ex, flag)
    if not enable:
        print(f"ebert-up: drives disabled ({transport}); enable with "
              "`ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger`", file=sys.stderr)
        start = time.monotonic()
        while not flag.set and not (args.duration and time.monotonic() - start > args.duration):
            graph.spin_for(0.02)
            if (failed := _exit_status(graph)) is not None:
                return failed, False
        return 0, False
    res = trigger("hardware_bridge/enable")
    # the service can be up before the first sensor-board frame is parsed: that refusal
    # is about start-up, not safety, so ask again for a few seconds (nothing else is retried)
    deadline = time.monotonic() + 5.0
    while (res is not None and not res.success and "no sensor-board data yet" in res.message
           and time.monotonic() < deadline and not flag.set):
        graph.spin_for(0.1)
        res = trigger("hardware_bridge/enable")
    if flag.set:                                     # Ctrl-C before the run began: not the bridge's refusal
        print("ebert-up: interrupted during start-up (before the drives were enabled)", file=sys.stderr)
        return EXIT_INTERRUPTED, False
    if res is None or not res.success:
        print(f"ebert-up: bridge did not enable: {res.message if res else 'no answer'}", file=sys.stderr)
        return 1, True
    status = 0
    print("ebert-up: drives enabled", file=sys.stderr)
    start = time.monotonic()
    while "cycles" not in diag and time.monotonic() - start < 5 and not flag.set:
        ex.spin_once(timeout_sec=0.01)
    first = dict(diag)
    if args.excite:
        ok, res = set_params("controller", operating_mode="excite")
        print(f"ebert-up: excite mode {args.mode}: {'ok' if ok else res}", file=sys.stderr)
    if args.cmd_vel is not None:
        from geometry_msgs.msg import Twist

        twist = Twist()
        twist.linear.x = float(args.cmd_vel)
        pub_twist = client.create_publisher(Twist, "cmd_vel", 10)
        client.create_timer(0.1, lambda: pub_twist.publish(twist))
        print(f"ebert-up: cmd_vel {args.cmd_vel:g} m/s to the gait node", file=sys.stderr)
    excite_from = time.monotonic()
    while not flag.set:
        graph.spin_for(0.02)
        if (failed := _exit_status(graph)) is not None:
            status = failed                   # the bridge's unrecoverable error: it said why
            break
        elapsed = time.monotonic() - start
        if args.excite and elapsed > args.excite:
            args.excited_s = time.monotonic() - excite_from
            set_params("controller", operating_mode="stop")
            args.excite = 0
        if args.duration and elapsed > args.duration:
            break
    args.ran_s = time.monotonic() - start
    if args.excite:                                  # stopped (Ctrl-C) before the excitation ended
        args.excited_s = time.monotonic() - excite_from
    args.interrupted = flag.set
    if "cycles" in first and "cycles" in diag and diag["_t"] > first["_t"]:
        stats.update({"bridge_rate_hz": (int(diag["cycles"]) - int(first["cycles"])) / (diag["_t"] - first["_t"]),
                      "feedback_frames_lost": int(diag["feedback_frames_lost"]) - int(first["feedback_frames_lost"]),
                      "watchdog_holds": int(diag["watchdog_holds"]) - int(first["watchdog_holds"]),
                      "commands_accepted": int(diag["commands_accepted"]) - int(first["commands_accepted"]),
                      "seconds": diag["_t"] - first["_t"], "bridge_mode": diag.get("mode", "?")})
    return status, True


def check_arguments(args, transport: str) -> None:
    """Argument values and what the plant can do, before anything starts (UsageError)."""
    from .. import config, params

    if args.velocity_limit is not None:
        lo, hi, unit, lo_open = params.bounds("controller", "velocity_limit")
        check_range("--velocity-limit", args.velocity_limit, lo, hi, unit, low_open=lo_open)
    if args.controller_config:
        config.load("controller", args.controller_config)      # ConfigError: file, key, value
    if args.cmd_vel is not None:
        from ..sim import gaitmap

        if args.excite:
            raise UsageError("--cmd-vel and --excite: the gait node excites and steps by itself; give one")
        check_range("--cmd-vel", args.cmd_vel, -10.0, 10.0, "m/s")
        gaitmap.load()                                          # ConfigError: missing or built for other rows
    for option in ("excite", "duration"):
        if getattr(args, option) < 0:
            raise UsageError(f"--{option} {getattr(args, option):g}: must be positive (s), or 0 for none")
    if args.foxglove is not None:
        check_range("--foxglove", args.foxglove, 0, 65535, low_open=False)
    if args.record:
        if Path(args.record).exists():
            raise UsageError(f"--record {args.record}: exists; name a new bag")
        check_output_file("--record", args.record)
    if transport == "loopback":
        from ..params import PLANTS

        plant = args.plant or config.load("bridge").plant
        if plant not in PLANTS:
            raise UsageError(f"--plant {plant}: unknown (known: {', '.join(sorted(PLANTS))})")
        args.still_plant = plant == "rigid"


def check_excite_plant(args) -> None:
    """--excite on a plant that cannot oscillate is refused (with the hint), unless --allow-rigid
    asks for the command path only (tests of the plumbing)."""
    if not (args.excite and getattr(args, "still_plant", False)):
        return
    still = ("the rigid plant: its links follow the motors exactly and the trunk stands still, so nothing can "
             "oscillate; use --plant sim (the MuJoCo physics, as make run does)")
    if not args.allow_rigid:
        raise UsageError(f"--excite on {still} (--allow-rigid excites the command path anyway)")
    print(f"ebert-up: --excite on {still}; exciting the command path only (--allow-rigid)", file=sys.stderr)


def summarise(args, stats: dict) -> int:
    """The main job's summary: mode, how long it ran, frequency, amplitude, eta, loop
    statistics, where things are. Returns 0, or EXIT_INVALID when the recorded run does not
    describe an oscillation (the summary says why)."""
    from ..analysis.run import analyse, predicted_frequency, read_bag
    from .analyze import plots, report

    bag = Path(args.record)
    data = read_bag(bag)
    predicted = predicted_frequency(args.mode, args.posture)
    r = analyse(data, predicted_hz=predicted)
    out = Path(str(bag) + "_analysis")
    out.mkdir(parents=True, exist_ok=True)
    pngs = plots(data, out, predicted, r.get("dominant_frequency_hz"))
    rep = report(r, pngs, out, [bag])
    def fmt(v, unit=""):
        return "n/a" if v is None else f"{v:.4g}{unit}"
    print("")
    excited = getattr(args, "excited_s", None)
    ran = (f"excited for {excited:.1f} s" + (f" of the {args.excite_requested:g} s asked (interrupted)"
                                            if excited < args.excite_requested - 0.05 else "")
           if excited is not None else "not excited") + f", ran {getattr(args, 'ran_s', 0.0):.1f} s"
    print(f"eBert main job: mode {args.mode} {ran}, posture {args.posture}, "
          f"profile {args.profile}, plant {args.plant or 'bridge.yaml'}, "
          f"{'processes' if args.processes else 'composed'}")
    if not r["valid"]:
        print(f"  NOT A VALID RESULT   {r['reason']}")
    print(f"  dominant frequency   {fmt(r.get('dominant_frequency_hz'), ' Hz')}"
          f" (secondary {fmt(r.get('secondary_frequency_hz'), ' Hz')}; linear prediction {fmt(predicted, ' Hz')})")
    print(f"  amplitude of xd_b    {fmt(r.get('xd_b_amplitude'), ' m/s')}")
    print(f"  eta                  {fmt(r.get('eta'))}")
    print(f"  bang-bang firings    {len(r.get('firing_times_s', []))}")
    if stats:
        print(f"  loop                 bridge {stats['bridge_rate_hz']:.1f} cycles/s over {stats['seconds']:.1f} s, "
              f"{stats['commands_accepted']} commands, {stats['watchdog_holds']} watchdog holds, "
              f"{stats['feedback_frames_lost']} feedback frames lost; bridge {stats['bridge_mode']}")
    counts = r["topics"]
    print(f"  recorded             {sum(counts.values())} messages: "
          + ", ".join(f"{k} {v}" for k, v in counts.items()))
    print(f"  bag                  {bag}")
    print(f"  report and plots     {rep} ({len(pngs)} PNGs)")
    return 0 if r["valid"] else EXIT_INVALID


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ebert-up", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--composed", action="store_true", help="all nodes in this process (default)")
    g.add_argument("--processes", action="store_true", help="one process per node")
    p.add_argument("--mode", type=int, default=3, choices=choices("controller", "mode"))
    p.add_argument("--posture", default="standing", choices=choices("controller", "posture"))
    p.add_argument("--profile", default="sim", choices=choices("controller", "profile"))
    p.add_argument("--transport", default="", choices=choices("hardware_bridge", "transport"),
                   help="drive transport (default: bridge.yaml)")
    p.add_argument("--emulated-segment", action="store_true",
                   help="with --transport ethercat: 12 emulated slaves on a veth pair in a network namespace "
                        "of their own (root), in another process")
    p.add_argument("--thread-priority", type=int, default=0,
                   help="SCHED_FIFO priority of the bridge's cycle thread (hardware_bridge's thread_priority; "
                        "composed: the thread every in-process callback runs on)")
    p.add_argument("--enable", action=argparse.BooleanOptionalAction, default=None,
                   help="enable the drives at start (default: on the loopback fake only)")
    p.add_argument("--plant", default="", help="loopback plant (default: bridge.yaml)")
    p.add_argument("--allow-rigid", action="store_true",
                   help="allow --excite on the rigid plant (nothing oscillates: the command path only)")
    p.add_argument("--velocity-limit", type=float, default=None, help="bridge velocity limiter, rad/s")
    p.add_argument("--cmd-vel", type=float, default=None, metavar="MPS",
                   help="drive at this forward speed: the gait node (gait map config/gaitmap.yaml) in front of the "
                        "controller, stepping posture, cmd_vel published at 10 Hz by ebert-up")
    p.add_argument("--controller-config", default="", metavar="FILE",
                   help="the controller's parameter file (default config/controller.yaml; "
                        "e.g. config/controller_optimised.yaml)")
    p.add_argument("--executor", default="events", choices=("events", "single"))
    p.add_argument("--excite", type=float, default=0.0, help="excite for S seconds after enabling")
    p.add_argument("--duration", type=float, default=0.0, help="exit after S seconds (0: until Ctrl-C)")
    p.add_argument("--record", default="", help="record the run to this bag and print the summary")
    p.add_argument("--namespace", default="", help="namespace of every node (e.g. /ebert)")
    p.add_argument("--params-file", action="append", default=[], metavar="FILE",
                   help="ROS parameter file (ros__parameters) for the nodes; ebert-up's own options win")
    p.add_argument("--foxglove", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                   help="serve the graph's topics to Foxglove over its WebSocket protocol (default port 8765; "
                        "0: any free port)")
    p.add_argument("--foxglove-host", default="127.0.0.1", metavar="ADDRESS",
                   help="address the Foxglove server binds (default 127.0.0.1: this machine only; on the robot "
                        "the address a laptop reaches, or 0.0.0.0)")
    p.add_argument("--no-state-publisher", action="store_true",
                   help="without state_publisher (robot_description, joint_states, /tf, /tf_static)")
    p.add_argument("--extra", action="append", default=[],
                   choices=sorted((set(NODES) | set(GENERATED_INPUT_NODES)) - {"hardware_bridge"}),
                   help="more nodes (teleop, ...)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    args.excite_requested = args.excite
    return run_graph(args)


if __name__ == "__main__":
    sys.exit(main())
