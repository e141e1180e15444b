"""Ctrl-C in a long job: it stops after the trial, cell or mode in progress, writes what
finished, prints how to resume and exits 130. SIGINT is sent once the first piece of work
is done (a condition watched with a deadline, not a fixed sleep)."""
import json
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
import waiting
from waiting import START, communicate


def start(module, *argv):
    return subprocess.Popen([sys.executable, "-m", f"ebert_control.cli.{module}", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(proc, condition, what, timeout=2 * START):
    """waiting.wait_for `condition`, failing at once if `proc` ends first; killed on a timeout."""
    def ready():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"ended (status {proc.returncode}) before {what}: {err[-2000:]}")
        return condition()

    try:
        waiting.wait_for(ready, timeout, what, interval=0.05)
    except waiting.WaitTimeout:
        proc.kill()
        raise


def interrupt(proc, timeout=120.0):
    proc.send_signal(signal.SIGINT)
    out, err = communicate(proc, timeout, "the process to end after SIGINT")
    return proc.returncode, out, err


def _completed_trials(db: Path) -> int:
    if not db.is_file():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as c:
            return c.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:                              # the schema is still being created
        return 0


def test_optimise_stops_after_the_trial_in_progress(tmp_path):
    db = tmp_path / "optuna.db"
    proc = start("sim", "optimise", "--mode", "1", "--trials", "30", "--excite", "0.3", "--seconds", "0.3",
                 "--out", tmp_path, "--json")
    wait_for(proc, lambda: _completed_trials(db) >= 1, "first completed trial")
    status, out, err = interrupt(proc)
    assert status == 130, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert "resume with: ebert-sim optimise --mode 1 --trials" in err
    r = json.loads(out)
    assert r["interrupted"] is True and 1 <= r["trials_done"] < 30
    assert r["trials_done"] == _completed_trials(db)                 # every finished trial kept, none half-run
    assert json.loads((tmp_path / "optimise_mode1.json").read_text())["trials_done"] == r["trials_done"]
    with sqlite3.connect(db) as c:
        assert c.execute("select count(*) from trials where state = 'RUNNING'").fetchone()[0] == 0


def test_grid_stops_after_the_cells_in_progress_and_resumes(tmp_path):
    record = tmp_path / "grid.json"

    def cells():
        try:
            return len(json.loads(record.read_text())["cells"])
        except (OSError, ValueError):
            return 0

    proc = start("sim", "grid", "--seconds", "0.3", "--modes", "1", "--workers", "1", "--out", tmp_path, "--json")
    wait_for(proc, lambda: cells() >= 1, "first finished cell")
    status, out, err = interrupt(proc)
    assert status == 130, err[-3000:]
    assert "Traceback" not in err
    assert f"resume with: ebert-sim grid --seconds 0.3 --modes 1 --workers 1 --out {tmp_path} --resume {record}" in err
    r = json.loads(record.read_text())
    assert r["complete"] is False and 1 <= len(r["cells"]) < 16
    assert (tmp_path / "grid.png").is_file()


def test_grid_resume_runs_only_the_missing_cells():
    from ebert_control.sim.experiments import GRID, grid

    done = [{"posture": f"grid_{g[0]}{g[1]}{g[2]}{g[3]}", "ijkl": list(g), "mode": 1, "dx_m": 0.0, "upright": True,
             "forward": False} for g in GRID[1:]]
    r = grid((1,), 0.3, 1, done_cells=done)
    assert r["complete"] is True and len(r["cells"]) == 16
    new = [c for c in r["cells"] if c["ijkl"] == [0, 0, 0, 0]]
    assert len(new) == 1 and new[0]["seconds"] == 0.3 and "realtime_factor" in new[0]   # the one cell actually run


def test_nnm_stops_after_the_mode_in_progress(tmp_path):
    out_dir = tmp_path / "nnm"
    proc = start("modes", "nnm", "--mode", "1", "--mode", "4", "--mode", "6", "--energies", "1", "--amplitude", "0.005",
                 "--samples", "16", "--workers", "1", "--out", out_dir, "--no-write")
    wait_for(proc, lambda: any(out_dir.glob("nnm_standing_mode*.npz")), "first finished mode")
    status, out, err = interrupt(proc)
    assert status == 130, err[-3000:]
    assert "Traceback" not in err
    record = json.loads((out_dir / "nnm_standing.json").read_text())
    done = [m["mode"] for m in record["modes"]]
    assert record["complete"] is False and 1 <= len(done) < 3
    left = [m for m in (1, 4, 6) if m not in done]
    assert "resume with: ebert-modes nnm " + " ".join(f"--mode {m}" for m in left) in err
    assert sorted(int(p.stem[-1]) for p in out_dir.glob("nnm_standing_mode*.npz")) == done


@pytest.mark.ros_graph
def test_up_interrupted_says_how_long_it_excited(tmp_path):
    import threading

    pytest.importorskip("rclpy")
    bag = tmp_path / "bag"
    proc = start("up", "--composed", "--plant", "sim", "--mode", "3", "--excite", "60", "--record", bag)
    err_lines = []
    reader = threading.Thread(target=lambda: err_lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    wait_for(proc, lambda: any("ebert-up: excite mode 3: ok" in ln for ln in err_lines), "excitation start", 180)
    proc.send_signal(signal.SIGINT)
    out = proc.stdout.read()
    proc.wait(timeout=180)
    reader.join(timeout=10)
    err = "".join(err_lines)
    assert proc.returncode in (0, 1), (out, err[-3000:])      # Ctrl-C stops the graph; 1: too short to be valid
    assert "of the 60 s asked (interrupted)" in out, out
    excited = float(out.split("excited for ")[1].split(" s")[0])
    assert excited < 60
    assert f"ebert-up: interrupted after {excited:.1f} s of the 60 s excitation" in err


def _script(name):
    return str(Path(sys.executable).parent / name)


@pytest.mark.parametrize("argv", [["ebert-analyze", "/nonexistent/bag"]], ids=lambda a: a[0])
def test_ctrl_c_while_a_tool_is_importing_is_one_line_and_130(argv, tmp_path):
    """SIGINT 0.4 s after start lands in the tool's imports (numpy, scipy, rosbags: more than a
    second), before main() and its guard run. One line, status 130, no traceback."""
    import time

    proc = subprocess.Popen([_script(argv[0]), *argv[1:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    time.sleep(0.4)
    assert proc.poll() is None, "the tool ended before the interrupt: it imports faster than the test assumes"
    status, out, err = interrupt(proc, START)
    assert status == 130 and err == f"{argv[0]}: interrupted\n", (status, err[-3000:])
    assert out == ""


def test_nnm_of_one_mode_ends_within_a_second_or_two_of_ctrl_c(tmp_path):
    """ebert-modes nnm --mode 3 (minutes of continuation in a worker): Ctrl-C abandons the mode
    in progress at once, names the resume command, exits 130."""
    import time

    out_dir = tmp_path / "nnm"
    proc = start("modes", "nnm", "--mode", "3", "--workers", "1", "--out", out_dir, "--no-write")
    lines: list[str] = []
    import threading

    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    time.sleep(5.0)                                        # the worker is inside the mode's continuation (a minute)
    assert proc.poll() is None, "".join(lines)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=START)
    took = time.monotonic() - sent
    reader.join(timeout=10)
    err = "".join(lines)
    assert proc.returncode == 130, err[-3000:]
    assert took < 3.0, f"{took:.1f} s after Ctrl-C"
    assert "Traceback" not in err
    assert "ebert-modes: interrupted; resume with: ebert-modes nnm --mode 3 " in err
    assert json.loads((out_dir / "nnm_standing.json").read_text())["complete"] is False


@pytest.mark.ros_graph
def test_up_interrupted_at_start_up_says_so_and_exits_130(tmp_path):
    """Ctrl-C while the node processes start (before the drives are enabled) is an
    interruption, not the bridge refusing to enable."""
    import threading

    pytest.importorskip("rclpy")
    proc = start("up", "--processes", "--plant", "sim", "--duration", "30", "--record", tmp_path / "bag")
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    wait_for(proc, lambda: any("]: up: " in ln for ln in lines), "the first node up", 180)
    assert not any("drives enabled" in ln for ln in lines)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=120)
    reader.join(timeout=10)
    err = "".join(lines)
    assert proc.returncode == 130, err[-3000:]
    assert "ebert-up: interrupted during start-up" in err
    assert "did not enable" not in err and "Traceback" not in err
