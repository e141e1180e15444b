"""Write the process-image tables of docs/interfaces.md (between its BEGIN and END markers)
from drives/pdo.py's ProcessImage tables.

    python tools/pdo_tables.py          # write them
    python tools/pdo_tables.py --check  # exit 1 when the file differs
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ebert_control.drives import pdo  # the checkout's package, whatever is installed

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "interfaces.md"
BEGIN = "<!-- BEGIN process images: written by tools/pdo_tables.py from ebert_control/drives/pdo.py -->"
END = "<!-- END process images -->"


def section() -> str:
    lines = [BEGIN, ""]
    for image in pdo.PROCESS_IMAGES:
        lines += [f"{image.name} ({image.size} bytes; mapping {', '.join(f'0x{m:08X}' for m in image.mapping)}):",
                  "", "| byte | object | type | field | content |", "|---|---|---|---|---|"]
        lines += [f"| {' | '.join(row)} |" for row in image.rows()]
        lines.append("")
    lines.append(END)
    return "\n".join(lines)


def written(text: str) -> str:
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{DOC}: no {BEGIN!r} ... {END!r} markers")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + section() + tail


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when docs/interfaces.md differs")
    args = ap.parse_args(argv)
    text = DOC.read_text()
    new = written(text)
    if args.check:
        if new != text:
            print(f"{DOC.relative_to(ROOT)}: process-image tables differ from drives/pdo.py "
                  "(python tools/pdo_tables.py)", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
