"""Every third-party module ebert_control/ imports is declared: in package.xml with its rosdep
key (what `rosdep install` brings onto the robot) and, unless it is a ROS package from the
Jazzy wheels, in requirements/python.txt (what `make setup` installs). The keys are
rosdistro's (rosdep/python.yaml, base.yaml, as of August 2026) or, where rosdistro has none,
defined in rosdep/ebert.yaml."""
import ast
import importlib.metadata
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent

# import name -> rosdep key: system packages where rosdistro has one, its pip keys
# (canopen-pip, python3-NAME-pip) where only PyPI has the module, ours (rosdep/ebert.yaml) else.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "can": "python3-can",
    "canopen": "canopen-pip",
    "serial": "python3-serial",
    "evdev": "python3-evdev",
    "matplotlib": "python3-matplotlib",
    "PIL": "python3-pil",
    "tqdm": "python3-tqdm",
    "pinocchio": "pinocchio",
    "rosbags": "python3-rosbags-pip",
    "mujoco": "python3-mujoco-pip",
    "optuna": "python3-optuna-pip",
    "sqlalchemy": "python3-sqlalchemy",
    "pysoem": "python3-pysoem-pip",
    "lz4": "python3-lz4",
    "backports": "python3-backports-zstd-pip",
    "foxglove": "python3-foxglove-sdk-pip",
}
# ROS packages (the rosdep key is the package name): in the venv the Jazzy wheels ("ros-*"
# distributions) and these, built by colcon in this workspace (ebert_msgs, vendor/)
ROS_PACKAGES = {"ebert_msgs", "tf2_msgs"}
# pip distributions that a declared one needs at run time without being imported by name
INDIRECT = {"cmaes": "optuna's CmaEsSampler", "psycopg2-binary": "SQLAlchemy's driver of postgresql:// study storages"}


def third_party_imports() -> dict[str, list[str]]:
    """Top-level names of every absolute import in ebert_control/ that is neither the
    standard library nor ebert_control, with the files importing them."""
    found: dict[str, list[str]] = {}
    for path in sorted((REPO / "ebert_control").rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        optional = set()          # `try: import a / except ImportError: import b`: a is optional
        for node in ast.walk(tree):
            if isinstance(node, ast.Try) and any(_catches_import_error(h) for h in node.handlers):
                for stmt in node.body:
                    optional.update(id(n) for n in ast.walk(stmt))
        for node in ast.walk(tree):
            if id(node) in optional:
                continue
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in sys.stdlib_module_names or top in ("ebert_control", "__future__"):
                    continue
                found.setdefault(top, []).append(str(path.relative_to(REPO)))
    return found


def _catches_import_error(handler: ast.ExceptHandler) -> bool:
    names = [handler.type] if not isinstance(handler.type, ast.Tuple) else handler.type.elts
    return any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError") for n in names)


def declared_keys() -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}


def required_distributions() -> set[str]:
    out = set()
    for line in (REPO / "requirements" / "python.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            out.add(re.split(r"[=<>!~\[; ]", line, maxsplit=1)[0].lower().replace("_", "-"))
    return out


def test_the_scan_finds_the_imports_it_must():
    found = third_party_imports()
    for name in ("numpy", "can", "canopen", "rclpy", "serial"):
        assert name in found, name
    assert "os" not in found and "ebert_control" not in found


def test_every_third_party_import_is_declared_in_package_xml_and_requirements():
    found = third_party_imports()
    keys, required = declared_keys(), required_distributions()
    dists = importlib.metadata.packages_distributions()
    problems = []
    for name, files in sorted(found.items()):
        where = f"{name} (imported by {files[0]})"
        if name in ROS_PACKAGES or any(d.startswith("ros-") for d in dists.get(name, [])):
            if name not in keys:
                problems.append(f"{where}: no <exec_depend>{name}</exec_depend> in package.xml")
            continue
        key = ROSDEP_KEYS.get(name)
        if key is None:
            problems.append(f"{where}: unknown to this test: add its rosdep key to ROSDEP_KEYS, "
                            "package.xml and requirements/python.txt")
            continue
        if key not in keys:
            problems.append(f"{where}: rosdep key {key} missing from package.xml")
        names = {d.lower().replace("_", "-") for d in dists.get(name, [])}
        if name == "pinocchio":
            names.add("pin")                 # PyPI's distribution of pinocchio
        if not names & required:
            problems.append(f"{where}: none of its distributions {sorted(names) or '(not installed)'} "
                            "is in requirements/python.txt")
    for dist, why in INDIRECT.items():
        if dist not in required:
            problems.append(f"{dist} ({why}) missing from requirements/python.txt")
    assert not problems, "\n".join(problems)


def test_requirements_are_pinned_where_the_stack_depends_on_versions():
    required = (REPO / "requirements" / "python.txt").read_text()
    for dist in ("python-can", "canopen", "pyserial"):
        assert re.search(rf"^{dist}==\d", required, re.M), dist


def test_the_local_rosdep_keys_are_defined_for_the_robot_platforms():
    local = yaml.safe_load((REPO / "rosdep" / "ebert.yaml").read_text())
    keys = declared_keys()
    for key, rule in local.items():
        assert key in keys, f"rosdep/ebert.yaml defines {key}, which package.xml does not use"
        assert {"debian", "ubuntu"} <= set(rule), key
    for key in ("python3-optuna-pip", "python3-pysoem-pip", "python3-lz4"):
        assert key in local, key
