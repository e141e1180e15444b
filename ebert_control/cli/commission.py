"""ebert-commission: the guided, resumable first-day sequence (docs/commissioning.md).

  ebert-commission                          # every step not yet done, in order
  ebert-commission zero imu                 # these steps (again), in order
  ebert-commission --status                 # what is done, what was refused and why
  ebert-commission directions --yes-step directions    # scripted: the go given up front
  ebert-commission --fake sim               # against the in-process loopback transport (emulated
                                            # drives, simulated plant; ebert_emulation) instead of a running bridge

Steps: drives, zero, imu (no motion) and directions (moves every joint by 0.05 rad, one at a
time). A moving step enables the drives only after the user's go: typed `go` at the prompt,
or --yes-step NAME; without a terminal and without --yes-step it is refused. The drives are
enabled through the hardware_bridge node's ~/enable (its limits and watchdogs in force) and
disabled through ~/disable when the step ends or fails. Results go into the state file
(--state) after every step and into the calibration file (--out) after every successful step;
a step outside its plausible bounds is refused with the reason (exit 1) and writes nothing.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from ..errors import EXIT_INVALID, UsageError, main_guard
from ..identification import commission as C
from ..params import PLANTS
from ..robot import calibration_path, load

PROMPT = "Step {step} MOVES the robot: {what}. Keep clear, hand on the e-stop. Type go to continue: "
WHAT = {"directions": "every joint in turn by +0.05 rad over 0.3 s and back, drives enabled"}


def confirm_factory(yes_steps, stdin=None, stdout=None):
    stdin, stdout = stdin or sys.stdin, stdout or sys.stdout

    def confirm(step: str) -> None:
        if step in yes_steps:
            return
        if not stdin.isatty():
            raise C.CommissionError(f"step {step} moves the robot and needs the user's go: run it in a terminal "
                                    f"or pass --yes-step {step}")
        stdout.write(PROMPT.format(step=step, what=WHAT.get(step, "drives enabled")))
        stdout.flush()
        if stdin.readline().strip().lower() != "go":
            raise C.CommissionError(f"step {step}: no go given; nothing moved")
    return confirm


def write_calibration(out: Path, state: C.State, robot) -> None:
    from .identify import existing
    from .identify import write_calibration as write

    cal = existing(out, robot.name)
    cal.update(C.calibration_sections(state, robot))
    cal.setdefault("report", {})["commission"] = {k: {kk: vv for kk, vv in v.items() if kk != "result"}
                                                  for k, v in state.data["steps"].items()}
    write(out, cal)


def run_steps(rig: C.Rig, robot, state: C.State, steps, pose: str, confirm, out: Path | None, log=print) -> int:
    """Run `steps` in order; returns 0, or EXIT_INVALID at the first refused step (the others
    are not run: each needs the previous ones)."""
    for step in steps:
        try:
            if step in C.MOVING:
                confirm(step)
            result = C.STEP_FUNCTIONS[step](rig, robot, pose)
        except C.CommissionError as exc:
            state.record(step, "refused", reason=str(exc), measured=exc.measured)
            log(f"ebert-commission: step {step} refused: {exc}")
            return EXIT_INVALID
        state.record(step, "ok", result)
        log(f"ebert-commission: step {step} done")
        if out is not None:
            write_calibration(out, state, robot)
    return 0


def _status(state: C.State) -> str:
    lines = [f"state file {state.path}"]
    for step in C.STEPS:
        e = state.data["steps"].get(step)
        reason = f": {e['reason']}" if e is not None and e.get("reason") else ""
        lines.append(f"  {step:11s} " + ("not run" if e is None else f"{e['status']} {e['time']}{reason}"))
    return "\n".join(lines)


# a ROS node name, absolute or relative, with namespaces (rcl's rules for the tokens)
NODE_NAME = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def check_arguments(args) -> None:
    """What the arguments name, before anything is read or started (UsageError)."""
    if not NODE_NAME.fullmatch(args.bridge):
        hint = " (it names the running bridge node, not a file)" if "." in args.bridge else ""
        raise UsageError(f"--bridge {args.bridge}: not a ROS node name such as /hardware_bridge{hint}")
    if args.status and args.state and not Path(args.state).is_file():
        raise UsageError(f"--state {args.state}: no such state file" if not Path(args.state).exists() else
                         f"--state {args.state}: not a file")


def _main(args) -> int:
    check_arguments(args)
    robot = load(args.robot)
    state = C.State(args.state or Path("runs") / f"commission_{robot.name}.json", robot.name)
    if args.status:
        print(_status(state))
        return 0
    unknown = [s for s in args.steps if s not in C.STEPS]
    if unknown:
        raise UsageError(f"unknown step {unknown[0]!r} (steps: {', '.join(C.STEPS)})")
    bad_yes = [s for s in args.yes_step if s not in C.MOVING]
    if bad_yes:
        raise UsageError(f"--yes-step {bad_yes[0]}: not a moving step (moving: {', '.join(sorted(C.MOVING))})")
    steps = [s for s in C.STEPS if s in args.steps] if args.steps else [s for s in C.STEPS if not state.done(s)]
    out = Path(args.out) if args.out else calibration_path(robot.name)
    if not steps:
        print(_status(state))
        print("ebert-commission: every step is done (name a step to run it again)")
        return 0
    rig = _rig(args, robot)
    try:
        return run_steps(rig, robot, state, steps, args.pose, confirm_factory(set(args.yes_step)), out)
    finally:
        close = getattr(rig, "close", None)
        if close:
            close()


def _rig(args, robot):
    from ..identification.rigs import BridgeRig, RosRig, StepClock

    if args.fake:
        from .. import config
        from ..bridge.core import Bridge
        from ..drives.transports import open_board, open_transport

        clock = StepClock()
        settings = config.load("bridge")
        transport = open_transport("loopback", settings, robot, plant=args.fake, clock=clock)
        try:
            board = open_board(settings, transport)
        except BaseException:
            transport.close()
            raise
        bridge = Bridge(robot, settings, transport, board, clock, clock.advance)
        rig = BridgeRig(bridge, clock)
        rig.close = bridge.shutdown                  # drives disabled, then the transport and its emulator closed
        return rig
    return RosRig(args.bridge)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ebert-commission", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("steps", nargs="*", help=f"steps to run ({', '.join(C.STEPS)}; default: those not done)")
    ap.add_argument("--state", help="state file (default runs/commission_<robot>.json)")
    ap.add_argument("--out", help="calibration file (default config/calibration/<robot>.yaml)")
    ap.add_argument("--pose", choices=C.POSES, default="jig", help="the known pose of the static steps")
    ap.add_argument("--yes-step", action="append", default=[], metavar="NAME",
                    help="the go for moving step NAME, given up front (scripted runs)")
    ap.add_argument("--status", action="store_true", help="show the state and exit")
    ap.add_argument("--robot", help="robot description (default config/robot.yaml)")
    ap.add_argument("--bridge", default="/hardware_bridge", help="the hardware_bridge node's name")
    ap.add_argument("--fake", choices=PLANTS,              # the hardware_bridge's loopback plants
                    help="run against the in-process loopback with this plant instead of a running bridge")
    args = ap.parse_args(argv)
    return main_guard("ebert-commission", _main, args)


if __name__ == "__main__":
    sys.exit(main())
