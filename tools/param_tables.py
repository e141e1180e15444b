"""Write what follows from the parameter spec (ebert_control/params.py): the parameter tables
of docs/interfaces.md (between its BEGIN and END markers) and config/ros/<node>.yaml.

    python tools/param_tables.py          # write them
    python tools/param_tables.py --check  # exit 1 naming the files that differ
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ebert_control import params  # the checkout's package, whatever is installed

ROOT = Path(__file__).resolve().parent.parent

DOC = ROOT / "docs" / "interfaces.md"
BEGIN = "<!-- BEGIN parameters: written by tools/param_tables.py from ebert_control/params.py -->"
END = "<!-- END parameters -->"


def _default(p: params.Param) -> str:
    if p.from_config:
        return f"`{p.default}`"
    if p.default is params.UNSET:
        return "unset"
    return f"`{params.yaml_value(p.default)}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _table(ps) -> list[str]:
    """A node's table; one that has parameters whose change moves a joint gets a column saying
    which change needs the deadman (deadman_required)."""
    ps = list(ps)
    moves = any(p.moves is not None for p in ps)
    head = "| parameter | type | default | range | unit | read-only |" + (" needs the deadman |" if moves else "")
    rows = [head + " meaning |", "|---|---|---|---|---|---|" + ("---|" if moves else "") + "---|"]
    for p in ps:
        deadman = f" {p.moves.text() if p.moves is not None else '-'} |" if moves else ""
        rows.append(f"| `{p.name}` | {p.type} | {_cell(_default(p))} | {_cell(p.range_text()) or '-'} | "
                    f"{p.unit or '-'} | {'yes' if p.read_only else 'no'} |{deadman} {_cell(p.description)} |")
    return rows


def tables() -> str:
    """The generated part of docs/interfaces.md, markers included."""
    lines = [BEGIN, ""]
    for node, ps in params.NODES.items():
        lines += [f"### {node}", ""] + _table(ps.values()) + [""]
    lines += ["### every node", ""] + _table(params.COMMON) + ["", END]
    return "\n".join(lines)


def doc_text(current: str) -> str:
    """docs/interfaces.md with its generated part replaced."""
    a, b = current.index(BEGIN), current.index(END) + len(END)
    return current[:a] + tables() + current[b:]


def outputs() -> dict[Path, str]:
    """{file: the text it must have}."""
    out = {DOC: doc_text(DOC.read_text())}
    for node in params.NODES:
        out[ROOT / "config" / "ros" / f"{node}.yaml"] = params.defaults_yaml(node)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare; exit 1 if a file differs")
    args = ap.parse_args(argv)
    differ = []
    for path, text in outputs().items():
        if not path.is_file() or path.read_text() != text:
            differ.append(path)
            if not args.check:
                path.write_text(text)
    if args.check and differ:
        print("differ from ebert_control/params.py: " + ", ".join(str(p.relative_to(ROOT)) for p in differ) +
              " (python tools/param_tables.py writes them)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
