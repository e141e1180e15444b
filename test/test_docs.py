"""The documentation's links resolve, and no text cites documents the repository does not contain."""
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
# Specification notes that live outside the repository: its own statement is docs/method.md.
OUTSIDE = re.compile(r"\b(METHOD|ROBOT|ENVIRONMENT|STYLE)\.md\b")
SCANNED = ["README.md", "CHANGELOG.md", "Makefile", "setup.py", "package.xml", "docs", "ebert_control", "test",
           "tools", "config", "ebert_bringup", "ebert_description", "ebert_msgs", "rosdep", "requirements"]
TEXT_SUFFIXES = {".md", ".msg", ".py", ".yaml", ".yml", ".xml", ".txt", ".cfg", ".toml", ".json", ".urdf", ".eds", ""}


def markdown_files():
    files = [REPO / "README.md", REPO / "CHANGELOG.md"] + sorted((REPO / "docs").rglob("*.md"))
    return [f for f in files if f.exists()]


def links(path: Path):
    text = path.read_text()
    text = re.sub(r"```.*?```", "", text, flags=re.S)          # code blocks hold no links
    for m in LINK.finditer(text):
        yield text.count("\n", 0, m.start()) + 1, m.group(1)


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_target_exists(path):
    dead = []
    for line, target in links(path):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue                                             # URLs, mailto:, in-page anchors
        file = target.split("#", 1)[0]
        if not (path.parent / file).exists():
            dead.append(f"{path.relative_to(REPO)}:{line}: {target}")
    assert not dead, "dead links:\n" + "\n".join(dead)


def test_the_readme_is_at_most_200_lines():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; move the detail into docs/"


def test_no_text_cites_specification_notes_outside_the_repository():
    hits = []
    for top in SCANNED:
        root = REPO / top
        paths = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file()) if root.exists() else []
        for p in paths:
            if p.suffix not in TEXT_SUFFIXES or "__pycache__" in p.parts:
                continue
            try:
                text = p.read_text()
            except (UnicodeDecodeError, OSError):
                continue
            for n, line in enumerate(text.splitlines(), 1):
                if OUTSIDE.search(line):
                    hits.append(f"{p.relative_to(REPO)}:{n}: {line.strip()[:100]}")
    assert not hits, "cites documents the repository does not contain:\n" + "\n".join(hits)


def _tables(text: str):
    """Every Markdown table of text as a list of rows (lists of cell strings), header first."""
    tables, rows = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= {"-"} for c in cells):
                rows.append(cells)
        elif rows:
            tables.append(rows)
            rows = []
    return tables


def _numbers(cell: str):
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?", cell)]


def test_method_parameter_tables_equal_the_config_files():
    from ebert_control import config

    section = (REPO / "docs" / "method.md").read_text().split("## 5.")[1].split("\n## ")[0]
    excitation, locomotion, vectors = _tables(section)
    ctrl = config.load("controller").profiles
    assert len(excitation) == 7 and len(locomotion) == 11 and len(vectors) == 13
    for row in excitation[1:]:
        mode = int(row[0][1:])
        for profile, cells in (("sim", row[1:4]), ("hardware", row[4:7])):
            want = ctrl[profile].excitation[mode]
            got = [float(c) for c in cells]
            assert got == [want.velocity_limit, want.theta_hat, want.eps_tau], (profile, mode)
    rows = {(r[0], int(r[1][1:])): r for r in locomotion[1:]}
    assert set(rows) == {(p, m) for p in ctrl for m in ctrl[p].locomotion}
    for (profile, mode), row in rows.items():
        want = ctrl[profile].locomotion[mode]
        assert [float(c) for c in row[2:5]] == [want.velocity_limit, want.theta_hat, want.eps_tau]
        assert _numbers(row[5]) == [hip for hip, _knee in want.step], (profile, mode)
    published = config.load("modes_published").postures["stepping"].modes
    for j, row in enumerate(vectors[1:]):
        assert [float(c) for c in row[1:]] == [published[m].w[j] for m in range(1, 7)], row[0]
