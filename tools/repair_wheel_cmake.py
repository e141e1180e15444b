"""Rewrite the build-machine paths baked into the ROS 2 wheels' exported CMake targets.

The ros-jazzy-* wheels export include directories of the machine that built them
(/opt/python/cp311-cp311/...). CMake refuses imported targets whose include paths do
not exist, so building an interface package against the venv fails until those paths
point at this interpreter's headers and this numpy's headers. Idempotent.

Usage: python tools/repair_wheel_cmake.py PREFIX
"""
from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PYTHON = "/opt/python/cp311-cp311"
REPLACEMENTS = {
    BUILD_PYTHON + "/include/python3.11": sysconfig.get_paths()["include"],
    BUILD_PYTHON + "/lib/python3.11/site-packages/numpy/_core/include": numpy.get_include(),
}


def repair(prefix: Path) -> int:
    changed = 0
    for path in sorted((prefix / "share").rglob("*.cmake")):
        text = path.read_text()
        if BUILD_PYTHON not in text:
            continue
        new = text
        for old, repl in REPLACEMENTS.items():
            new = new.replace(old, repl)
        if BUILD_PYTHON in new:
            raise SystemExit(f"{path}: unknown build path left after repair: "
                             f"{new[new.index(BUILD_PYTHON):][:120]!r}")
        path.write_text(new)
        changed += 1
    return changed


def main() -> None:
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    prefix = Path(sys.argv[1])
    for target in REPLACEMENTS.values():
        if not Path(target).is_dir():
            raise SystemExit(f"include directory {target} does not exist")
    print(f"repaired {repair(prefix)} CMake export file(s) under {prefix / 'share'}")


if __name__ == "__main__":
    main()
