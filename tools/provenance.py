"""Where a generated figure came from: the commit of the tree (and whether it had local
changes) that the tools scripts stamp on the files they write under docs/results/."""
from __future__ import annotations

from ebert_control import provenance


def commit(paths: tuple[str, ...] = ()) -> str:
    """The short commit of HEAD, marked when tracked files (under `paths`, default all) differ from it."""
    where = f" in {' or '.join(p + '/' for p in paths)}" if paths else ""
    return provenance.commit(paths, length=7, marker=f" (with uncommitted changes{where})")
