"""Where a result came from: the commit of the source tree this package runs from.

One lookup for every tool that stamps a figure, a table, a bag or a calibration file: the
short commit of HEAD, marked when tracked files (under `paths`, default all) differ from it,
or "unknown" outside a git checkout (an installed package) or without git.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent          # the repository holding this package


def _git(*args: str, root: Path = ROOT) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def commit(paths: tuple[str, ...] = (), length: int = 10, root: Path = ROOT, marker: str = "-dirty") -> str:
    """HEAD's short commit (`length` hex digits), + `marker` when tracked files under `paths`
    (default: all) differ from it; "unknown" when there is no commit to name."""
    head = _git("rev-parse", f"--short={length}", "HEAD", root=root)
    if not head:
        return "unknown"
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", *paths, root=root)
    return head + (marker if dirty else "")


def describe(root: Path = ROOT) -> str | None:
    """`git describe --always --dirty --tags`, or None outside a checkout."""
    return _git("describe", "--always", "--dirty", "--tags", root=root) or None
