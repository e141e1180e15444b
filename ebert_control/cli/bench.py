"""ebert-bench: benchmarks that print figures, each against a baseline measured in the same run.

  ebert-bench modes [--energies N] [--workers W] [--json]
  ebert-bench bridge [--duration S] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def bench_modes(args) -> dict:
    from ..model.conservative import PinnedTrunkModel
    from ..modes import nnm
    from ..modes.linear import analyse
    from ..robot import default
    from .modes import _solve_mode
    from concurrent.futures import ProcessPoolExecutor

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
        list(pool.map(_solve_mode, [None] * 6, ["standing"] * 6, range(1, 7), [args.energies] * 6,
                      [0.02] * 6, [200] * 6))
    t_nnm = time.perf_counter() - t0
    return {"linear_analysis_s": t_linear, "nnm_6_modes_s": t_nnm, "energies_per_mode": args.energies,
            "workers": args.workers, "corrector_mode4_5_energies_s": times,
            "broyden_speedup_vs_newton": times["newton"] / times["broyden"]}


def cmd_modes(args) -> int:
    r = bench_modes(args)
    if args.json:
        json.dump(r, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print("modal analysis benchmark")
    print(f"  linear analysis (equilibrium + eigenproblem), per posture: {r['linear_analysis_s'] * 1e3:8.1f} ms")
    print(f"  NNM, 6 modes x {r['energies_per_mode']} energies, {r['workers']} workers:   {r['nnm_6_modes_s']:8.1f} s")
    c = r["corrector_mode4_5_energies_s"]
    print(f"  corrector, M4 x 5 energies: Newton (baseline) {c['newton']:.2f} s, Newton-Broyden {c['broyden']:.2f} s"
          f"  -> {r['broyden_speedup_vs_newton']:.2f}x")
    return 0


def _bridge_run(duration: float, executor_kind: str) -> dict:
    """The hardware_bridge node on the loopback fake with a 1 kHz commander in the same executor."""
    import resource

    import rclpy
    from sensor_msgs.msg import JointState

    from ..nodes.common import STREAM_QOS, make_executor
    from ..nodes.hardware_bridge import HardwareBridgeNode
    from ..robot import JOINT_NAMES, default

    node = HardwareBridgeNode()
    stamps = []
    inner = node._cycle

    def timed_cycle():
        stamps.append(time.perf_counter())
        inner()

    node._cycle = timed_cycle
    for t in list(node.timers):                      # re-point the 1 kHz timer at the timed cycle
        if abs(t.timer_period_ns - 1e9 / node.settings["rate_hz"]) < 1:
            t.callback = timed_cycle
    commander = rclpy.create_node("bench_commander")
    pub = commander.create_publisher(JointState, "motor_commands", STREAM_QOS)
    theta0 = default().theta0("standing")
    msg = JointState(name=list(JOINT_NAMES))
    t_start = time.perf_counter()

    def command():
        msg.position = (theta0 + 0.05 * np.sin(2 * np.pi * (time.perf_counter() - t_start))).tolist()
        pub.publish(msg)

    commander.create_timer(0.001, command)
    ex = make_executor(executor_kind)
    ex.add_node(node)
    ex.add_node(commander)
    for _ in range(200):
        ex.spin_once(timeout_sec=0.01)
    ok, why = node.bridge.request_enable()
    if not ok:
        raise RuntimeError(f"bridge did not enable: {why}")
    for _ in range(100):
        ex.spin_once(timeout_sec=0.01)
    stamps.clear()
    lost0 = node.bridge.counters.feedback_frames_lost
    board0 = node.bridge.board.parser.lost + node.bridge.board.parser.crc_errors
    ru0, w0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    end = w0 + duration
    while time.perf_counter() < end:
        ex.spin_once(timeout_sec=0.01)
    ru1, w1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    periods = np.diff(stamps) * 1e3
    result = {
        "executor": executor_kind, "duration_s": w1 - w0, "cycles": len(stamps),
        "rate_hz": (len(stamps) - 1) / (stamps[-1] - stamps[0]),
        "period_ms": {"p50": float(np.percentile(periods, 50)), "p99": float(np.percentile(periods, 99)),
                      "max": float(periods.max())},
        "feedback_frames_lost": node.bridge.counters.feedback_frames_lost - lost0,
        "board_frames_lost": node.bridge.board.parser.lost + node.bridge.board.parser.crc_errors - board0,
        "mode_at_end": node.bridge.mode.value,
        "cpu_percent": 100.0 * ((ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)) / (w1 - w0),
    }
    node.on_shutdown()
    ex.remove_node(node)
    ex.remove_node(commander)
    node.destroy_node()
    commander.destroy_node()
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
        json.dump(record, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print(f"hardware_bridge on the loopback fake, {args.duration:.0f} s per executor, commander at 1 kHz")
    print(f"{'executor':>8} {'rate Hz':>9} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'fb lost':>8} "
          f"{'board lost':>10} {'CPU %':>6}  mode")
    for r in runs:
        p = r["period_ms"]
        print(f"{r['executor']:>8} {r['rate_hz']:9.1f} {p['p50']:7.3f} {p['p99']:7.3f} {p['max']:7.2f} "
              f"{r['feedback_frames_lost']:8d} {r['board_frames_lost']:10d} {r['cpu_percent']:6.1f}  {r['mode_at_end']}")
    print(f"period p99 excess over 1 ms, stock SingleThreadedExecutor / EventsExecutor: "
          f"{record['jitter_p99_ratio_single_over_events']:.1f}x")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ebert-bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("modes", help="time of the linear analysis and of a 6-mode NNM run")
    m.add_argument("--energies", type=int, default=20)
    m.add_argument("--workers", type=int, default=2)
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_modes)
    b = sub.add_parser("bridge", help="hardware_bridge rate, jitter and frame loss on the loopback fake")
    b.add_argument("--duration", type=float, default=60.0, help="seconds per executor")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bridge)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
