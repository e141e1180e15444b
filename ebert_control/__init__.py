"""eBert quadruped stack.

Importing the package installs one process-wide hook: a Ctrl-C that no code handles (one
that lands while a console script is still importing its modules, before its main() and
errors.main_guard run) ends the process with one line, `<prog>: interrupted`, and status
130 instead of a traceback. Every other exception goes to the previous hook unchanged.
"""
import sys as _sys


def _interrupted_hook(kind, value, tb, _previous=_sys.excepthook):
    if not issubclass(kind, KeyboardInterrupt):
        return _previous(kind, value, tb)
    import atexit
    import os

    prog = os.path.basename(_sys.argv[0] or "") or "python"
    if prog in ("__main__.py", "-c") or prog.endswith(".py"):
        prog = getattr(_sys.modules.get("__main__"), "__package__", None) or prog
    try:
        _sys.stderr.write(f"{prog}: interrupted\n")
        _sys.stderr.flush()
        _sys.stdout.flush()
    except (OSError, ValueError):
        pass
    atexit._run_exitfuncs()
    os._exit(130)


if _sys.excepthook is _sys.__excepthook__:
    _sys.excepthook = _interrupted_hook
