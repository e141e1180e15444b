"""An emulated EtherCAT segment on a veth pair inside a network namespace of its own.

`EmulatedSegment` (the host side) creates the namespace and the veth pair (both ends inside
it: nothing touches the host's interfaces), starts the slave emulator in another process
(`python -m ebert_emulation.drives.ecat_segment`, run with `ip netns exec`) on one end, and
deletes the namespace again on close, also after a failure. The master opens the other end
from the host's network namespace: `EtherCatMaster(netns=...)` creates its socket inside the
namespace and nothing else of its process moves there.

The emulator process (SCHED_FIFO priority 10 by default: it stands in for hardware, which the
host's scheduler does not delay; about a quarter of a core at 1 kHz; its heap frozen once
built, so that no full collection pauses it) answers the frames (AF_PACKET, ethertype 0x88A4)
as twelve slaves (drives/ecat_slaves.py), hosts the sensor board on a pseudo-terminal (the
bridge opens it as the real board's port) and takes JSON commands on stdin (status, fault
injection: al_fault, pd_fault, drive_fault, deaf); it prints JSON lines on stdout: `stage`
lines for its start-up steps, `ready` with the scheduling it got, `event` lines (state
changes, watchdog expiries), `status` answers (with its longest loop gap and the frames a
deaf spell left unanswered). Its stderr is read continuously (the last lines kept for error
messages). It exits when its stdin closes.
While the segment runs, one SCHED_IDLE spinner per CPU keeps the CPUs out of idle
(`keep_awake`, see _keep_awake).

Starting, the host waits for the emulator's work, not for a fixed time: until `ready`, as
long as the process lives and its CPU time grows (START_CPU_BUDGET seconds of it at most, and
at most START_STALL seconds without any), so that a loaded machine makes the start slower,
never a failure. An emulator that exits or stalls before `ready` is EmulatorFailed, naming
its exit status, the step it reached and its stderr's tail; `start_figures` holds the
start's wall and CPU seconds per step and the load, and `slow_start` describes a start that
waited for the CPU far longer than it used it. EBERT_ECAT_EMULATOR_FAIL (`start`: exit at
start with an error; `ready`: exit just after `ready`) makes the emulator fail on purpose.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

from ebert_control.robot import N_JOINTS

MASTER_IF, SLAVE_IF = "ecat0", "ecat1"


FAIL_ENV = "EBERT_ECAT_EMULATOR_FAIL"         # start | ready: the emulator fails on purpose
START_CPU_BUDGET = 20.0       # s of the emulator's CPU time to `ready` (about 0.5 s on a 2-core VM)
START_STALL = 20.0            # s without CPU time or a step of the emulator before `ready`: stalled
SLOW_START_RATIO = 5.0        # wall / CPU seconds of a start above which it is reported as slow


class SegmentError(RuntimeError):
    """The segment cannot run: a capability is missing, or its emulator failed."""


class SegmentUnavailable(SegmentError):
    """Network namespaces or raw sockets are not available here (the reason is the message)."""


class EmulatorFailed(SegmentError):
    """The slave emulator exited or stalled before it was ready, or died while the segment ran
    (the message names its exit status and the tail of its stderr)."""


def unavailable_reason() -> str | None:
    """Why an emulated segment cannot run here, or None (decided before anything starts)."""
    if os.geteuid() != 0:
        return "network namespaces and raw sockets need root (CAP_NET_ADMIN, CAP_NET_RAW, CAP_SYS_ADMIN)"
    if not os.path.exists("/proc/self/ns/net"):
        return "this kernel has no network namespaces (/proc/self/ns/net is missing)"
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed"
    try:
        import pysoem  # noqa: F401 - imported to learn whether it loads
    except ImportError as exc:
        return f"pysoem is not installed ({exc})"
    return None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
    if check and proc.returncode != 0:
        raise SegmentUnavailable(f"`ip {' '.join(args)}` failed: {proc.stderr.strip()}")
    return proc


class _Board:
    """The sensor board on a pty whose master end this process was given (the segment's owner
    keeps the pty, so it outlives this process like a separate device). Writes never block:
    with no reader (the bridge is gone) frames are dropped instead of stopping the drives."""

    def __init__(self, fd: int, slave_fd: int):
        self.fd = fd
        os.set_blocking(fd, False)
        # poll(2) on the slave end moves what was written to the reader's queue before it
        # answers (as ebert_emulation.board.BoardEmulator does): a frame is readable once sent,
        # however long the host keeps the pty's kernel worker waiting
        self._hand_over = select.poll()
        self._hand_over.register(slave_fd, select.POLLIN)
        self.seq = 0
        self.dropped = 0

    def send(self, t_us, q, gyro, accel) -> None:
        from ebert_control.boards.protocol import encode_sample

        try:
            os.write(self.fd, encode_sample(self.seq, t_us, q, gyro, accel))
        except BlockingIOError:
            self.dropped += 1
        self._hand_over.poll(0)
        self.seq = (self.seq + 1) & 0xFFFF

    def close(self) -> None:
        pass


def _open_board_pty() -> tuple[int, int, str]:
    """A raw, echo-free pseudo-terminal pair, as the sensor board's USB CDC port looks to the bridge."""
    import termios
    import tty

    master_fd, slave_fd = os.openpty()
    tty.setraw(slave_fd)
    attrs = termios.tcgetattr(slave_fd)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(slave_fd, termios.TCSANOW, attrs)
    return master_fd, slave_fd, os.ttyname(slave_fd)


# ---- the emulator process ---------------------------------------------------------------------

class _Wire:
    """What happens on the emulator's end of the cable besides the slaves: an injected deaf
    spell (no frame answered for a while, as when a cable is disturbed or the slaves' host
    stalls) and the emulator loop's own gaps, which show when this process was not scheduled."""

    GAP = 0.005                                      # s: a loop iteration this long apart is counted

    def __init__(self):
        self.armed: tuple[int, int, float] | None = None     # (register, countdown, seconds)
        self.deaf_until = 0.0
        self.ignored = 0
        self.max_gap = 0.0
        self.gaps = 0
        self._last = None

    def arm(self, register: int, after: int, seconds: float) -> None:
        """The `after`-th FPWR to `register` from now on, and every frame for `seconds` from it,
        go unanswered."""
        if after < 1 or seconds <= 0:
            raise ValueError(f"deaf: after {after} and ms {seconds * 1e3:g} must be positive")
        self.armed = (register, after, seconds)

    def deaf(self, frame: bytes, now: float) -> bool:
        if self.armed is not None:
            from .ecat_slaves import Segment

            register, left, seconds = self.armed
            if Segment.first_write_to(frame) == register:
                if left == 1:
                    self.armed = None
                    self.deaf_until = now + seconds
                else:
                    self.armed = (register, left - 1, seconds)
        if now < self.deaf_until:
            self.ignored += 1
            return True
        return False

    def loop(self, now: float) -> None:
        if self._last is not None:
            gap = now - self._last
            self.max_gap = max(self.max_gap, gap)
            self.gaps += gap >= self.GAP
        self._last = now

    def status(self) -> dict:
        return {"ignored_frames": self.ignored, "max_loop_gap_ms": round(self.max_gap * 1e3, 2),
                "loop_gaps_over_5ms": self.gaps}


def _stage(name: str) -> None:
    sys.stdout.write(json.dumps({"stage": name, "cpu_s": round(time.process_time(), 3)}) + "\n")
    sys.stdout.flush()


def serve(args) -> int:
    _stage("interpreter")
    from ebert_control.realtime import freeze_heap
    from ebert_control.robot import default
    from ebert_emulation.plants import make_plant

    from .ecat_slaves import ETHERTYPE, Segment

    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETHERTYPE))
    sock.bind((args.ifname, ETHERTYPE))
    sock.setblocking(False)
    _stage("imported")
    robot = default()
    board = _Board(args.board_fd, args.board_slave_fd)
    identity = {"vendor_id": args.vendor_id, "product_code": args.product_code, "revision": args.revision}
    seg = Segment(robot, make_plant(args.plant, robot), identity, args.slaves, board=board)
    wire = _Wire()
    out = sys.stdout

    def emit(obj) -> None:
        out.write(json.dumps(obj) + "\n")
        out.flush()

    freeze_heap()                                    # hardware does not pause to collect garbage
    emit({"ready": True, "pid": os.getpid(), "ifname": args.ifname, "scheduling": args.scheduling,
          "cpu_s": round(time.process_time(), 3)})
    if os.environ.get(FAIL_ENV) == "ready":
        print(f"ecat_segment: exiting after ready ({FAIL_ENV}=ready)", file=sys.stderr)
        return 3
    stdin = sys.stdin.fileno()
    os.set_blocking(stdin, False)
    pending = b""
    fds = [sock, stdin]
    while True:
        r, _, _ = select.select(fds, [], [], 0.0005)
        now = time.monotonic()
        wire.loop(now)
        if sock in r:
            while True:
                try:
                    data, addr = sock.recvfrom(2048)
                except BlockingIOError:
                    break
                except OSError:
                    break                            # the link went down: nothing arrives
                if addr[2] == socket.PACKET_OUTGOING or wire.deaf(data, now):
                    continue
                reply = seg.process(bytearray(data), now)
                if reply is not None:
                    try:
                        sock.send(reply)
                    except OSError:
                        pass                         # link down: the frame is lost, as on a cable
        if stdin in r:
            try:
                chunk = os.read(stdin, 65536)
            except BlockingIOError:
                chunk = None
            if chunk == b"":
                board.close()
                return 0                             # the controlling side is gone
            pending += chunk or b""
            while b"\n" in pending:
                line, pending = pending.split(b"\n", 1)
                if line.strip():
                    emit(_command(seg, wire, json.loads(line)))
        seg.tick(now)
        for ev in seg.drain_events():
            emit({"event": ev, "t": now})


def _command(seg, wire: _Wire, cmd: dict) -> dict:
    from .ecat_slaves import AL_STATES, al_name

    kind = cmd.get("cmd")
    if kind == "status":
        return {"status": dict(seg.status(), **wire.status()), "id": cmd.get("id")}
    if kind == "deaf":
        try:
            wire.arm(int(cmd["register"]), int(cmd.get("after", 1)), float(cmd["ms"]) / 1e3)
        except (KeyError, ValueError) as exc:
            return {"error": f"deaf: {exc}", "id": cmd.get("id")}
        return {"ok": kind, "id": cmd.get("id")}
    slave = seg.slaves[int(cmd["slave"])]
    if kind == "al_fault":                           # the slave leaves its state by itself
        state = {al_name(s): s for s in AL_STATES}[cmd.get("state", "SAFE-OP")]
        slave.fault(state, int(cmd.get("code", 0)), "application")
    elif kind == "pd_fault":                         # the slave stops taking part in process data
        slave.pd_fault = bool(cmd.get("on", True))
    elif kind == "drive_fault":
        seg.drives.inject_fault(slave.drive.joint, int(cmd.get("code", 0x2310)))
    else:
        return {"error": f"unknown command {kind!r}", "id": cmd.get("id")}
    return {"ok": kind, "id": cmd.get("id")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="ecat_segment", description="emulated EtherCAT slaves on a raw interface")
    p.add_argument("--ifname", required=True)
    p.add_argument("--slaves", type=int, default=N_JOINTS)
    p.add_argument("--vendor-id", type=lambda v: int(v, 0), required=True)
    p.add_argument("--product-code", type=lambda v: int(v, 0), required=True)
    p.add_argument("--revision", type=lambda v: int(v, 0), default=1)
    p.add_argument("--plant", default="rigid")
    p.add_argument("--board-fd", type=int, required=True, help="master end of the sensor board's pty")
    p.add_argument("--board-slave-fd", type=int, required=True, help="its slave end (polled after each frame)")
    p.add_argument("--rt-priority", type=int, default=0,
                   help="SCHED_FIFO priority of this process (0: normal scheduling)")
    args = p.parse_args(argv)
    if os.environ.get(FAIL_ENV) == "start":
        raise RuntimeError(f"ecat_segment: failing at start ({FAIL_ENV}=start)")
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    args.scheduling = "normal"
    if args.rt_priority:
        # The emulator stands in for hardware, which the host's scheduler does not delay.
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
            args.scheduling = f"SCHED_FIFO {args.rt_priority}"
        except OSError as exc:
            args.scheduling = f"normal (SCHED_FIFO {args.rt_priority} refused: {exc.strerror})"
    return serve(args)


# ---- the host side ----------------------------------------------------------------------------

# Spins at SCHED_IDLE on one CPU (argv[1]) until killed or until its parent is gone.
KEEP_AWAKE = ("import os, sys\nparent = os.getppid()\nos.sched_setaffinity(0, {int(sys.argv[1])})\n"
              "os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))\n"
              "while os.getppid() == parent:\n    for _ in range(100000):\n        pass\n")


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of a live process, None once it has exited (or is a zombie)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    if fields[0] in ("Z", "X"):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _keep_awake() -> list[subprocess.Popen]:
    """One SCHED_IDLE spinner per CPU this process may use, so that no CPU halts while the
    slaves run. On a virtual machine a halted vCPU can wake late: once, on an idle 2-vCPU VM,
    the SCHED_FIFO emulator's 0.5 ms waits ended 3-23 ms late about twice a second (40 times
    in 20 s), which the master sees as frames lost, against twice in 20 s with the spinners
    and once with a busy core; at other times the late wake-ups did not occur with or without
    them. A SCHED_IDLE thread yields to any other thread at once, so the spinners take only
    time nothing else wants."""
    return [subprocess.Popen([sys.executable, "-c", KEEP_AWAKE, str(cpu)], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for cpu in sorted(os.sched_getaffinity(0))]


class EmulatedSegment:
    """Namespace + veth pair + emulator process; a context manager that always cleans up.
    Entry point `ethercat` of group ebert_control.segments (ebert-up --emulated-segment)."""

    Unavailable = SegmentError                   # what construction and start() raise where it cannot run

    def __init__(self, slaves: int = N_JOINTS, identity: dict | None = None, plant: str = "rigid",
                 rt_priority: int = 10, keep_awake: bool = True):
        from ebert_control import config

        why = unavailable_reason()
        if why:
            raise SegmentUnavailable(why)
        self.identity = dict(identity or config.as_dict(config.load("bridge").ethercat.identity))
        self.slaves = slaves
        self.plant = plant
        self.start_figures: dict = {}
        self.slow_start = ""
        self.rt_priority = rt_priority
        self.keep_awake = keep_awake
        self.scheduling = ""
        self._awake: list[subprocess.Popen] = []
        self._stderr: collections.deque[str] = collections.deque(maxlen=50)
        self.netns = f"ebert-ecat-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        self.master_if, self.slave_if = MASTER_IF, SLAVE_IF
        self.proc: subprocess.Popen | None = None
        self.board_port = ""
        self.events: list[tuple[float, str]] = []
        self._replies: dict[int, dict] = {}
        self._cv = threading.Condition()
        self._next_id = 0
        self._created = False

    # ---- set-up / tear-down ----
    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()

    @staticmethod
    def remove_stale() -> list[str]:
        """Delete the namespaces of segments whose creating process is gone (killed before its
        clean-up ran); never one whose creator still runs."""
        gone = []
        for line in _ip("netns", "list", check=False).stdout.splitlines():
            name = line.split()[0] if line.split() else ""
            parts = name.split("-")
            if len(parts) == 4 and name.startswith("ebert-ecat-") and parts[2].isdigit() \
                    and not os.path.exists(f"/proc/{parts[2]}"):
                _ip("netns", "del", name, check=False)
                gone.append(name)
        return gone

    def start(self) -> None:
        self.remove_stale()
        _ip("netns", "add", self.netns)
        self._created = True
        _ip("-n", self.netns, "link", "add", self.master_if, "type", "veth", "peer", "name", self.slave_if)
        for name in (self.master_if, self.slave_if, "lo"):
            _ip("-n", self.netns, "link", "set", name, "up")
        for name in ("all", "default", self.master_if, self.slave_if):   # no IPv6 chatter on the segment
            subprocess.run(["ip", "netns", "exec", self.netns, "sysctl", "-q", "-w",
                            f"net.ipv6.conf.{name}.disable_ipv6=1"], capture_output=True, timeout=10)
        if self.keep_awake:
            self._awake = _keep_awake()
        self.start_emulator()

    def start_emulator(self) -> None:
        cmd = ["ip", "netns", "exec", self.netns, sys.executable, "-m", "ebert_emulation.drives.ecat_segment",
               "--ifname", self.slave_if, "--slaves", str(self.slaves),
               "--vendor-id", hex(self.identity["vendor_id"]), "--product-code", hex(self.identity["product_code"]),
               "--revision", hex(self.identity.get("revision", 1)), "--plant", self.plant,
               "--rt-priority", str(self.rt_priority)]
        if not self.board_port:
            self._pty_master, self._pty_slave, self.board_port = _open_board_pty()
        cmd += ["--board-fd", str(self._pty_master), "--board-slave-fd", str(self._pty_slave)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, bufsize=1, env=dict(os.environ),
                                     pass_fds=(self._pty_master, self._pty_slave))
        ready: dict = {}
        stages: list[tuple[str, float, float]] = []          # (step, wall s since the start, its CPU s)
        got = threading.Event()
        t0 = time.monotonic()

        def reader(proc=self.proc):
            for line in proc.stdout:
                try:
                    msg = json.loads(line)
                except ValueError:
                    continue
                if msg.get("ready"):
                    ready.update(msg)
                    got.set()
                elif "stage" in msg:
                    stages.append((msg["stage"], time.monotonic() - t0, float(msg.get("cpu_s", 0.0))))
                elif "event" in msg:
                    with self._cv:
                        self.events.append((msg["t"], msg["event"]))
                        self._cv.notify_all()
                elif msg.get("id") is not None:
                    with self._cv:
                        self._replies[msg["id"]] = msg
                        self._cv.notify_all()
            got.set()

        def drain(proc=self.proc, tail=self._stderr):
            for line in proc.stderr:                 # never left to fill the pipe and block the slaves
                tail.append(line.rstrip("\n"))

        threading.Thread(target=reader, daemon=True, name="ecat-segment-reader").start()
        self._drain_thread = threading.Thread(target=drain, daemon=True, name="ecat-segment-stderr")
        self._drain_thread.start()
        # the emulator's start-up work, not a fixed time: wait while it lives and makes progress
        cpu, progress_at, seen = 0.0, t0, 0
        while not got.wait(0.05):
            now, used = time.monotonic(), _cpu_seconds(self.proc.pid)
            if used is None:
                break                                # gone: reported below
            if used > cpu or len(stages) > seen:
                cpu, progress_at, seen = max(cpu, used), now, len(stages)
            if cpu > START_CPU_BUDGET or now - progress_at > START_STALL:
                break
        wall = time.monotonic() - t0
        cpu = ready.get("cpu_s", _cpu_seconds(self.proc.pid) or cpu)
        self.start_figures = {"wall_s": round(wall, 3), "cpu_s": round(float(cpu), 3),
                              "stages": [(n, round(w, 3), c) for n, w, c in stages],
                              "loadavg": os.getloadavg()}
        if not ready:
            step = stages[-1][0] if stages else "none (it exited or stalled before its first)"
            if got.is_set():                         # its stdout closed: it is exiting
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    pass
            if self.proc.poll() is None:
                why = (f"still running after {wall:.1f} s, {cpu:.2f} s of CPU (budget {START_CPU_BUDGET:g} s, "
                       f"{START_STALL:g} s without progress allowed): killed")
                self.proc.kill()
                self.proc.wait(timeout=10)
            else:
                why = f"exited with status {self.proc.returncode} after {wall:.1f} s"
            self._drain_thread.join(2.0)
            raise EmulatorFailed(f"the slave emulator did not start: {why}; last step reached: {step}; "
                                 f"load {self.start_figures['loadavg'][0]:.1f}; stderr ends:\n"
                                 f"{self.stderr_tail().strip()[-1500:]}")
        if wall > SLOW_START_RATIO * max(float(cpu), 0.2):
            self.slow_start = (f"slow start of the slave emulator: ready after {wall:.1f} s of wall time for "
                               f"{float(cpu):.2f} s of CPU (steps: " +
                               ", ".join(f"{n} at {w:.1f} s" for n, w, _ in stages) +
                               f"; load {self.start_figures['loadavg'][0]:.1f})")
        self.pid = ready["pid"]
        self.scheduling = ready.get("scheduling", "")

    def check_alive(self) -> None:
        """Raise EmulatorFailed, naming the exit status and stderr's tail, if the emulator died."""
        if self.proc is not None and self.proc.poll() is not None:
            self._drain_thread.join(2.0)
            raise EmulatorFailed(f"the slave emulator exited with status {self.proc.returncode} while the "
                                 f"segment ran; stderr ends:\n{self.stderr_tail().strip()[-1500:]}")

    def stderr_tail(self) -> str:
        """The emulator's last lines on stderr."""
        return "\n".join(self._stderr)

    def close(self) -> None:
        for proc in self._awake:
            proc.kill()
            proc.wait()
        self._awake = []
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        if self._created:
            _ip("netns", "del", self.netns, check=False)
            self._created = False
        if self.board_port:
            for fd in (self._pty_master, self._pty_slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self.board_port = ""

    # ---- what the bridge needs ----
    def bridge_settings(self, settings):
        """Bridge settings pointing the EtherCAT transport and the board at this segment."""
        from ebert_control import config

        return config.with_values(settings, {"transport": "ethercat", "ethercat.ifname": self.master_if,
                                             "ethercat.netns": self.netns, "ethercat.expected_slaves": self.slaves,
                                             "sensor_board.port": self.board_port})

    def write_bridge_yaml(self, settings, path: Path) -> Path:
        from ebert_control import config

        config.write_yaml(Path(path), self.bridge_settings(settings))
        return Path(path)

    # ---- control ----
    def command(self, timeout: float = 5.0, **cmd) -> dict:
        with self._cv:
            self._next_id += 1
            ident = self._next_id
        cmd["id"] = ident
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        end = time.monotonic() + timeout
        with self._cv:
            while ident not in self._replies:
                left = end - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise TimeoutError(f"the slave emulator did not answer {cmd}")
                self._cv.wait(left)
            return self._replies.pop(ident)

    def status(self) -> dict:
        return self.command(cmd="status")["status"]

    def wait_status(self, predicate, timeout: float, what: str) -> dict:
        """Poll the emulator's status until predicate(status) holds; fails naming what it saw."""
        end = time.monotonic() + timeout
        st = self.status()
        while not predicate(st):
            if time.monotonic() > end:
                raise AssertionError(f"{what}: not reached within {timeout:.1f} s; slaves: " + "; ".join(
                    f"{s['pos']} {s['al_state']}{'+E' if s['al_error'] else ''} 0x{s['al_code']:04X} {s['drive']}"
                    for s in st["slaves"]))
            time.sleep(0.01)
            st = self.status()
        return st

    def deaf(self, register: int, after: int = 1, ms: float = 50.0) -> None:
        """From the `after`-th FPWR to `register` on (0x1000: a mailbox request; 0x0420: the SM
        watchdog time), no frame is answered for `ms`."""
        reply = self.command(cmd="deaf", register=register, after=after, ms=ms)
        if "error" in reply:
            raise ValueError(reply["error"])

    def set_link(self, up: bool, which: str | None = None) -> None:
        _ip("-n", self.netns, "link", "set", which or self.slave_if, "up" if up else "down")

    def kill_emulator(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)


if __name__ == "__main__":
    sys.exit(main())
