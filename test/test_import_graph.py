"""The import graph of our packages (ebert_control, ebert_emulation) has no cycle, between files
or between the subpackages of ebert_control, and no private name crosses a module.

Every import counts: module level, inside functions and classes, under TYPE_CHECKING, relative
or absolute. `from a.b import c` imports the module a.b.c when there is one, else a.b. The room
of an ebert_control module is its first path component under ebert_control (control/,
estimation/, ... or a top-level module such as params.py). Each test names every finding at
once, with the file and line of each import in it."""
from __future__ import annotations

import ast
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ROOTS = (REPO / "ebert_control", REPO / "ebert_emulation" / "ebert_emulation")
PRODUCT = "ebert_control"


@dataclass(frozen=True)
class Import:
    source: str          # the importing module
    target: str          # the imported module (one of ours)
    name: str            # the name imported from it ("" for `import target`)
    where: str           # path:line of the import


def modules(roots: tuple[Path, ...] = ROOTS) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file under the roots that exist."""
    out = {}
    for root in roots:
        if not root.is_dir():
            continue
        for path in sorted(root.rglob("*.py")):
            parts = path.relative_to(root.parent).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _ours(name: str, mods: dict[str, Path]) -> str | None:
    """The longest prefix of a dotted name that is one of our modules."""
    while name:
        if name in mods:
            return name
        name = name.rpartition(".")[0]
    return None


def imports(mods: dict[str, Path], repo: Path = REPO) -> list[Import]:
    out = []
    for module, path in mods.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        where = str(path.relative_to(repo)) if path.is_relative_to(repo) else str(path)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    target = _ours(alias.name, mods)
                    if target is not None and target != module:
                        out.append(Import(module, target, "", f"{where}:{node.lineno}"))
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = package.split(".")
                    base = ".".join(parts[:len(parts) - node.level + 1] + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    target = full if full in mods else _ours(base, mods)
                    if target is not None and target != module:
                        out.append(Import(module, target, "" if target == full else alias.name,
                                          f"{where}:{node.lineno}"))
    return out


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The components of more than one node (Tarjan, iterative), each sorted, in sorted order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
    return sorted(found)


def _cycle(comp: list[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest cycle through the component's first node, inside the component."""
    start, inside = comp[0], set(comp)
    came: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & inside):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(came[path[-1]])
                    return path[::-1] + [start]
                if w not in came:
                    came[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle in {comp}")


def cycles(edges: dict[tuple[str, str], list[str]]) -> list[str]:
    """One finding per strongly connected component: its members, a shortest cycle through
    them, and every edge inside it with the imports that make it (any of them may be the one
    to cut)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for a, b in edges:
        graph[a].add(b)
    out = []
    for comp in strongly_connected(graph):
        inside = [(a, b) for a, b in sorted(edges) if a in comp and b in comp]
        lines = [f"{a} -> {b}: {', '.join(dict.fromkeys(edges[(a, b)]))}" for a, b in inside]
        out.append(f"{' <-> '.join(comp)}: cycle {' -> '.join(_cycle(comp, graph))}\n    " + "\n    ".join(lines))
    return out


def room(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2])


def file_cycles(found: list[Import]) -> list[str]:
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for i in found:
        edges[(i.source, i.target)].append(i.where)
    return cycles(edges)


def room_cycles(found: list[Import]) -> list[str]:
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for i in found:
        a, b = room(i.source), room(i.target)
        if i.source.startswith(PRODUCT + ".") and i.target.startswith(PRODUCT + ".") and a != b:
            edges[(a, b)].append(f"{i.where} {i.target}")
    return cycles(edges)


def private_imports(found: list[Import]) -> list[str]:
    return [f"{i.where}: {i.source} imports {i.name} from {i.target}"
            for i in found if i.name.startswith("_") and not (i.name.startswith("__") and i.name.endswith("__"))]


def _report(what: str, findings: list[str]) -> str:
    return f"{len(findings)} {what}:\n" + "\n".join(findings)


def test_the_walk_sees_our_modules():
    mods = modules()
    assert len(mods) > 100, len(mods)
    found = imports(mods)
    assert any(i.source == "ebert_control.nodes.controller" and i.target == "ebert_control.control.controller"
               for i in found)


def test_no_import_cycle_between_files():
    found = file_cycles(imports(modules()))
    assert not found, _report("import cycles between files", found)


def test_no_import_cycle_between_the_subpackages_of_ebert_control():
    found = room_cycles(imports(modules()))
    assert not found, _report("import cycles between subpackages of ebert_control", found)


def test_no_private_name_crosses_a_module():
    found = private_imports(imports(modules()))
    assert not found, _report("private names imported from another module", found)


def test_the_checks_find_what_they_are_for(tmp_path):
    """A cycle through an import inside a function, a relative one, one under TYPE_CHECKING, a
    room cycle without a file cycle, and private names: each is found and named."""
    pkg = tmp_path / "ebert_control"
    for d in ("a", "b", "c"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "x.py").write_text("import os\n\n\ndef f():\n    from ..b import y\n")
    (pkg / "b" / "y.py").write_text("from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n"
                                    "    from ebert_control.a.x import f\n")
    (pkg / "b" / "z.py").write_text("from ..c.w import _helper, __version__\n")
    (pkg / "c" / "w.py").write_text("from ebert_control.b import y\nfrom . import v\n_helper = 1\n")
    (pkg / "c" / "v.py").write_text("from .w import _helper\n")
    mods = modules((pkg,))
    found = imports(mods, tmp_path)

    files = file_cycles(found)
    assert len(files) == 2, files
    assert files[0].startswith("ebert_control.a.x <-> ebert_control.b.y:"), files
    assert "ebert_control/a/x.py:5" in files[0] and "ebert_control/b/y.py:4" in files[0], files
    assert files[1].startswith("ebert_control.c.v <-> ebert_control.c.w:"), files

    rooms = room_cycles(found)
    assert len(rooms) == 1, rooms
    assert rooms[0].startswith("ebert_control.a <-> ebert_control.b <-> ebert_control.c:"), rooms
    assert "ebert_control/b/z.py:1 ebert_control.c.w" in rooms[0], rooms   # b -> c by z.py, not by y.py

    assert private_imports(found) == [
        "ebert_control/b/z.py:1: ebert_control.b.z imports _helper from ebert_control.c.w",
        "ebert_control/c/v.py:1: ebert_control.c.v imports _helper from ebert_control.c.w",
    ]
