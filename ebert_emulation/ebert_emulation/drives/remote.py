"""The emulated drives (and sensor board) in a process of their own, behind pseudo-terminal
CAN wires: bridge.yaml `can.emulator: process`.

The drives then run by themselves as hardware does: they poll their wires, step the physics
on every SYNC and on their own clock when no SYNC comes, produce their heartbeats, and watch
the master's (0x1016): a bridge that dies (SIGKILL) or a cut wire stops the master heartbeat
and every drive applies its abort connection option. The process outlives its parent for
`LINGER` seconds, so a dead bridge's drives can be seen stopping.

Parent side: `spawn()`. Child side: `python -m ebert_emulation.drives.remote`, the spec pickled
on stdin (stdin stays open: EOF means the parent is gone), the wires' device paths as one
JSON line on stdout. SIGUSR1 cuts every wire, SIGUSR2 joins them again, SIGTERM ends.
Events (each drive's state changes, lost heartbeats, EMCYs) go as JSON lines to the file
named by the spec's `log` (monotonic clock, shared by every process on the machine).
"""
from __future__ import annotations

import json
import os
import pickle
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

from ebert_control.drives.cia402 import State

LINGER = 3.0          # s the drives keep running after their parent died
RT_PRIORITY = 10      # SCHED_FIFO priority of the drives' process (0: normal scheduling)
START_TIMEOUT = 30.0  # s for the child to come up (EDS parse, MuJoCo model)


@dataclass
class RemoteDrives:
    """Handle on the emulated drives' process."""

    process: subprocess.Popen
    ports: list[str]
    board_port: str
    log: str | None

    def cut(self) -> None:
        """Stop every wire (frames either way are lost)."""
        self.process.send_signal(signal.SIGUSR1)

    def reconnect(self) -> None:
        self.process.send_signal(signal.SIGUSR2)

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5.0)
        for f in (self.process.stdin, self.process.stdout):
            if f is not None:
                f.close()


def spawn(robot, settings: dict, plant: str, initial_theta, log: str | None = None) -> RemoteDrives:
    """Start the emulated drives' process; returns once its wires exist."""
    log = log or os.environ.get("EBERT_DRIVE_EMULATOR_LOG") or None
    spec = {"robot": robot, "settings": settings, "plant": plant, "theta0": list(map(float, initial_theta)),
            "log": log, "rt_priority": RT_PRIORITY}
    proc = subprocess.Popen([sys.executable, "-m", "ebert_emulation.drives.remote"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, env=dict(os.environ))
    proc.stdin.write(pickle.dumps(spec))
    proc.stdin.flush()
    ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT)
    line = proc.stdout.readline() if ready else b""
    if not line:
        proc.kill()
        proc.wait()
        raise RuntimeError(f"emulated drives' process did not start within {START_TIMEOUT:.0f} s "
                           f"(exit status {proc.returncode})")
    info = json.loads(line)
    return RemoteDrives(proc, info["buses"], info["board"], log)


class _Board:
    """The emulated board, dropping frames nobody reads instead of blocking the drives (a dead
    bridge leaves the board's pty full)."""

    def __init__(self, board):
        self.board = board
        self.port = board.port
        self.dropped = 0
        os.set_blocking(board.master_fd, False)

    def send(self, *args) -> None:
        try:
            self.board.send(*args)
        except BlockingIOError:
            self.dropped += 1

    def close(self) -> None:
        self.board.close()


def _serve() -> int:
    spec = pickle.load(sys.stdin.buffer)
    if spec.get("rt_priority"):
        # The drives stand in for hardware, which the host's scheduler does not delay: on a
        # loaded host a normally scheduled process can miss its 0x1016 check by a whole period.
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(spec["rt_priority"]))
        except OSError as exc:
            print(f"emulated drives: SCHED_FIFO {spec['rt_priority']} refused ({exc.strerror}): normal scheduling",
                  file=sys.stderr)
    from ebert_control.drives.canopen import assign_nodes
    from ebert_control.drives.drive_config import from_settings
    from ebert_emulation.board import BoardEmulator
    from ebert_emulation.plants import make_plant

    from .emulator import CanDriveEmulator
    from .pty_bus import PtyEndBus

    robot, settings = spec["robot"], spec["settings"]
    cfg = settings.can
    assignment = assign_nodes(cfg.buses, cfg.node_id_base)
    wires = [PtyEndBus(channel=b.channel) for b in cfg.buses]
    board = _Board(BoardEmulator())
    dt = 1.0 / settings.rate_hz
    emulator = CanDriveEmulator(wires, assignment, robot, make_plant(spec["plant"], robot), spec["theta0"], dt,
                                board=board, eds=from_settings(settings).eds)
    log = open(spec["log"], "a", buffering=1) if spec["log"] else None
    state = {"stop": False}

    def on_signal(signum, _frame):
        if signum == signal.SIGTERM:
            state["stop"] = True
        for w in wires:
            w.cut = signum == signal.SIGUSR1
        if log is not None and signum != signal.SIGTERM:
            log.write(json.dumps({"t": time.monotonic(), "event": "wires cut" if signum == signal.SIGUSR1
                                  else "wires joined"}) + "\n")

    for s in (signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(s, on_signal)
    signal.signal(signal.SIGINT, signal.SIG_IGN)          # the parent's Ctrl-C is the parent's
    sys.stdout.write(json.dumps({"buses": [w.port for w in wires], "board": board.port, "pid": os.getpid()}) + "\n")
    sys.stdout.flush()
    names = robot.joint_names
    fds = [w.fileno() for w in wires]
    stdin = sys.stdin.buffer.fileno()
    orphaned_at = None
    last_cycles, last_step = emulator.cycles, time.monotonic()
    while not state["stop"]:
        try:
            r, _, _ = select.select(fds + ([stdin] if orphaned_at is None else []), [], [], dt / 2)
        except InterruptedError:
            continue
        if stdin in r and not os.read(stdin, 4096):
            orphaned_at = time.monotonic()
            if log is not None:
                log.write(json.dumps({"t": orphaned_at, "event": "parent gone"}) + "\n")
        emulator.poll()
        now = time.monotonic()
        if emulator.cycles != last_cycles:
            last_cycles, last_step = emulator.cycles, now
        elif now - last_step > 3 * dt:
            emulator._step()                   # no SYNC: the drives' own clock moves the motors
            last_cycles, last_step = emulator.cycles, now
        if log is not None:
            for d in emulator.drives:
                for t, what in d.events:
                    log.write(json.dumps({"t": t, "node": d.node_id, "joint": names[d.joint], "event": what}) + "\n")
                d.events.clear()
        if orphaned_at is not None and now - orphaned_at > LINGER and (
                all(d.sm.state in (State.SWITCH_ON_DISABLED, State.FAULT) for d in emulator.drives)
                or now - orphaned_at > 10 * LINGER):
            break
    emulator.close()
    if log is not None:
        log.close()
    return 0


if __name__ == "__main__":
    sys.exit(_serve())
