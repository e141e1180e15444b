"""tools/stress_test.py (`make test-stress`): its spinners, one per core asked for, each on a
CPU of its own, gone when stopped; its refusal of more cores than there are; the figures
file it writes. (The stress runs themselves are not run here.)"""
import importlib.util
import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

TOOL = Path(__file__).resolve().parent.parent / "tools" / "stress_test.py"
spec = importlib.util.spec_from_file_location("stress_test", TOOL)
stress = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stress)


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


@pytest.mark.parametrize("cores", [1, 2])
def test_one_spinner_per_core_each_pinned_to_a_cpu_of_its_own_at_normal_priority(cores):
    cpus = sorted(os.sched_getaffinity(0))
    if cores > len(cpus):
        pytest.skip(f"{len(cpus)} CPU(s) here")
    procs = stress.start_spinners(cores)
    try:
        assert len(procs) == cores
        pinned = [os.sched_getaffinity(p.pid) for p in procs]
        assert pinned == [{cpu} for cpu in cpus[:cores]]
        assert all(os.sched_getscheduler(p.pid) == os.SCHED_OTHER for p in procs)
        assert all(os.getpriority(os.PRIO_PROCESS, p.pid) == os.getpriority(os.PRIO_PROCESS, 0) for p in procs)
    finally:
        stress.stop_spinners(procs)
    assert not [p.pid for p in procs if _alive(p.pid)]


def test_more_cores_than_this_process_may_use_is_refused():
    n = len(os.sched_getaffinity(0))
    proc = subprocess.run([sys.executable, str(TOOL), "--cores", str(n + 1), "--runs", "1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and f"--cores must be 0..{n}" in proc.stderr, proc.stderr
    env = dict(os.environ, STRESS_CORES=str(n + 1))                      # make test-stress STRESS_CORES=...
    proc = subprocess.run([sys.executable, str(TOOL), "--runs", "1"], capture_output=True, text=True, timeout=60,
                          env=env)
    assert proc.returncode == 2 and f"got {n + 1}" in proc.stderr, proc.stderr


def test_the_figures_name_date_commit_cores_and_every_run(tmp_path):
    args = SimpleNamespace(runs=2, cores=2, paths=["test"])
    summary = [(0, "run 1/2: exit 0, 990 passed, 0 failed, 0 errors, 1 skipped in 9m12.0s"),
               (1, "run 2/2: exit 1, 989 passed, 1 failed, 0 errors, 1 skipped in 9m30.5s")]
    out = tmp_path / "stress.md"
    stress.write_figures(out, args, summary, [(2.1, 2.0, 1.5), (2.3, 2.1, 1.7)])
    text = out.read_text()
    assert time.strftime("%Y-%m-%d", time.gmtime()) in text and "commit " in text
    assert "with 2 core(s) kept busy" in text and "1 of 2 passed" in text
    assert "| 1 | exit 0, 990 passed" in text and "| 2 | exit 1, 989 passed, 1 failed" in text
    assert "2.3, 2.1, 1.7" in text
