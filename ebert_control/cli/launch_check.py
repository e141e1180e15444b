"""Static check of the launch files, without `launch` installed (it is not on PyPI): each
file is parsed (ast), not run. What is checked, by file:

- every LaunchConfiguration it reads is an argument it declares;
- every executable a Node or ExecuteProcess names exists: ours in the install layout
  (lib/ebert_control/<name>, or the entry points of setup.py), other packages' among the
  executables those packages install (and the package is an exec_depend);
- every parameter a Node passes is one that executable declares (config/ros/<node>.yaml,
  the parameters that default to a config file, the common ones; for other packages the
  ones they document);
- every option passed to ebert-up is one its parser accepts;
- every file a PathJoinSubstitution(FindPackageShare(...), ...) names exists in that
  package (source tree and, when built, the install tree);
- every argument passed to an included launch file is one that file declares.

`python -m ebert_control.cli.launch_check [FILES]` prints the problems (exit 1 if any).
"""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGE_DIRS = {"ebert_control": REPO, "ebert_bringup": REPO / "ebert_bringup",
                "ebert_description": REPO / "ebert_description"}
# other packages' executables and the parameters we pass them (their documentation)
EXTERNAL = {
    "joy": {"joy_node": {"autorepeat_rate", "deadzone", "device_id", "device_name", "coalesce_interval_ms",
                         "sticky_buttons", "use_sim_time"},
            "game_controller_node": {"autorepeat_rate", "deadzone", "device_id", "device_name",
                                     "coalesce_interval_ms", "sticky_buttons", "use_sim_time"}},
    "robot_state_publisher": {"robot_state_publisher": {"robot_description", "publish_frequency", "frame_prefix",
                                                        "ignore_timestamp", "use_sim_time"}},
}


def _const(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _name(call: ast.Call) -> str:
    f = call.func
    return f.id if isinstance(f, ast.Name) else (f.attr if isinstance(f, ast.Attribute) else "")


def _kw(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def _our_executables() -> set[str]:
    text = (REPO / "setup.py").read_text()
    names = set(re.findall(r'"([\w-]+) = ebert_control\.[\w.]+:main"', text))
    lib = REPO / "install" / "ebert_control" / "lib" / "ebert_control"
    if lib.is_dir():
        names &= {p.name for p in lib.iterdir()}          # built: what `ros2 run` finds
    return names


def _node_parameters(executable: str) -> set[str]:
    from .. import params

    return set(params.NODES.get(executable, params.OBSERVERS.get(executable, {}))) | set(params.COMMON_BY_NAME)


def _exec_depends(package_xml: Path) -> set[str]:
    return set(re.findall(r"<exec_depend>([\w-]+)</exec_depend>", package_xml.read_text()))


class LaunchFile:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.tree = ast.parse(self.path.read_text(), str(self.path))
        self.package = next((p for p, d in PACKAGE_DIRS.items() if p != "ebert_control" and d in self.path.parents),
                            "ebert_bringup")
        self.dicts = {}                                    # module-level NAME = {literal keys}
        for stmt in self.tree.body:
            if isinstance(stmt, ast.Assign) and isinstance(stmt.value, ast.Dict) and len(stmt.targets) == 1 \
                    and isinstance(stmt.targets[0], ast.Name):
                self.dicts[stmt.targets[0].id] = [_const(k) for k in stmt.value.keys if _const(k)]
        self.calls = [n for n in ast.walk(self.tree) if isinstance(n, ast.Call)]
        self.functions = {n.name: n for n in ast.walk(self.tree) if isinstance(n, ast.FunctionDef)}

    # ---- values a name can take ------------------------------------------------------------
    def _iter_values(self, node) -> list[str]:
        """Constant strings an iterable yields: a tuple/list of constants, NAME or NAME.items()."""
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("items", "keys"):
            node = node.func.value
        if isinstance(node, ast.Name) and node.id in self.dicts:
            return self.dicts[node.id]
        if isinstance(node, (ast.Tuple, ast.List)):
            return [_const(e) for e in node.elts if _const(e)]
        return []

    def _comprehension_values(self, target: str) -> list[str]:
        out = []
        for n in ast.walk(self.tree):
            if isinstance(n, ast.comprehension):
                t = n.target
                first = t.elts[0] if isinstance(t, ast.Tuple) else t
                if isinstance(first, ast.Name) and first.id == target:
                    out += self._iter_values(n.iter)
        return out

    def _argument_values(self, function: str, index: int) -> list:
        """The expressions passed as positional argument `index` to calls of `function`."""
        return [c.args[index] for c in self.calls if _name(c) == function and len(c.args) > index]

    def _enclosing_function(self, node):
        """The innermost function holding `node`."""
        holders = [f for f in self.functions.values() if any(n is node for n in ast.walk(f))]
        return max(holders, key=lambda f: f.lineno) if holders else None

    def _resolve(self, expr, owner) -> list[str]:
        """Constant strings an expression stands for (a constant, or a parameter of the helper
        function `owner` resolved through its call sites)."""
        if _const(expr) is not None:
            return [_const(expr)]
        if isinstance(expr, ast.Name) and owner is not None:
            params = [a.arg for a in owner.args.args]
            if expr.id in params:
                values = self._argument_values(owner.name, params.index(expr.id))
                return [v for e in values for v in self._resolve(e, self._enclosing_function(e))]
            return self._comprehension_values(expr.id)
        return []

    # ---- the checks --------------------------------------------------------------------------
    def declared(self) -> set[str]:
        out = set()
        for c in self.calls:
            if _name(c) == "DeclareLaunchArgument" and c.args:
                out |= set(self._resolve(c.args[0], None) or self._comprehension_values(getattr(c.args[0], "id", "")))
        return out

    def used(self) -> set[str]:
        out = set()
        for c in self.calls:
            if _name(c) == "LaunchConfiguration" and c.args:
                out |= set(self._resolve(c.args[0], None) or self._comprehension_values(getattr(c.args[0], "id", "")))
        for n in ast.walk(self.tree):          # a["name"] where a = {n: LaunchConfiguration(n) ...}
            if isinstance(n, ast.Subscript) and isinstance(n.value, ast.Name) and n.value.id == "a" \
                    and _const(n.slice):
                out.add(_const(n.slice))
        return out

    def problems(self) -> list[str]:
        where = self.path.name
        out = []
        try:
            compile(self.path.read_text(), str(self.path), "exec")
        except SyntaxError as exc:
            return [f"{where}: does not compile: {exc}"]
        if "generate_launch_description" not in self.functions:
            out.append(f"{where}: no generate_launch_description()")
        declared = self.declared()
        for name in sorted(self.used() - declared):
            out.append(f"{where}: reads launch argument {name!r}, which it does not declare")
        ours = _our_executables()
        depends = _exec_depends(PACKAGE_DIRS[self.package] / "package.xml")
        for c in self.calls:
            if _name(c) == "Node":
                out += self._check_node(c, ours, depends)
            elif _name(c) == "ExecuteProcess":
                out += self._check_process(c, ours)
            elif _name(c) == "PathJoinSubstitution":
                out += self._check_path(c)
            elif _name(c) == "IncludeLaunchDescription":
                out += self._check_include(c)
        return [f"{where}: {p}" if not p.startswith(where) else p for p in out]

    def _check_node(self, c, ours, depends) -> list[str]:
        owner = self._enclosing_function(c)
        package = _const(_kw(c, "package"))
        exe_expr = _kw(c, "executable")
        sites = [(self._resolve(exe_expr, owner), self._parameter_keys(c, owner, None))]
        if isinstance(exe_expr, ast.Name) and owner is not None and exe_expr.id in [a.arg for a in owner.args.args]:
            index = [a.arg for a in owner.args.args].index(exe_expr.id)   # a helper: each call site on its own
            sites = [(self._resolve(site.args[index], self._enclosing_function(site)),
                      self._parameter_keys(c, owner, site))
                     for site in self.calls if _name(site) == owner.name and len(site.args) > index]
        if not any(exes for exes, _ in sites):
            return [f"Node at line {c.lineno}: cannot tell its executable"]
        out = []
        for executables, keys in sites:
            for exe in executables:
                out += self._check_executable(package, exe, keys, ours, depends)
        return out

    def _check_executable(self, package, exe, keys, ours, depends) -> list[str]:
        if package == "ebert_control":
            if exe not in ours:
                return [f"Node {exe!r}: no such executable in ebert_control ({', '.join(sorted(ours))})"]
            allowed = _node_parameters(exe)
        elif package in EXTERNAL:
            out = [] if package in depends else [f"Node {package}/{exe}: {package} is not an exec_depend of "
                                                 f"{self.package}"]
            if exe not in EXTERNAL[package]:
                return out + [f"Node {package}/{exe}: {package} has no such executable"]
            allowed = EXTERNAL[package][exe]
        else:
            return [f"Node {package}/{exe}: unknown package"]
        return [f"Node {exe!r}: parameter {key!r} is not one it declares" for key in sorted(keys - allowed)]

    def _parameter_keys(self, c, owner, site) -> set[str]:
        """Constant keys of the dicts in the Node's parameters; a {**name} where name is a
        parameter of the helper `owner` takes the dict passed at call `site`."""
        keys = set()
        params = _kw(c, "parameters")
        names = [a.arg for a in owner.args.args] if owner is not None else []
        for n in ast.walk(params) if params is not None else []:
            if not isinstance(n, ast.Dict):
                continue
            keys |= {_const(k) for k in n.keys if _const(k)}
            for k, v in zip(n.keys, n.values, strict=True):
                if k is not None or site is None:
                    continue
                for name in (x.id for x in ast.walk(v) if isinstance(x, ast.Name)):
                    if name in names and len(site.args) > names.index(name):
                        given = site.args[names.index(name)]
                        if isinstance(given, ast.Dict):
                            keys |= {_const(k2) for k2 in given.keys if _const(k2)}
        return keys

    def _check_process(self, c, ours) -> list[str]:
        cmd = _kw(c, "cmd") or (c.args[0] if c.args else None)
        parts = []

        def flatten(e):
            if isinstance(e, ast.BinOp):
                flatten(e.left)
                flatten(e.right)
            elif isinstance(e, ast.List):
                parts.extend(e.elts)
            elif isinstance(e, ast.Name):
                for n in ast.walk(self._enclosing_function(c) or self.tree):
                    if isinstance(n, ast.Assign) and any(isinstance(t, ast.Name) and t.id == e.id for t in n.targets):
                        flatten(n.value)

        flatten(cmd)
        if not parts:
            return [f"ExecuteProcess at line {c.lineno}: cannot read its command"]
        first = parts[0]
        if isinstance(first, ast.Name):
            wanted = first.id
            for n in ast.walk(self.tree):
                if isinstance(n, ast.Assign) and any(isinstance(t, ast.Name) and t.id == wanted for t in n.targets):
                    first = n.value
        exe = None
        if isinstance(first, ast.Call) and _name(first) == "PathJoinSubstitution":
            elts = first.args[0].elts
            if isinstance(elts[0], ast.Call) and _name(elts[0]) == "FindPackagePrefix" and \
                    _const(elts[0].args[0]) == "ebert_control" and \
                    [_const(e) for e in elts[1:3]] == ["lib", "ebert_control"]:
                exe = _const(elts[-1])
        if exe is None:
            return [f"ExecuteProcess at line {c.lineno}: the command is not an installed ebert_control executable "
                    f"(a bare name is not on PATH in the install layout)"]
        if exe not in ours:
            return [f"ExecuteProcess: {exe!r} is not an executable of ebert_control"]
        out = []
        if exe == "ebert-up":
            from .up import build_parser

            accepted = set(build_parser()._option_string_actions)
            for p in parts[1:]:
                if _const(p) and _const(p).startswith("--") and _const(p) not in accepted:
                    out.append(f"ExecuteProcess: ebert-up does not accept {_const(p)}")
        return out

    def _check_path(self, c) -> list[str]:
        if not c.args or not isinstance(c.args[0], (ast.List, ast.Tuple)):
            return []
        elts = c.args[0].elts
        if not (isinstance(elts[0], ast.Call) and _name(elts[0]) == "FindPackageShare"):
            return []
        package = _const(elts[0].args[0])
        if package not in PACKAGE_DIRS:
            return [f"line {c.lineno}: FindPackageShare({package!r}) is not a package of this repository"]
        rel = []
        for e in elts[1:]:
            if _const(e) is not None:
                rel.append([_const(e)])
            elif isinstance(e, ast.JoinedStr):                  # f"{node}.yaml": every value node takes
                owner = self._enclosing_function(c)
                fmt = "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in e.values)
                names = [x for v in e.values if isinstance(v, ast.FormattedValue)
                         for x in self._resolve(v.value, owner)]
                rel.append([fmt.format(n) for n in names] or [None])
            else:
                return []
        out = []
        for combo in _product(rel):
            if None in combo:
                out.append(f"line {c.lineno}: cannot tell which file {package} share path names")
                continue
            source = PACKAGE_DIRS[package].joinpath(*combo)
            if not source.exists():
                out.append(f"{package}/{'/'.join(combo)}: no such file in the source tree ({source})")
            installed = REPO / "install" / package / "share" / package
            if installed.is_dir() and not installed.joinpath(*combo).exists():
                out.append(f"{package}/{'/'.join(combo)}: not installed (share/{package}/{'/'.join(combo)})")
        return out

    def _check_include(self, c) -> list[str]:
        src = c.args[0] if c.args else None
        path_call = next((n for n in ast.walk(src) if isinstance(n, ast.Call) and _name(n) == "PathJoinSubstitution"),
                         None) if src is not None else None
        if path_call is None:
            return [f"IncludeLaunchDescription at line {c.lineno}: cannot tell which file"]
        elts = path_call.args[0].elts
        package = _const(elts[0].args[0])
        target = PACKAGE_DIRS.get(package, REPO).joinpath(*[_const(e) for e in elts[1:]])
        if not target.is_file():
            return []                                       # _check_path reports it
        declared = LaunchFile(target).declared()
        passed = set()
        args = _kw(c, "launch_arguments")
        for n in ast.walk(args) if args is not None else []:
            if isinstance(n, ast.Dict):
                passed |= {_const(k) for k in n.keys if _const(k)}
            elif isinstance(n, ast.DictComp):
                for gen in n.generators:
                    passed |= set(self._iter_values(gen.iter))
        return [f"passes {name!r} to {target.name}, which does not declare it" for name in sorted(passed - declared)]


def _product(lists):
    out = [[]]
    for options in lists:
        out = [prefix + [o] for prefix in out for o in options]
    return out


def launch_files() -> list[Path]:
    return sorted((REPO / "ebert_bringup" / "launch").glob("*.launch.py")) + \
        sorted((REPO / "ebert_description" / "launch").glob("*.launch.py"))


def main(argv=None) -> int:
    paths = [Path(p) for p in (argv if argv is not None else sys.argv[1:])] or launch_files()
    problems = [p for path in paths for p in LaunchFile(path).problems()]
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
