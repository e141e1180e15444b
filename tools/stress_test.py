#!/usr/bin/env python3
"""The test suite on a busy machine: `make test-stress`.

Runs pytest over the given paths (default test/) RUNS times in a row while a spinning
process keeps one core busy, then prints every run's outcome and the failures per test.
The spinner is killed at the end whatever happens (a failed run, Ctrl-C, SIGTERM), and
exits by itself if this script is killed outright (it watches its parent).

    python tools/stress_test.py [--runs N] [--log-dir DIR] [PATH ...] [-- PYTEST ARGS]

Exit status: 0 when every run passed, 1 when a run failed, 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import collections
import os
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

# Spins until killed, or until its parent is gone.
SPINNER = ("import os, sys\nparent = os.getppid()\nsys.stdout.write('x')\nsys.stdout.flush()\n"
           "while os.getppid() == parent:\n    for _ in range(100000):\n        pass\n")


class Terminated(Exception):
    pass


def _on_sigterm(_signo, _frame):
    raise Terminated()


def start_spinner() -> subprocess.Popen:
    # its own session: a Ctrl-C meant for pytest does not reach it; this script kills it
    proc = subprocess.Popen([sys.executable, "-c", SPINNER], stdout=subprocess.PIPE, start_new_session=True)
    if proc.stdout.read(1) != b"x":
        raise RuntimeError("the spinner did not start")
    return proc


def stop_spinner(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def test_id(case: ET.Element) -> str:
    """pytest's node id from a junit testcase: classname 'test.test_x[.Class]' and name."""
    parts = case.get("classname", "").split(".")
    for k in range(len(parts), 0, -1):
        path = Path(*parts[:k]).with_suffix(".py")
        if (REPO / path).is_file():
            return "::".join([path.as_posix(), *parts[k:], case.get("name", "")])
    return f"{case.get('classname')}::{case.get('name')}"


def outcomes(junit: Path) -> tuple[collections.Counter, list[str]]:
    """(counts of passed/failed/error/skipped, ids of the failed and errored tests)."""
    counts, failed = collections.Counter(), []
    if not junit.is_file():
        return counts, failed
    for case in ET.parse(junit).getroot().iter("testcase"):
        kinds = {child.tag for child in case}
        if kinds & {"failure", "error"}:
            counts["failed" if "failure" in kinds else "error"] += 1
            failed.append(test_id(case))
        elif "skipped" in kinds:
            counts["skipped"] += 1
        else:
            counts["passed"] += 1
    return counts, failed


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    extra = []
    if "--" in argv:
        k = argv.index("--")
        argv, extra = argv[:k], argv[k + 1:]
    p = argparse.ArgumentParser(prog="stress_test.py", description="the test suite with one core kept busy, N times")
    p.add_argument("paths", nargs="*", default=["test"], help="what pytest runs (default: test)")
    p.add_argument("--runs", type=int, default=int(os.environ.get("STRESS_RUNS", "3")),
                   help="runs in a row (default 3, or $STRESS_RUNS)")
    p.add_argument("--log-dir", type=Path, default=None, help="where each run's junit XML goes (default: a temp dir)")
    args = p.parse_args(argv)
    if args.runs < 1:
        p.error(f"--runs must be at least 1, got {args.runs}")
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="ebert-stress-"))
    log_dir.mkdir(parents=True, exist_ok=True)

    signal.signal(signal.SIGTERM, _on_sigterm)
    failures = collections.Counter()
    summary = []
    spinner = None
    try:
        spinner = start_spinner()
        print(f"stress: {args.runs} run(s) of pytest {' '.join(args.paths + extra)}, one core kept busy "
              f"(spinner pid {spinner.pid}); junit XML in {log_dir}", flush=True)
        for run in range(1, args.runs + 1):
            junit = log_dir / f"run{run}.xml"
            t0 = time.monotonic()
            code = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                                    f"--junitxml={junit}", *args.paths, *extra], cwd=REPO)
            minutes, seconds = divmod(time.monotonic() - t0, 60)
            counts, failed = outcomes(junit)
            failures.update(failed)
            line = (f"run {run}/{args.runs}: exit {code}, {counts['passed']} passed, {counts['failed']} failed, "
                    f"{counts['error']} errors, {counts['skipped']} skipped in {int(minutes)}m{seconds:04.1f}s")
            summary.append((code, line))
            print(f"stress: {line}", flush=True)
    except (KeyboardInterrupt, Terminated):
        print("stress: interrupted", file=sys.stderr)
        return 1
    finally:
        if spinner is not None:
            stop_spinner(spinner)

    print(f"\nstress: {args.runs} run(s), one core kept busy")
    for _, line in summary:
        print(f"  {line}")
    if failures:
        print("failures per test:")
        for name, n in sorted(failures.items(), key=lambda kv: (-kv[1], kv[0])):
            print(f"  {n}/{args.runs}  {name}")
    passed = sum(code == 0 for code, _ in summary)
    print(f"{passed} of {args.runs} run(s) passed")
    return 0 if passed == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
