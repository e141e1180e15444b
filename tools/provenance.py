"""Where a generated figure came from: the commit of the tree (and whether it had local
changes) that the tools scripts stamp on the files they write under docs/results/."""
from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def commit(paths: tuple[str, ...] = ()) -> str:
    """The short commit of HEAD, marked when tracked files (under `paths`, default all) differ from it."""
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no", "--",
                                *paths], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    where = f" in {' or '.join(p + '/' for p in paths)}" if paths else ""
    return sha + (f" (with uncommitted changes{where})" if dirty else "")
