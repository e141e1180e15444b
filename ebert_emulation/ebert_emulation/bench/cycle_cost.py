"""ebert-bench cycle-cost: the composed chain's work per 1 kHz cycle, in figures that the
host's load does not move.

The five nodes of the control chain are built in one process as `ebert-bench loop` builds
its composed setup (in-process delivery, the loopback fake: emulated drives and sensor
board in the process, rigid plant, mode 3, the controller exciting), then the bridge node's
cycle callback is called by hand on a virtual clock: 1 ms per cycle plus 1 us per look at
the clock, so every run does the same cycles, whatever the host's speed, load or steal
time. What a cycle is here: the bridge core, the CAN master and the emulated drives behind
it, the board's pty, the four nodes' callbacks and the in-process delivery between them.
Not in it: the executor's timer dispatch, the 1 Hz / 10 Hz diagnostics timers, DDS threads.

Two figures, each against a reference workload run in the same process:
- instructions: the child runs under valgrind's callgrind with instrumentation off (so
  the set-up runs at a few times native speed) and switches it on, zeroes, dumps and
  switches it off around the measured calls with callgrind's client requests (valgrind.h's
  documented x86-64 instruction sequence, called through ctypes; outside valgrind the
  sequence does nothing). Instruction counts do not depend on load.
- thread CPU time per cycle, interleaved block by block with the reference; the ratio
  cancels most of the host's speed and steal, the microseconds do not.
The reference workload is a fixed mix of what a cycle does (bytecode, small numpy arrays,
struct packing, dict look-ups); its instruction count changes only with the Python or numpy
build, so "cycle / reference" compares across machines and builds as well.

Child: python -m ebert_emulation.bench.cycle_cost --child ...; prints one JSON line.
"""
from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REQUEST_BASE = 0x43540000                # valgrind.h: VG_USERREQ_TOOL_BASE('C', 'T'), callgrind's requests
REFERENCE_ROUNDS = 100


# ---- the virtual clock ------------------------------------------------------------------------

class VirtualClock:
    """time.monotonic/perf_counter/time/time_ns (and the _ns forms) replaced in the `time`
    module, before the stack is imported (so default arguments such as clock=time.monotonic
    bind to it). Real time until freeze(); then it moves only by advance() and by `per_read`
    at every read (a loop that waits for the clock to pass a deadline still ends)."""

    NAMES = ("monotonic", "perf_counter", "time", "monotonic_ns", "perf_counter_ns", "time_ns")

    def __init__(self, per_read: float = 1e-6):
        self.real = {n: getattr(time, n) for n in self.NAMES}
        self.per_read = per_read
        self.frozen = False
        self.t = 0.0                      # virtual seconds since freeze()
        self._mono0 = self._wall0 = 0.0

    def install(self) -> None:
        time.monotonic = time.perf_counter = self.monotonic
        time.monotonic_ns = time.perf_counter_ns = lambda: int(self.monotonic() * 1e9)
        time.time = self.wall
        time.time_ns = lambda: int(self.wall() * 1e9)

    def freeze(self) -> None:
        self._mono0, self._wall0 = self.real["monotonic"](), self.real["time"]()
        self.t = 0.0
        self.frozen = True

    def monotonic(self) -> float:
        if not self.frozen:
            return self.real["monotonic"]()
        self.t += self.per_read
        return self._mono0 + self.t

    def wall(self) -> float:
        if not self.frozen:
            return self.real["time"]()
        self.t += self.per_read
        return self._wall0 + self.t

    def advance(self, dt: float) -> None:
        self.t += dt


# ---- the reference workload -----------------------------------------------------------------------

def reference_workload(rounds: int = REFERENCE_ROUNDS) -> float:
    """The unit of the ratios. Fixed: changing it changes every recorded ratio."""
    import numpy as np

    pack = struct.Struct("<iIh")
    a = np.zeros(12)
    k = np.linspace(0.1, 1.2, 12)
    table: dict[int, bytes] = {}
    acc = 0.0
    for i in range(rounds):
        a = np.minimum(np.maximum(a * 0.5 + k, -2.0), 2.0)
        values = a.tolist()
        table[i & 31] = pack.pack(i, i & 0xFFFF, int(values[i % 12] * 1000))
        x, y, z = pack.unpack(table[i & 31])
        acc += x * 1e-6 + y * 1e-9 + z * 1e-3 + sum(values[:3])
    return acc


# ---- the child: the chain, cycles by hand ---------------------------------------------------------------

class Callgrind:
    """Callgrind's client requests from Python. Each is valgrind.h's special instruction
    sequence for x86-64 (four rotations of rdi that leave it unchanged, then xchg rbx,rbx;
    rax points at the request and its arguments, rdx carries the default and the answer),
    as a 38-byte function in an executable page called through ctypes. Natively it returns
    the default: running() is False and the requests do nothing."""

    DUMP, ZERO, START, STOP = REQUEST_BASE + 0, REQUEST_BASE + 1, REQUEST_BASE + 4, REQUEST_BASE + 5
    RUNNING_ON_VALGRIND = 0x1001
    CODE = bytes.fromhex("4889f8" "4889f2"                      # mov rax, rdi; mov rdx, rsi
                         "48c1c703" "48c1c70d" "48c1c73d" "48c1c733"  # rol rdi, 3, 13, 61, 51
                         "4887db" "4889d0" "c3")                # xchg rbx, rbx; mov rax, rdx; ret

    def __init__(self):
        import ctypes
        import mmap
        import platform

        self._fn = None
        if platform.machine() not in ("x86_64", "AMD64"):
            return
        try:
            self._page = mmap.mmap(-1, mmap.PAGESIZE, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)
        except (OSError, ValueError):                # no writable executable memory here
            return
        self._page.write(self.CODE)
        address = ctypes.addressof(ctypes.c_char.from_buffer(self._page))
        self._args = (ctypes.c_uint64 * 6)()
        self._fn = ctypes.CFUNCTYPE(ctypes.c_uint64, ctypes.POINTER(ctypes.c_uint64), ctypes.c_uint64)(address)

    def request(self, code: int, default: int = 0) -> int:
        if self._fn is None:
            return default
        self._args[0] = code
        return int(self._fn(self._args, default))

    def running(self) -> bool:
        return self.request(self.RUNNING_ON_VALGRIND) != 0

    def measured(self, fn) -> None:
        """fn() with the counters zeroed before and dumped (one file each) after."""
        self.request(self.ZERO)
        fn()
        self.request(self.DUMP)


def _child(argv) -> int:
    import argparse

    p = argparse.ArgumentParser()
    p.add_argument("--child", action="store_true")
    p.add_argument("--cycles", type=int, default=500)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--blocks", type=int, default=0, help="timed blocks (0: instructions only)")
    args = p.parse_args(argv)

    clock = VirtualClock()
    clock.install()                                  # before the stack is imported

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ebert_control.bridge.core import BridgeState
    from ebert_control.bringup.graph import Graph, chain_specs, in_process
    from ebert_control.nodes.startup import freeze_heap

    from .timing import PartTimer

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    specs = in_process(chain_specs(mode=3, posture="standing", profile="sim"))
    graph = Graph(specs).build()
    ex, nodes = graph.executor, graph.nodes
    bridge = graph.node("hardware_bridge")
    period = 1.0 / bridge.settings["rate_hz"]
    for t in bridge.timers:                          # the cycles are called by hand: no 1 kHz timer
        if abs(t.timer_period_ns - period * 1e9) < 1:  # (one slower than its period keeps the executor
            t.cancel()                                 # dispatching it for ever, e.g. under valgrind)
    freeze_heap()
    from rclpy.task import Future

    never, end = Future(), clock.real["monotonic"]() + 1.0
    while clock.real["monotonic"]() < end:           # latched topics (the controller's velocity limit)
        ex.spin_until_future_complete(never, timeout_sec=0.05)
    clock.freeze()                                   # from here on: cycles by hand, virtual time

    def cycles(n: int) -> None:
        for _ in range(n):
            clock.advance(period)
            bridge._cycle()

    def until(what, predicate, limit=3000):
        for _ in range(limit):
            if predicate():
                return
            cycles(1)
        raise RuntimeError(f"cycle-cost: {what} not reached in {limit} cycles "
                           f"(bridge {bridge.bridge.state.value}: {bridge.bridge.cause})")

    until("a sensor-board frame", lambda: bridge.bridge.sensors.have_sample)
    ok, why = bridge.enable()
    if not ok:
        raise RuntimeError(f"cycle-cost: bridge did not enable: {why}")
    until("ACTIVE", lambda: bridge.bridge.state is BridgeState.ACTIVE)
    controller = graph.node("controller")
    controller.set_parameters([Parameter("operating_mode", value="excite")])
    cycles(args.warmup)
    reporters = {n.get_name(): n.reporter for n in nodes if hasattr(n, "reporter")}

    def counts():
        return {"cycles": bridge.loop_cycles, "fresh": bridge.loop_fresh,
                "stale": {k: r.stale_count for k, r in reporters.items()}}

    c0 = counts()
    out = {"cycles": args.cycles, "warmup": args.warmup, "reference_rounds": REFERENCE_ROUNDS}
    cg = Callgrind()
    out["callgrind"] = cg.running()
    reference_workload()                             # its first run specialises its bytecode: not measured
    if out["callgrind"]:
        # three dumps, in this order: the reference, the cycles, the reference again
        cg.request(cg.START)
        cg.measured(reference_workload)
        cg.measured(lambda: cycles(args.cycles))
        cg.measured(reference_workload)
        cg.request(cg.STOP)
    else:
        cycles(args.cycles)
    if args.blocks:
        per = max(1, args.cycles // args.blocks)
        thread = time.thread_time_ns
        ref_ns, cyc_ns = [], []
        for _ in range(args.blocks):
            t0 = thread()
            reference_workload()
            t1 = thread()
            cycles(per)
            t2 = thread()
            ref_ns.append(t1 - t0)
            cyc_ns.append((t2 - t1) / per)
        ratios = sorted(c / r for c, r in zip(cyc_ns, ref_ns, strict=True))
        timer = PartTimer()                           # where a cycle's CPU goes, in a pass of its own
        timer.instrument(bridge, "bridge")
        for n, s in zip(nodes, specs, strict=True):
            if s.name in PartTimer.PARTS and n is not bridge:
                timer.instrument(n, s.name)
        # the bridge's cycle split further: what stays under "bridge" is the core, the node's
        # glue and publishing; the emulated hardware's parts are not the robot's
        b = bridge.bridge
        emulator = b.transport.emulator
        undo = []
        for obj, name, part in ((b.transport, "exchange", "bridge_can_master"),
                                (b.transport, "after_send", "emulated_drives"),
                                (b.board, "poll", "bridge_board_read")):
            timer.ns[part] = 0
            undo.append((obj, name, obj.__dict__.get(name)))
            setattr(obj, name, timer.wrap(part, getattr(obj, name)))
        board_send = emulator.board.send
        timer.ns["emulated_board"] = 0
        emulator.board.send = timer.wrap("emulated_board", board_send)
        part_cycles = per * max(1, args.blocks // 2)
        wrapped = timer.wrap("bridge", bridge._cycle)
        for _ in range(part_cycles):
            clock.advance(period)
            wrapped()
        timer.restore()
        del emulator.board.send
        for obj, name, before in undo:
            if before is None:
                delattr(obj, name)
            else:
                setattr(obj, name, before)
        def med(v):
            return sorted(v)[len(v) // 2]
        out["time"] = {"blocks": args.blocks, "cycles_per_block": per,
                       "cycle_cpu_us": med(cyc_ns) / 1e3, "reference_cpu_us": med(ref_ns) / 1e3,
                       "ratio": ratios[len(ratios) // 2], "ratio_p10": ratios[len(ratios) // 10],
                       "ratio_p90": ratios[(9 * len(ratios)) // 10],
                       "by_part_us": {k: v / 1e3 / part_cycles for k, v in timer.ns.items()}}
    c1 = counts()
    done = c1["cycles"] - c0["cycles"]
    out.update(measured_cycles=done, fresh_ratio=(c1["fresh"] - c0["fresh"]) / max(done, 1),
               stale_outputs={k: c1["stale"][k] - c0["stale"][k] for k in reporters},
               bridge_mode=bridge.bridge.state.value, bridge_cause=bridge.bridge.cause)
    sys.stdout.write("CYCLE-COST " + json.dumps(out) + "\n")
    sys.stdout.flush()
    clock.frozen = False                             # real time again: the stop sequence's hold and ramp
    graph.close()
    os._exit(0)                                      # rclpy's and DDS's threads: no orderly exit needed


# ---- the parent ---------------------------------------------------------------------------------------

def _run_child(args: list[str], prefix: list[str] | None = None, timeout: float = 1800.0) -> dict:
    cmd = (prefix or []) + [sys.executable, "-m", "ebert_emulation.bench.cycle_cost", "--child"] + args
    # the venv's interpreter re-executes itself once to set its library path, unless this
    # environment (the parent's, already re-executed) says it is done: valgrind would lose it
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("CYCLE-COST ")), None)
    if proc.returncode != 0 or line is None:
        tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
        raise RuntimeError(f"cycle-cost child failed (exit {proc.returncode}):\n{tail}")
    return json.loads(line[len("CYCLE-COST "):])


def _callgrind_totals(directory: Path) -> list[int]:
    """The dumps' instruction totals, in dump order."""
    dumps = []
    for f in directory.iterdir():
        suffix = f.name.rsplit(".", 1)[-1]
        if f.name.startswith("cg.out.") and suffix.isdigit():
            for line in f.read_text(errors="replace").splitlines():
                if line.startswith("totals:") or line.startswith("summary:"):
                    dumps.append((int(suffix), int(line.split()[1])))
                    break
    return [v for _, v in sorted(dumps)]


def measure(cycles: int = 500, warmup: int = 200, blocks: int = 20, callgrind: bool = True) -> dict:
    """Both figures (instructions only where valgrind is installed), each child its own process."""
    import platform

    record: dict = {"cycles": cycles, "warmup": warmup, "python": platform.python_version()}
    try:
        import numpy

        record["numpy"] = numpy.__version__
    except ImportError:
        pass
    timed = _run_child(["--cycles", str(cycles), "--warmup", str(warmup), "--blocks", str(blocks)])
    record["time"] = timed["time"]
    record["checks"] = {k: timed[k] for k in ("measured_cycles", "fresh_ratio", "stale_outputs", "bridge_mode")}
    valgrind = shutil.which("valgrind") if callgrind else None
    if callgrind and valgrind is None:
        record["instructions"] = {"skipped": "valgrind is not installed"}
    elif valgrind:
        with tempfile.TemporaryDirectory(prefix="ebert-cycle-cost-") as tmp:
            prefix = [valgrind, "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out", "--instr-atstart=no"]
            counted = _run_child(["--cycles", str(cycles), "--warmup", str(warmup)], prefix=prefix)
            totals = _callgrind_totals(Path(tmp))
        if not counted["callgrind"] or len(totals) < 3:
            record["instructions"] = {"skipped": f"callgrind's client requests did not work here (running under "
                                                 f"valgrind: {counted['callgrind']}, {len(totals)} dumps, not 3)"}
        else:
            ref_a, chain, ref_b = totals[-3:]
            per_cycle = chain / counted["measured_cycles"]
            ref = (ref_a + ref_b) / 2
            record["instructions"] = {"per_cycle": per_cycle, "reference": ref,
                                      "reference_spread": abs(ref_a - ref_b) / ref,
                                      "ratio": per_cycle / ref}
            record["checks_callgrind"] = {k: counted[k] for k in ("measured_cycles", "fresh_ratio",
                                                                  "stale_outputs", "bridge_mode")}
    return record


def problems(record: dict) -> list[str]:
    """Why the measured cycles were not the whole chain's work (empty: they were)."""
    out = []
    for key in ("checks", "checks_callgrind"):
        c = record.get(key)
        if not c:
            continue
        if c["bridge_mode"] != "active":
            out.append(f"{key}: bridge {c['bridge_mode']} after the cycles")
        if c["fresh_ratio"] < 0.999:
            out.append(f"{key}: {c['fresh_ratio']:.2%} of cycles answered by a fresh command")
        stale = {k: v for k, v in c["stale_outputs"].items() if v}
        if stale:
            out.append(f"{key}: stale outputs {stale}")
    return out


def print_record(record: dict) -> None:
    t = record["time"]
    print(f"cycle-cost: the composed chain's cycle work (bridge + CAN master + emulated drives + board pty + "
          f"sea_torque + imu_fusion + tau_z + controller), cycles by hand on a virtual clock, "
          f"{record['cycles']} cycles after {record['warmup']}")
    ins = record.get("instructions", {})
    if "per_cycle" in ins:
        print(f"  instructions (callgrind): {ins['per_cycle'] / 1e6:.3f} M per cycle; reference workload "
              f"{ins['reference'] / 1e6:.3f} M (its two runs {ins['reference_spread']:.2%} apart); "
              f"cycle / reference {ins['ratio']:.3f}")
    else:
        print(f"  instructions: {ins.get('skipped', 'not measured')}")
    print(f"  thread CPU (median of {t['blocks']} blocks of {t['cycles_per_block']} cycles, each beside a reference "
          f"run): {t['cycle_cpu_us']:.0f} us per cycle, reference {t['reference_cpu_us']:.0f} us; cycle / reference "
          f"{t['ratio']:.3f} (p10 {t['ratio_p10']:.3f}, p90 {t['ratio_p90']:.3f})")
    parts = t["by_part_us"]
    print("  by part (thread CPU, exclusive): " + ", ".join(f"{k} {v:.0f} us" for k, v in parts.items()))
    robot = sum(v for k, v in parts.items() if not k.startswith("emulated"))
    print(f"  the parts the robot runs (all but the emulated drives and board): {robot:.0f} us of "
          f"{sum(parts.values()):.0f} us")
    for p in problems(record):
        print(f"  NOT THE WHOLE CHAIN: {p}")


if __name__ == "__main__":
    if "--child" in sys.argv[1:]:
        sys.exit(_child(sys.argv[1:]))
    sys.exit("use ebert-bench cycle-cost")
