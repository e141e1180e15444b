"""The product and its test bench are two packages: ebert_control (what runs on the robot)
imports nothing from ebert_emulation (emulated hardware, rigs, benches), which depends on it.
What the product reaches of the bench it finds by entry point (drives/transports.py)."""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PRODUCT = REPO / "ebert_control"
BENCH = "ebert_emulation"


def _imports(path: Path):
    """(line, imported module) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = path.relative_to(REPO).with_suffix("").parts[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                yield node.lineno, ".".join(base + ((node.module,) if node.module else ()))
            else:
                yield node.lineno, node.module or ""


def test_the_walk_sees_every_product_module():
    modules = sorted(PRODUCT.rglob("*.py"))
    assert len(modules) > 100, len(modules)


def test_the_product_imports_nothing_from_the_bench():
    found = [f"{path.relative_to(REPO)}:{line}: imports {module}"
             for path in sorted(PRODUCT.rglob("*.py"))
             for line, module in _imports(path)
             if module == BENCH or module.startswith(BENCH + ".")]
    assert not found, "ebert_control must not import ebert_emulation:\n" + "\n".join(found)


def test_relative_imports_resolve_inside_the_product():
    """A relative import climbing out of ebert_control would escape the walk above."""
    escaping = [f"{path.relative_to(REPO)}:{line}: {module}"
                for path in sorted(PRODUCT.rglob("*.py"))
                for line, module in _imports(path)
                if module.startswith(".") or (module and module.split(".")[0] == "")]
    assert not escaping, escaping


def test_the_walk_finds_a_bench_import(tmp_path):
    """The walk itself: a lazy import of the bench inside a function is seen, a relative one
    resolved against the module's package."""
    pkg = tmp_path / "ebert_control" / "nodes"
    pkg.mkdir(parents=True)
    (pkg / "bad.py").write_text("import os\n\n\ndef f():\n    from ebert_emulation.loopback import make_loopback\n"
                                "    from ..drives import canopen\n")
    assert _imports_at(tmp_path, pkg / "bad.py") == [(1, "os"), (5, "ebert_emulation.loopback"),
                                                     (6, "ebert_control.drives")]


def _imports_at(repo: Path, path: Path):
    global REPO
    saved, REPO = REPO, repo
    try:
        return list(_imports(path))
    finally:
        REPO = saved
