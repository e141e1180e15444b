"""conftest's `no_process_outlives_its_module`: a module that leaves a process running fails,
naming the process, and the process is gone afterwards; a module that ends what it starts
passes. Each case is a pytest run of its own over a module written here, with this suite's
conftest."""
import os
import subprocess
import sys
from pathlib import Path

from waiting import START, communicate

HERE = Path(__file__).resolve().parent

LEAKS = """
import subprocess, sys

def test_starts_a_process_and_leaves_it():
    subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)  # leaked-{tag}"])

def test_after_it():
    pass
"""

CLEAN = """
import subprocess, sys

def test_starts_a_process_and_ends_it():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)  # ended-{tag}"])
    p.kill()
    p.wait()
"""


def _pytest(tmp_path, name, text):
    (tmp_path / "conftest.py").write_text((HERE / "conftest.py").read_text())
    (tmp_path / f"{name}.py").write_text(text)
    path = os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider",
                             "--rootdir", str(tmp_path), str(tmp_path / f"{name}.py")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
                            env=dict(os.environ, PYTHONPATH=path))
    out, _ = communicate(proc, START, f"pytest over {name}")
    return proc.returncode, out


def _running(marker):
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if marker.encode() in Path(f"/proc/{entry}/cmdline").read_bytes():
                    out.append(int(entry))
            except OSError:
                pass
    return out


def test_a_module_that_leaks_a_process_fails_naming_it_and_the_process_is_killed(tmp_path):
    tag = f"{os.getpid()}-{tmp_path.name}"
    code, out = _pytest(tmp_path, "test_leaky", LEAKS.replace("{tag}", tag))
    assert code == 1, out
    assert "2 passed, 1 error" in out, out                  # the module fails, its tests' own results stand
    assert "ERROR at teardown of test_after_it" in out, out
    assert "test_leaky left 1 process(es) running (killed)" in out and f"leaked-{tag}" in out, out
    assert not _running(f"leaked-{tag}")


def test_a_module_that_ends_its_processes_passes(tmp_path):
    tag = f"{os.getpid()}-{tmp_path.name}"
    code, out = _pytest(tmp_path, "test_tidy", CLEAN.replace("{tag}", tag))
    assert code == 0 and "1 passed" in out and "error" not in out, out
