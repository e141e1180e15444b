"""The error convention of every eBert tool and node (ROS-free).

- Bad input (a configuration file, an argument value, an output path) is refused with one
  line naming what was wrong (file, key, option, value) and why, exit status 2, before any
  work starts: `check_*` below are those checks.
- Ctrl-C: exit status 130 after the tool has written what finished (`interrupted`).
- A closed stdout (`ebert-modes linear | head`) ends the tool quietly, status 141 (as a
  process killed by SIGPIPE).
- An error raised in a worker process reaches the parent as one picklable exception
  (`in_worker`), so a process pool never hangs on an exception it cannot re-create.

`main_guard(prog, func)` applies the convention around a CLI's body. EBERT_TRACEBACK=1
re-raises instead, for debugging.
"""
from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from .schema import ConfigError

T = TypeVar("T")

EXIT_USAGE = 2
EXIT_INVALID = 1          # the run finished but its result cannot be stood behind
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141


class UsageError(ValueError):
    """A bad argument, path or value; the message names it and says why."""

    def __reduce__(self) -> tuple[type, tuple[str]]:
        return (type(self), (str(self),))


class WorkerError(RuntimeError):
    """An unexpected exception in a worker process: its type, message and traceback as text."""

    def __reduce__(self) -> tuple[type, tuple[str]]:
        return (type(self), (str(self),))


# ---- checks made before any work ----------------------------------------------------------

def check_positive(option: str, value: float, unit: str = "") -> float:
    if not value > 0:                                  # also refuses NaN
        raise UsageError(f"{option} {value:g}: must be positive{' (' + unit + ')' if unit else ''}")
    return value


def check_at_least(option: str, value: int, minimum: int = 1) -> int:
    if value < minimum:
        raise UsageError(f"{option} {value}: must be at least {minimum}")
    return value


def check_range(option: str, value: float, low: float, high: float, unit: str = "", low_open: bool = True) -> float:
    """low < value <= high (low <= value with low_open=False)."""
    ok = (low < value if low_open else low <= value) and value <= high
    if not ok:
        lb = "(" if low_open else "["
        raise UsageError(f"{option} {value:g}: must be in {lb}{low:g}, {high:g}]{' ' + unit if unit else ''}")
    return value


def _probe_writable(directory: Path, what: str) -> None:
    probe = directory / f".ebert_write_test_{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"{what}: cannot write in {directory}: {exc.strerror or exc}") from None


def check_output_dir(option: str, path: str | os.PathLike[str]) -> Path:
    """An output directory: created if missing, refused if it cannot be created or written."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {p}: exists and is not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{option} {p}: cannot create the directory: {exc.strerror or exc}") from None
    _probe_writable(p, f"{option} {p}")
    return p


def check_output_file(option: str, path: str | os.PathLike[str]) -> Path:
    """An output file: its directory must exist and be writable; the file itself not a directory."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{option} {p}: is a directory, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {p}: directory {parent} does not exist")
    _probe_writable(parent, f"{option} {p}")
    return p


# ---- reporting -----------------------------------------------------------------------------

def one_line(exc: BaseException) -> str:
    """The message of an expected error as one line."""
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else ""
        return f"{where}: {exc.strerror}" if where else exc.strerror
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def in_worker(func: Callable[..., T], *args: object) -> tuple[str, T | BaseException]:
    """Call func(*args) in a worker process and return ("ok", result) or ("error", exc):
    expected errors (ConfigError, UsageError, ValueError, OSError) as UsageError with their
    one-line message, anything else as WorkerError with its traceback; both pickle."""
    try:
        return "ok", func(*args)
    except KeyboardInterrupt:
        raise
    except ConfigError as exc:
        return "error", _crossing(exc)
    except (UsageError, ValueError, OSError) as exc:
        return "error", UsageError(one_line(exc))
    except BaseException as exc:  # noqa: BLE001 - everything else crosses as text
        return "error", WorkerError(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")


def _crossing(exc: BaseException) -> BaseException:
    """exc if the parent can re-create it from its pickle, else a UsageError with its message
    (an exception the parent cannot unpickle would break the pool's result thread)."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - any failure to round-trip
        return UsageError(one_line(exc))


def interrupted(prog: str, resume: str = "") -> int:
    """Report Ctrl-C (after the caller wrote what finished); returns EXIT_INTERRUPTED."""
    print(f"{prog}: interrupted" + (f"; resume with: {resume}" if resume else ""), file=sys.stderr)
    return EXIT_INTERRUPTED


def _broken_pipe() -> int:
    # stdout's reader has gone: point stdout at /dev/null so the interpreter's final flush is quiet
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_BROKEN_PIPE


def main_guard(prog: str, func: Callable[..., int], *args: object) -> int:
    """Run a CLI body with the convention: expected errors -> one line, exit 2; Ctrl-C -> 130;
    closed stdout -> 141. Unexpected exceptions keep their traceback (they are defects)."""
    if os.environ.get("EBERT_TRACEBACK"):
        return func(*args)
    try:
        status = func(*args)
        sys.stdout.flush()                              # a closed pipe shows up here, not at exit
        return status
    except BrokenPipeError:
        return _broken_pipe()
    except KeyboardInterrupt:
        return interrupted(prog)
    except (ConfigError, UsageError) as exc:
        print(f"{prog}: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except WorkerError as exc:
        print(f"{prog}: a worker failed: {exc}", file=sys.stderr)
        return 1
    except (ValueError, OSError) as exc:
        print(f"{prog}: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
