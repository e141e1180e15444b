"""ebert-bench cycle-cost: the composed chain's work per 1 kHz cycle, in figures that the
host's load does not move, split by part, for each transport.

The five nodes of the control chain are built in one process as `ebert-bench loop` builds
its composed setup (in-process delivery, rigid plant, mode 3, the controller exciting), then
the bridge node's cycle callback is called by hand on a virtual clock: 1 ms per cycle plus
1 us per look at the clock, so every run does the same cycles, whatever the host's speed,
load or steal time. What a cycle is here: the bridge core, the drive master's exchange, the
board read, the four nodes' callbacks and the in-process delivery between them (and, with
`loopback`, the emulated drives and board). Not in it: the executor's timer dispatch, the
1 Hz / 10 Hz diagnostics timers, DDS threads, the kernel's side of the system calls.

Transports (`--transport`):
- loopback: the CAN master against the emulated drives and sensor board in the process
  (python-can virtual buses; every send gives the drives their turn);
- can: the same CAN master against the emulated drives in a process of their own behind
  pseudo-terminal CAN wires (bridge.yaml can.emulator: process); that process hosts the
  board too and is not under callgrind: only the robot's side is counted;
- ethercat: the EtherCAT master (SOEM through pysoem) against the emulated segment (12
  slaves and the board in their own process on a veth pair in a network namespace: root);
  the segment's process is not under callgrind either.
The emulator processes run on the bridge's virtual clock (a shared page the bridge's process
writes at every cycle, read through their `time.monotonic`), so that under callgrind, where a
cycle takes tens of milliseconds, their own clocks see 1 ms per cycle as the bridge does:
no steps of their own between two cycles (each a board frame more), no watchdog expiry.
A record whose bridge did not stay active names that (problems()); VALIDATED lists the
transports whose split the tests check. With `can` the count includes the master's polls of
the pty while it waits for the peer's answers (a few per cycle, load-dependent within a few
per cent); with `ethercat` SOEM waits in the kernel (not counted).

The parts (exclusive: what runs while a part is the innermost active one; they nest because
the in-process delivery runs the next node inside the publishing callback):
- transport: the master's exchange (CANopen frames or SOEM's process data, the feedback
  decoding) minus the emulated drives' turn inside it;
- emulated: the emulated drives (frame handling, motor physics, plant) and the emulated
  board's frame writing; loopback only (elsewhere None: not in this process);
- board: the bridge's board read (the pty read and the frame parser);
- bridge: the rest of the bridge node's cycle: the bridge core (state machine, safety,
  limiter), the node's glue and its command callback;
- sea_torque, imu_fusion, tau_z, controller: the nodes' in-process stream callbacks minus
  the delivery they call;
- delivery: the streams' send/publish (StreamPublisher) and the codec work between nodes
  (wire.Codec's encode/local/decode), also where a node's callback decodes its input.
`robot_side` is everything the robot runs: the total minus `emulated`.

Figures, each against a reference workload run in the same process:
- instructions: the child runs under valgrind's callgrind with instrumentation and
  collection off at the start (the set-up runs at a few times native speed), then switches
  instrumentation on and measures with callgrind's client requests (valgrind.h's documented
  x86-64 instruction sequence, called through ctypes; outside valgrind it does nothing), each
  measurement zeroed before and dumped after: the reference; the cycles unwrapped (the total);
  the cycles with every part wrapped and collection on throughout (the wrapped total); one
  pass per part, collection toggled on (CALLGRIND_TOGGLE_COLLECT) while that part is the
  innermost one; the reference again. Every wrapped pass runs the same code (a switch that
  does not toggle makes a request that does nothing), so the parts add up to the wrapped
  total; the wrappers' own cost (`split_overhead`, wrapped minus unwrapped total) is shared
  among the parts. Instruction counts do not depend on load.
- thread CPU time per cycle, interleaved block by block with the reference; the ratio
  cancels most of the host's speed and steal, the microseconds do not; then a pass of its
  own with the parts timed (thread CPU, the same parts).
The reference workload is a fixed mix of what a cycle does (bytecode, small numpy arrays,
struct packing, dict look-ups); its instruction count changes only with the Python or numpy
build, so "cycle / reference" compares across machines and builds as well.

Child: python -m ebert_emulation.bench.cycle_cost --child ...; prints one JSON line.
"""
from __future__ import annotations

import json
import mmap
import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REQUEST_BASE = 0x43540000                # valgrind.h: VG_USERREQ_TOOL_BASE('C', 'T'), callgrind's requests
REFERENCE_ROUNDS = 100
TRANSPORTS = ("loopback", "can", "ethercat")
VALIDATED = TRANSPORTS                  # the split adds up and the bridge stays active under callgrind
PARTS = ("transport", "bridge", "board", "sea_torque", "imu_fusion", "tau_z", "controller", "delivery", "emulated")
# instructions per cycle the robot's side should take; not met yet: reported beside the figures
ROBOT_SIDE_BUDGET = {"ethercat": 350_000, "can": 500_000}
# what the robot's side takes now (measured, rounded up): test/test_cycle_cost.py fails a change
# that adds more than CEILING_MARGIN to it, so the cycle only gets cheaper until the budget holds
ROBOT_SIDE_CEILING = {"ethercat": 620_000, "can": 1_030_000, "loopback": 890_000}
CEILING_MARGIN = 0.05
CLOCK_ENV = "EBERT_CYCLE_COST_CLOCK"     # the shared clock's file, for the emulator processes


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
        self.shared: SharedClock | None = None

    def install(self) -> None:
        """Each replacement one Python function (the _ns forms too: a read of the robot's clock is
        one C call, so the bench's reads should cost no more than they must)."""
        clock, real_mono, real_wall = self, self.real["monotonic"], self.real["time"]

        def monotonic_ns() -> int:
            if not clock.frozen:
                return int(real_mono() * 1e9)
            clock.t += clock.per_read
            return int((clock._mono0 + clock.t) * 1e9)

        def time_ns() -> int:
            if not clock.frozen:
                return int(real_wall() * 1e9)
            clock.t += clock.per_read
            return int((clock._wall0 + clock.t) * 1e9)

        time.monotonic = time.perf_counter = self.monotonic
        time.monotonic_ns = time.perf_counter_ns = monotonic_ns
        time.time = self.wall
        time.time_ns = time_ns

    def freeze(self) -> None:
        self._mono0, self._wall0 = self.real["monotonic"](), self.real["time"]()
        self.t = 0.0
        self.frozen = True
        if self.shared is not None:
            self.shared.write(self._mono0, self.t)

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
        if self.shared is not None:
            self.shared.write(self._mono0, self.t)


class SharedClock:
    """The bridge's virtual clock for the emulator processes: a page of a file in /dev/shm
    holding (monotonic at freeze, virtual seconds since), written by the bridge's process at
    freeze() and at every cycle's advance(). An emulator process follows it with
    follow_shared_clock(): its time.monotonic is real until the bridge freezes, then the
    bridge's virtual time as of its last cycle.

    The page is a sequence lock: a counter (odd while a write is under way), the two values,
    the counter again; a reader takes the values only when both counters are equal and even,
    so it never sees a write half done. (struct's pack_into zero-fills its span before it
    writes the values: a plain read racing a write can see (0, 0), i.e. "not frozen", and a
    reader under valgrind, where a write takes microseconds, did: its slaves went back to
    real time for a read, saw seconds without outputs and stopped on their SM watchdog.)"""

    SEQ = struct.Struct("<Q")
    VALUES = struct.Struct("<dd")
    _VALUES_AT, _SEQ_AFTER = 8, 24

    def __init__(self, path: str, create: bool = False):
        self.path = path
        if create:
            with open(path, "wb") as f:
                f.write(b"\0" * mmap.PAGESIZE)
        with open(path, "r+b") as f:
            self._page = mmap.mmap(f.fileno(), mmap.PAGESIZE)
        self._seq = self.SEQ.unpack_from(self._page, 0)[0]

    def write(self, mono0: float, t: float) -> None:
        """One writer only (the bridge's process)."""
        page, seq = self._page, self._seq + 1
        page[0:8] = self.SEQ.pack(seq)                       # odd: a write under way
        page[self._VALUES_AT:self._SEQ_AFTER] = self.VALUES.pack(mono0, t)
        seq += 1
        page[self._SEQ_AFTER:self._SEQ_AFTER + 8] = self.SEQ.pack(seq)
        page[0:8] = self.SEQ.pack(seq)                       # even: done
        self._seq = seq

    def read(self) -> tuple[float, float]:
        page, seq, values = self._page, self.SEQ.unpack_from, self.VALUES.unpack_from
        while True:
            before = seq(page, self._SEQ_AFTER)[0]
            mono0, t = values(page, self._VALUES_AT)
            if not before & 1 and seq(page, 0)[0] == before:
                return mono0, t


def follow_shared_clock(path: str) -> None:
    """In an emulator process, before its stack is imported: time.monotonic and perf_counter
    (and their _ns forms) follow the bridge's virtual clock in `path`."""
    shared, real = SharedClock(path), time.monotonic

    def monotonic() -> float:
        mono0, t = shared.read()
        return mono0 + t if mono0 else real()

    time.monotonic = time.perf_counter = monotonic
    time.monotonic_ns = time.perf_counter_ns = lambda: int(monotonic() * 1e9)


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

    DUMP, ZERO, TOGGLE = REQUEST_BASE + 0, REQUEST_BASE + 1, REQUEST_BASE + 2
    START, STOP = REQUEST_BASE + 4, REQUEST_BASE + 5
    RUNNING_ON_VALGRIND = 0x1001         # valgrind's core: answers 1 under valgrind, changes nothing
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

    def measured(self, fn, collect: bool = True) -> None:
        """fn() with the counters zeroed before and dumped (one file each) after; collection
        on throughout (collect), else left to fn's toggles (off before and after)."""
        self.request(self.ZERO)
        if collect:
            self.request(self.TOGGLE)
        fn()
        if collect:
            self.request(self.TOGGLE)
        self.request(self.DUMP)

    def collecting_only(self, part: str | None):
        """A PartStack switch that keeps collection on only while `part` is the innermost one
        (None: toggles nothing)."""
        request, toggle = self.request, self.TOGGLE

        def switch(old: str, new: str) -> None:
            if (old == part) != (new == part):
                request(toggle)
        return switch


def counting(parts) -> tuple:
    """A PartStack switch that counts, per part, the entries into it from another part
    (`entered`), the entries into other parts made from it (`called`) and its entries into
    itself (`again`)."""
    entered: dict = {}
    called: dict = {}
    again: dict = {}
    depth = [len(parts.stack)]

    def switch(old: str, new: str) -> None:
        n = len(parts.stack)
        if n > depth[0]:                               # an entry (the wrapper pushed before the switch)
            if old == new:
                again[new] = again.get(new, 0) + 1
            else:
                entered[new] = entered.get(new, 0) + 1
                called[old] = called.get(old, 0) + 1
        depth[0] = n
    return switch, entered, called, again


def calibrate(cg: Callgrind, rounds: int = 2000) -> dict:
    """The wrappers' own instructions per entry, as the parts' passes count them: `inner` (in
    the part entered), `outer` (in the part it was entered from), `again` (a part entering
    itself: no toggle), from a loop of calls of a function that does nothing."""
    from .timing import PartStack

    def nothing():
        return None

    def loop(fn):
        def run():
            for _ in range(rounds):
                fn()
        return run

    parts = PartStack()
    plain = loop(nothing)
    nested = parts.wrap("outer", loop(parts.wrap("inner", nothing)))
    itself = parts.wrap("outer", loop(parts.wrap("outer", nothing)))
    for fn in (plain, nested, itself):                # their first runs specialise the bytecode
        fn()
    dumps = []
    for fn, part in ((plain, None), (nested, "outer"), (nested, "inner"), (itself, "outer")):
        if part is None:
            cg.measured(fn)
        else:
            parts.switch = cg.collecting_only(part)
            cg.measured(fn, collect=False)
        dumps.append(part)
    return {"rounds": rounds, "dumps": ["plain", "outer", "inner", "again"]}


def _emulator_clock(clock: VirtualClock, tmp: str) -> None:
    """The emulator processes this one starts follow `clock` (SharedClock): a sitecustomize
    on their PYTHONPATH installs follow_shared_clock() before anything else runs."""
    hooks = Path(tmp, "hooks")
    hooks.mkdir()
    (hooks / "sitecustomize.py").write_text(
        "import os\n"
        f"if os.environ.get({CLOCK_ENV!r}):\n"
        "    from ebert_emulation.bench.cycle_cost import follow_shared_clock\n"
        f"    follow_shared_clock(os.environ[{CLOCK_ENV!r}])\n")
    path = f"/dev/shm/ebert-cycle-cost-{os.getpid()}"
    clock.shared = SharedClock(path, create=True)
    os.environ[CLOCK_ENV] = path
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(hooks), os.environ.get("PYTHONPATH")) if p)


def _bridge_config(transport: str, tmp: str):
    """(hardware_bridge overrides, the emulated segment or None) for the transport."""


    from ebert_control import config

    path = Path(tmp, "bridge.yaml")
    if transport == "loopback":
        return {}, None
    if transport == "can":
        settings = config.with_values(config.load("bridge"), {"can.emulator": "process"})
        config.write_yaml(path, settings)
        return {"bridge_config": str(path)}, None
    from ebert_emulation.drives.ecat_segment import EmulatedSegment

    segment = EmulatedSegment()
    segment.__enter__()
    return {"bridge_config": str(segment.write_bridge_yaml(config.load("bridge"), path))}, segment


def _install_parts(parts, bridge, graph, specs):
    """Every part of the cycle wrapped into `parts` (a PartStack); returns the cycle's
    callable wrapped as the outermost part, "bridge"."""
    from ebert_control.nodes import wire
    from ebert_control.nodes.streams import StreamPublisher

    b = bridge.bridge
    parts.instrument(bridge, "bridge")
    for s in specs:
        if s.name in PARTS:                                   # the four nodes after the bridge
            parts.instrument(graph.node(s.name), s.name)
    parts.patch(b.transport, "exchange", "transport")
    inner = getattr(b.transport, "inner", b.transport)       # under a calibration's wrapper
    if getattr(inner, "after_send", None) is not None:       # loopback in process: the drives' turn
        parts.patch(inner, "after_send", "emulated")
    parts.patch(b.board, "poll", "board")
    for name in ("publish", "send"):
        parts.patch(StreamPublisher, name, "delivery")
    for name in ("encode", "local", "decode", "decode_many"):
        parts.patch(wire.Codec, name, "delivery")
    return parts.wrap("bridge", bridge._cycle)


def _child(argv) -> int:
    import argparse

    p = argparse.ArgumentParser()
    p.add_argument("--child", action="store_true")
    p.add_argument("--cycles", type=int, default=500)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--blocks", type=int, default=0, help="timed blocks (0: instructions only)")
    p.add_argument("--transport", choices=TRANSPORTS, default="loopback")
    args = p.parse_args(argv)

    clock = VirtualClock()
    clock.install()                                  # before the stack is imported
    tmp = tempfile.mkdtemp(prefix="ebert-cycle-cost-")
    if args.transport != "loopback":
        _emulator_clock(clock, tmp)

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ebert_control.bridge.core import BridgeState
    from ebert_control.bringup.graph import Graph, chain_specs, in_process
    from ebert_control.nodes.startup import freeze_heap

    from .timing import PartStack, PartTimer

    bridge_overrides, segment = _bridge_config(args.transport, tmp)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    specs = in_process(chain_specs(mode=3, posture="standing", profile="sim",
                                   overrides={"hardware_bridge": bridge_overrides}))
    graph = Graph(specs).build()
    ex, nodes = graph.executor, graph.nodes
    bridge = graph.node("hardware_bridge")
    period = 1.0 / bridge.settings.rate_hz
    for t in bridge.timers:                          # the cycles are called by hand: no 1 kHz timer
        if abs(t.timer_period_ns - period * 1e9) < 1:  # (one slower than its period keeps the executor
            t.cancel()                                 # dispatching it for ever, e.g. under valgrind)
    freeze_heap()
    from rclpy.task import Future

    never, end = Future(), clock.real["monotonic"]() + 1.0
    while clock.real["monotonic"]() < end:           # latched topics (the controller's velocity limit)
        ex.spin_until_future_complete(never, timeout_sec=0.05)
    clock.freeze()                                   # from here on: cycles by hand, virtual time

    def cycles(n: int, cycle=bridge._cycle) -> None:
        for _ in range(n):
            clock.advance(period)
            cycle()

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

    here = [p for p in PARTS if p != "emulated" or args.transport == "loopback"]
    c0 = counts()
    out = {"transport": args.transport, "cycles": args.cycles, "warmup": args.warmup,
           "reference_rounds": REFERENCE_ROUNDS, "parts": here}
    cg = Callgrind()
    out["callgrind"] = cg.running()
    reference_workload()                             # its first run specialises its bytecode: not measured
    if out["callgrind"]:
        # the dumps, in this order (out["dumps"]): the reference, the cycles, the wrapped
        # cycles, one pass per part, the reference again
        parts = PartStack()
        wrapped = _install_parts(parts, bridge, graph, specs)
        parts.switch = cg.collecting_only(None)
        cycles(2, wrapped)                            # the wrappers' first calls: not measured
        parts.restore()
        cg.request(cg.START)
        out["calibration"] = calibrate(cg)
        cg.measured(reference_workload)
        cg.measured(lambda: cycles(args.cycles))
        wrapped = _install_parts(parts, bridge, graph, specs)
        cg.measured(lambda: cycles(args.cycles, wrapped))
        for part in here:
            parts.switch = cg.collecting_only(part)
            cg.measured(lambda: cycles(args.cycles, wrapped), collect=False)
        parts.switch, entered, called, again = counting(parts)
        cycles(args.cycles, wrapped)                  # the wrappers' entries, counted (not measured)
        parts.restore()
        cg.measured(reference_workload)
        cg.request(cg.STOP)
        out["dumps"] = out["calibration"]["dumps"] + ["reference", "total", "wrapped_total"] + here + ["reference"]
        out["entries"] = {"entered": entered, "called": called, "again": again}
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
        timer = PartTimer(tuple(here))                 # where a cycle's CPU goes, in a pass of its own
        wrapped = _install_parts(timer, bridge, graph, specs)
        part_cycles = per * max(1, args.blocks // 2)
        cycles(part_cycles, wrapped)
        timer.restore()

        def med(v):
            return sorted(v)[len(v) // 2]
        out["time"] = {"blocks": args.blocks, "cycles_per_block": per,
                       "cycle_cpu_us": med(cyc_ns) / 1e3, "reference_cpu_us": med(ref_ns) / 1e3,
                       "ratio": ratios[len(ratios) // 2], "ratio_p10": ratios[len(ratios) // 10],
                       "ratio_p90": ratios[(9 * len(ratios)) // 10],
                       "by_part_us": {k: v / 1e3 / part_cycles for k, v in timer.ns.items()}}
    c1 = counts()
    done = c1["cycles"] - c0["cycles"]
    from ebert_control.nodes.streams import StreamPublisher

    over_dds = sorted(p.pub.topic_name for n in nodes for p in vars(n).values()
                      if isinstance(p, StreamPublisher) and p._dds)
    out.update(measured_cycles=done, fresh_ratio=(c1["fresh"] - c0["fresh"]) / max(done, 1),
               stale_outputs={k: c1["stale"][k] - c0["stale"][k] for k in reporters},
               bridge_mode=bridge.bridge.state.value, bridge_cause=bridge.bridge.cause,
               streams_over_dds=over_dds, ros_domain_id=os.environ.get("ROS_DOMAIN_ID"))
    sys.stdout.write("CYCLE-COST " + json.dumps(out) + "\n")
    sys.stdout.flush()
    clock.frozen = False                             # real time again: the stop sequence's hold and ramp
    clock.shared = None
    graph.close()
    if segment is not None:
        segment.close()
    if CLOCK_ENV in os.environ:
        os.unlink(os.environ[CLOCK_ENV])
    shutil.rmtree(tmp, ignore_errors=True)
    os._exit(0)                                      # rclpy's and DDS's threads: no orderly exit needed


# ---- the parent ---------------------------------------------------------------------------------------

def _run_child(args: list[str], prefix: list[str] | None = None, timeout: float = 3600.0) -> dict:
    cmd = (prefix or []) + [sys.executable, "-m", "ebert_emulation.bench.cycle_cost", "--child"] + args
    # the venv's interpreter re-executes itself once to set its library path, unless this
    # environment (the parent's, already re-executed) says it is done: valgrind would lose it
    # a DDS domain of its own (above the 1-200 that make and the tests draw from): a subscriber
    # elsewhere on the host (a test's node, ros2 topic echo) would make the streams publish over
    # DDS too, a cost the composed chain does not have
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(201, 232)))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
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


def unavailable(transport: str) -> str | None:
    """Why the transport cannot be measured here, or None."""
    if transport == "ethercat":
        from ebert_emulation.drives.ecat_segment import unavailable_reason

        return unavailable_reason()
    return None


def instructions(counted: dict, totals: list[int]) -> dict:
    """The record's instruction figures from the child's answer and the dumps' totals."""
    labels = counted.get("dumps", [])
    if not counted["callgrind"] or len(totals) != len(labels):
        return {"skipped": f"callgrind's client requests did not work here (running under valgrind: "
                           f"{counted['callgrind']}, {len(totals)} dumps, not {len(labels)})"}
    n = counted["cycles"]
    k = len(counted["calibration"]["dumps"])
    rounds = counted["calibration"]["rounds"]
    plain, outer, inner, again = totals[:k]
    per_entry = {"inner": inner / rounds, "outer": (outer - plain) / rounds, "again": (again - plain) / rounds}
    by = dict(zip(labels[k + 1:-1], totals[k + 1:-1], strict=True))
    ref_a, ref_b = totals[k], totals[-1]
    ref = (ref_a + ref_b) / 2
    entries = counted["entries"]
    raw = {p: (by[p] / n if p in by else None) for p in PARTS}
    parts = {}
    for p, v in raw.items():             # less the wrappers' own instructions counted in the part
        if v is not None:
            v -= (entries["entered"].get(p, 0) * per_entry["inner"] + entries["called"].get(p, 0) * per_entry["outer"]
                  + entries["again"].get(p, 0) * per_entry["again"]) / n
        parts[p] = v
    total, wrapped = by["total"] / n, by["wrapped_total"] / n
    emulated = parts["emulated"] or 0.0
    split = sum(v for v in parts.values() if v is not None)
    out = {"total": total, "robot_side": total - emulated, "by_part": parts, "by_part_raw": raw,
           "sum_of_parts": split, "parts_vs_total": split / total - 1.0,
           "wrapped_total": wrapped, "split_overhead": wrapped - total, "per_entry": per_entry,
           "entries_per_cycle": {kind: {p: c / n for p, c in v.items()} for kind, v in entries.items()},
           "reference": ref, "reference_spread": abs(ref_a - ref_b) / ref}
    if parts["emulated"] is None:
        out["not_measured"] = {"emulated": "the emulated hardware runs in a process of its own, not under "
                                           "callgrind: total = robot_side"}
    return out


def measure(transport: str = "loopback", cycles: int = 500, warmup: int = 200, blocks: int = 20,
            callgrind: bool = True, timed: bool = True) -> dict:
    """Both figures for one transport (instructions only where valgrind is installed), each
    child its own process; timed=False: instructions only."""
    import platform

    record: dict = {"transport": transport, "cycles": cycles, "warmup": warmup, "python": platform.python_version(),
                    "robot_side_budget": ROBOT_SIDE_BUDGET.get(transport),
                    "robot_side_ceiling": ROBOT_SIDE_CEILING.get(transport)}
    try:
        import numpy

        record["numpy"] = numpy.__version__
    except ImportError:
        pass
    common = ["--cycles", str(cycles), "--warmup", str(warmup), "--transport", transport]
    if timed and blocks > 0:
        run = _run_child(common + ["--blocks", str(blocks)])
        record["time"] = run["time"]
        record["checks"] = {k: run[k] for k in ("measured_cycles", "fresh_ratio", "stale_outputs", "bridge_mode",
                                                "streams_over_dds", "ros_domain_id")}
    valgrind = shutil.which("valgrind") if callgrind else None
    if callgrind and valgrind is None:
        record["instructions"] = {"skipped": "valgrind is not installed"}
    elif valgrind:
        with tempfile.TemporaryDirectory(prefix="ebert-cycle-cost-") as tmp:
            prefix = [valgrind, "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out", "--instr-atstart=no",
                      "--collect-atstart=no"]
            counted = _run_child(common, prefix=prefix)
            totals = _callgrind_totals(Path(tmp))
        record["instructions"] = instructions(counted, totals)
        record["checks_callgrind"] = {k: counted[k] for k in ("measured_cycles", "fresh_ratio", "stale_outputs",
                                                              "bridge_mode", "bridge_cause", "streams_over_dds",
                                                              "ros_domain_id")}
    ins = record.get("instructions", {})
    if "total" in ins:
        record["instructions_per_cycle"] = {"total": round(ins["total"]), "robot_side": round(ins["robot_side"]),
                                            "by_part": {k: None if v is None else round(v)
                                                        for k, v in ins["by_part"].items()}}
        record["reference_ratio"] = ins["total"] / ins["reference"]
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
        if c.get("streams_over_dds"):
            out.append(f"{key}: streams published over DDS too (a subscriber outside the process on domain "
                       f"{c.get('ros_domain_id')}): {', '.join(c['streams_over_dds'])}")
    return out


WHAT = {"loopback": "the CAN master, emulated drives and board in the process",
        "can": "the CAN master over pty wires to the emulated drives' own process (not counted)",
        "ethercat": "SOEM (pysoem) to the emulated segment's own process on a veth pair (not counted)"}


def print_record(record: dict) -> None:
    tr = record["transport"]
    print(f"cycle-cost, transport {tr} ({WHAT[tr]}): the composed chain's cycle work (bridge, transport, board "
          f"read, sea_torque, imu_fusion, tau_z, controller, delivery), cycles by hand on a virtual clock, "
          f"{record['cycles']} cycles after {record['warmup']}")
    ins = record.get("instructions", {})
    if "total" in ins:
        budget = record.get("robot_side_budget")
        print(f"  instructions (callgrind) per cycle: total {ins['total'] / 1e3:.0f} k, robot side "
              f"{ins['robot_side'] / 1e3:.0f} k" + (f" (budget {budget / 1e3:.0f} k)" if budget else "")
              + f"; reference workload {ins['reference'] / 1e6:.3f} M (its two runs "
              f"{ins['reference_spread']:.2%} apart); cycle / reference {record['reference_ratio']:.3f}")
        print("  by part (exclusive): " + ", ".join(
            f"{k} {'-' if v is None else f'{v / 1e3:.0f} k'}" for k, v in ins["by_part"].items()))
        print(f"  the parts add up to {ins['sum_of_parts'] / 1e3:.0f} k ({ins['parts_vs_total']:+.1%} of the total; "
              f"the wrappers' own cost {ins['split_overhead'] / 1e3:.0f} k per cycle is among them)")
        if "not_measured" in ins:
            print(f"  emulated: {ins['not_measured']['emulated']}")
    else:
        print(f"  instructions: {ins.get('skipped', 'not measured')}")
    t = record.get("time")
    if t:
        print(f"  thread CPU (median of {t['blocks']} blocks of {t['cycles_per_block']} cycles, each beside a "
              f"reference run): {t['cycle_cpu_us']:.0f} us per cycle, reference {t['reference_cpu_us']:.0f} us; "
              f"cycle / reference {t['ratio']:.3f} (p10 {t['ratio_p10']:.3f}, p90 {t['ratio_p90']:.3f})")
        parts = t["by_part_us"]
        print("  by part (thread CPU, exclusive): " + ", ".join(f"{k} {v:.0f} us" for k, v in parts.items()))
        robot = sum(v for k, v in parts.items() if k != "emulated")
        print(f"  the robot's side (all but the emulated hardware): {robot:.0f} us of {sum(parts.values()):.0f} us")


if __name__ == "__main__":
    if "--child" in sys.argv[1:]:
        sys.exit(_child(sys.argv[1:]))
    sys.exit("use ebert-bench cycle-cost")
