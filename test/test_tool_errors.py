"""The tools' error convention: bad input -> one line naming it, exit 2, before any work;
results that cannot be stood behind -> the reason, exit 1; no hang on an error in a worker
process; a closed stdout ends quietly. Each case is a command, its message and its status."""
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ebert_control.errors import UsageError, WorkerError, check_output_dir, check_output_file
from ebert_control.schema import ConfigError

REPO = Path(__file__).resolve().parent.parent


def run(module, *argv, env=None, timeout=60):
    return subprocess.run([sys.executable, "-m", f"ebert_control.cli.{module}", *map(str, argv)], capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


def one_line_error(p, needle, status=2):
    assert p.returncode == status, (p.returncode, p.stderr[-3000:])
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert lines and needle in lines[-1], p.stderr[-3000:]


@pytest.fixture()
def bad_config(tmp_path):
    """A config directory whose robot.yaml has a negative trunk mass."""
    d = tmp_path / "config"
    shutil.copytree(REPO / "config", d)
    text = (d / "robot.yaml").read_text()
    (d / "robot.yaml").write_text(text.replace("  mass: ", "  mass: -", 1))
    return d


# ---- in-process: the checks made before any work (fast) --------------------------------------

@pytest.mark.parametrize("argv, needle", [
    (["excite", "--mode", "3", "--seconds", "0"], "ebert-sim: --seconds 0: must be positive (s)"),
    (["excite", "--mode", "3", "--seconds", "-2"], "ebert-sim: --seconds -2: must be positive (s)"),
    (["step", "--mode", "3", "--excite", "0"], "ebert-sim: --excite 0: must be positive (s)"),
    (["excite", "--mode", "3", "--velocity-limit", "10"], "ebert-sim: --velocity-limit 10: must be in (0, 5] rad/s"),
    (["excite", "--mode", "3", "--out", "/proc/x"], "ebert-sim: --out /proc/x: cannot create the directory"),
    (["grid", "--workers", "0"], "ebert-sim: --workers 0: must be at least 1"),
    (["grid", "--modes", "1,1"], "ebert-sim: --modes '1,1': must list distinct modes 1..6"),
    (["optimise", "--mode", "3", "--trials", "2", "--storage", "bogus://x"],
     "ebert-sim: --storage bogus://x: not a usable database URL"),
    (["optimise", "--mode", "3", "--trials", "2", "--profile-out", "MISSING/c.yaml"],
     "ebert-sim: --profile-out MISSING/c.yaml: directory MISSING does not exist"),
    (["grid", "--resume", "MISSING/grid.json"], "ebert-sim: --resume MISSING/grid.json: no such grid record"),
])
def test_sim_refuses_bad_arguments_before_any_work(argv, needle, capsys, tmp_path):
    from ebert_control.cli.sim import main

    missing = str(tmp_path / "missing")
    argv, needle = [a.replace("MISSING", missing) for a in argv], needle.replace("MISSING", missing)
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(needle), err


@pytest.mark.parametrize("argv, needle", [
    (["nnm", "--workers", "0"], "ebert-modes: --workers 0: must be at least 1"),
    (["nnm", "--energies", "0"], "ebert-modes: --energies 0: must be at least 1"),
    (["nnm", "--amplitude", "-0.01"], "ebert-modes: --amplitude -0.01: must be positive (m)"),
    (["nnm", "--out", "/proc/x"], "ebert-modes: --out /proc/x: cannot create the directory"),
    (["plot", "--input", "/nonexistent"], "ebert-modes: --input /nonexistent: no such directory"),
])
def test_modes_refuses_bad_arguments_before_any_work(argv, needle, capsys):
    from ebert_control.cli.modes import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(needle), err


def test_linear_output_into_a_missing_directory_is_refused_before_the_table(capsys, tmp_path):
    from ebert_control.cli.modes import main

    target = tmp_path / "missing" / "modes.yaml"
    assert main(["linear", "--output", str(target)]) == 2
    out = capsys.readouterr()
    assert out.out == ""                                          # no table printed before the refusal
    assert out.err.strip() == f"ebert-modes: --output {target}: directory {target.parent} does not exist"


def test_a_spring_matrix_that_is_not_positive_definite_names_its_key(tmp_path, capsys):
    from ebert_control.cli.modes import main

    text = (REPO / "config" / "robot.yaml").read_text()
    bad = tmp_path / "robot.yaml"
    bad.write_text(text.replace("hip_knee: [[13.1, -6.55], [-6.55, 6.55]]", "hip_knee: [[13.1, -6.55], [-6.55, 1.0]]"))
    assert "[-6.55, 1.0]" in bad.read_text()
    assert main(["--robot", str(bad), "linear", "--no-write"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ebert-modes: robot.yaml: key 'springs.hip_knee': [[13.1, -6.55], [-6.55, 1.0]] must be "
                          "symmetric positive definite"), err


def test_output_checks():
    with pytest.raises(UsageError, match="exists and is not a directory"):
        check_output_dir("--out", REPO / "README.md")
    with pytest.raises(UsageError, match="is a directory, not a file"):
        check_output_file("--output", REPO)
    with pytest.raises(UsageError, match="cannot write in /proc"):
        check_output_file("--output", "/proc/x.yaml")


# ---- exceptions across processes; no hang ------------------------------------------------------

def test_config_error_and_worker_errors_survive_pickling():
    e = pickle.loads(pickle.dumps(ConfigError("config/robot.yaml", "trunk.mass", "value -1 is below the minimum 0.1")))
    assert isinstance(e, ConfigError) and (e.source, e.key) == ("config/robot.yaml", "trunk.mass")
    assert str(e) == "config/robot.yaml: key 'trunk.mass': value -1 is below the minimum 0.1"
    for cls in (UsageError, WorkerError):
        assert str(pickle.loads(pickle.dumps(cls("what and why")))) == "what and why"


def _raise_config_error(item):
    if item == 1:
        raise ConfigError("robot.yaml", "springs", f"item {item}")
    return item


POOL_PROBE = """
import sys
sys.path.insert(0, {test_dir!r})
from test_tool_errors import _raise_config_error, _Unpicklable
from ebert_control.jobs import run_jobs
from ebert_control.schema import ConfigError
from ebert_control.errors import WorkerError
for func, kind in ((_raise_config_error, ConfigError), (_Unpicklable.raise_it, WorkerError)):
    got = []
    try:
        run_jobs(func, [0, 1, 2, 3], 2, lambda item, r: got.append(r))
    except kind as exc:
        print(type(exc).__name__, str(exc).splitlines()[0], 1 in got)
"""


class _Unpicklable(Exception):
    """An exception whose __init__ pickling cannot call (as ConfigError's was)."""

    def __init__(self, a, b):
        super().__init__(f"{a} and {b}")

    @staticmethod
    def raise_it(item):
        if item == 1:
            raise _Unpicklable("needs", "two arguments")
        return item


def test_an_error_in_a_pool_worker_reaches_the_parent_at_once():
    """In a subprocess with a timeout: an exception the parent cannot re-create used to hang the pool."""
    p = subprocess.run([sys.executable, "-c", POOL_PROBE.format(test_dir=str(Path(__file__).parent))],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.splitlines() == ["ConfigError robot.yaml: key 'springs': item 1 False",
                                     "WorkerError _Unpicklable: needs and two arguments False"]


def test_grid_with_a_bad_robot_yaml_ends_at_once(bad_config, tmp_path):
    p = run("sim", "grid", "--seconds", "1", "--modes", "1", "--out", tmp_path / "g",
            env={"EBERT_CONFIG_DIR": str(bad_config)}, timeout=60)
    one_line_error(p, f"ebert-sim: {bad_config}/robot.yaml: key 'trunk.mass': value -5.2688 is below the minimum")


def test_nnm_with_a_bad_robot_file_names_it(bad_config, tmp_path):
    p = run("modes", "--robot", bad_config / "robot.yaml", "nnm", "--mode", "1", "--energies", "1",
            "--out", tmp_path / "n", timeout=60)
    one_line_error(p, f"ebert-modes: {bad_config}/robot.yaml: key 'trunk.mass'")
    assert "BrokenProcessPool" not in p.stderr


def test_excite_with_a_bad_robot_yaml_exits_2(bad_config, tmp_path):
    p = run("sim", "excite", "--mode", "3", "--out", tmp_path, env={"EBERT_CONFIG_DIR": str(bad_config)})
    one_line_error(p, f"ebert-sim: {bad_config}/robot.yaml: key 'trunk.mass'")


def test_a_closed_stdout_ends_quietly():
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.modes", "linear", "--posture", "all",
                             "--no-write"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()            # the reader has gone before the table is written (as `| head` after its lines)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert "BrokenPipeError" not in err and "Traceback" not in err, err


# ---- results that cannot be stood behind ---------------------------------------------------------

def test_excite_too_short_to_measure_says_so(tmp_path):
    p = run("sim", "excite", "--mode", "3", "--seconds", "0.3", "--out", tmp_path)
    one_line_error(p, "ebert-sim: excite mode 3 (0.3 s): no valid result: the 0.149 s analysed hold 0.5 periods at "
                      "3.34 Hz, at least 3 are needed", status=1)
    assert "run at least 1.8 s" in p.stderr and "frequency" not in p.stdout
    r = json.loads((tmp_path / "excite_mode3.json").read_text())
    assert r["valid"] is False and "periods" in r["reason"]


def test_excite_without_a_spectral_peak_says_so(tmp_path):
    p = run("sim", "excite", "--mode", "3", "--seconds", "0.05", "--out", tmp_path, "--json")
    assert p.returncode == 1, p.stderr[-2000:]
    r = json.loads(p.stdout)
    assert r["valid"] is False and r["frequency_hz"] is None and "no spectral peak" in r["reason"]


def test_validity_checks():
    from ebert_control.analysis.run import validity

    assert validity(4.0, 3.3, 0.05, 1e-4, firings=20, predicted_hz=3.3) == (True, "")
    ok, why = validity(5.0, 0.62, 4e-21, 1e-4, firings=0, predicted_hz=3.3)     # ebert-up on the rigid plant
    assert not ok and "nothing oscillated: xd_b amplitude 4e-21 is below the noise floor" in why
    assert "the controller never fired" in why
    ok, why = validity(0.15, 135.2, 0.01, 1e-4, firings=3, predicted_hz=3.34)  # excite --seconds 0.3
    assert not ok and why.startswith("the 0.15 s analysed hold 0.5 periods at 3.34 Hz")


def test_up_refuses_bad_arguments_before_starting(tmp_path):
    p = run("up", "--velocity-limit", "10")
    one_line_error(p, "ebert-up: --velocity-limit 10: must be in (0, 5] rad/s")
    assert "LoopbackBus" not in p.stderr
    p = run("up", "--excite", "5", "--plant", "rigid", "--record", tmp_path / "bag")
    one_line_error(p, "ebert-up: --excite on the rigid plant: its links follow the motors exactly")
    assert "use --plant sim" in p.stderr and not (tmp_path / "bag").exists()
    missing = tmp_path / "missing"
    p = run("up", "--record", missing / "bag")
    one_line_error(p, f"ebert-up: --record {missing}/bag: directory {missing} does not exist")
    p = run("up", "--record", tmp_path)
    one_line_error(p, f"ebert-up: --record {tmp_path}: exists; name a new bag")


def _npz(path, mode, run_id):
    import numpy as np

    t = np.linspace(0, 2 * np.pi, 20)
    clouds = np.array([np.hstack([np.outer(np.cos(t), np.full(6, a)), np.outer(np.sin(t), np.full(6, a))])
                       for a in (0.001, 0.002)])
    np.savez_compressed(path, mode=mode, energies=np.array([0.01, 0.02]), periods=np.array([1.0, 0.99]),
                        linear_period=1.0, clouds=clouds, x_eq=np.zeros(6), dominant="z", com=clouds[:, :, :3],
                        singular_values=np.array([0.9, 0.1]), run_id=run_id, amplitude_m=0.02)


def test_plot_refuses_npz_files_of_different_runs(tmp_path, capsys):
    from ebert_control.cli.modes import main

    _npz(tmp_path / "nnm_standing_mode1.npz", 1, "aaaa")
    _npz(tmp_path / "nnm_standing_mode4.npz", 4, "bbbb")
    assert main(["plot", "--input", str(tmp_path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"ebert-modes: --input {tmp_path}: the .npz files come from nnm runs with different inputs "
                   "(run aaaa: M1; run bbbb: M4); plot one run (its own --out) or pass "
                   "--mix-runs")
    assert not list(tmp_path.glob("*.png"))
    assert main(["plot", "--input", str(tmp_path), "--out", str(tmp_path), "--mix-runs"]) == 0
    assert len(list(tmp_path.glob("*.png"))) == 4


@pytest.fixture()
def not_bags(tmp_path):
    """Files that are not bags: text named .mcap, a directory whose .mcap is text, a SQLite-less
    directory, and a valid MCAP header for contrast."""
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    d = tmp_path / "fake_bag"
    d.mkdir()
    (d / "fake_bag.mcap").write_bytes(b"PK\x03\x04 a zip file")
    (d / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    return text, d, empty


def test_a_file_that_is_not_mcap_is_named_as_such(not_bags, tmp_path):
    """ebert-analyze, ebert-identify and ebert-bag reindex: a non-MCAP file is named as not
    MCAP (it was called cut off, with a repair hint that cannot work)."""
    text, d, empty = not_bags
    for module, argv in (("analyze", [text]), ("analyze", [d]), ("identify", ["springs", d]),
                         ("identify", ["springs", text]), ("bag", ["reindex", d])):
        p = run(module, *argv)
        target = d / "fake_bag.mcap" if argv[-1] == d else text
        one_line_error(p, f"{target} is not an MCAP file (it starts with ")
        assert "cut off" not in p.stderr and "repair it with" not in p.stderr, p.stderr
    one_line_error(run("analyze", empty), f"{empty}: not a bag (no .mcap or .db3 file in it)")


@pytest.mark.parametrize("module, argv, needle", [
    ("analyze", ["{tmp}/MISSING"], "{tmp}/MISSING: no such bag"),
    ("identify", ["springs", "{tmp}/MISSING"], "{tmp}/MISSING: no such bag"),
    ("identify", ["springs", "{tmp}/MISSING", "--robot", "{tmp}/MISSING.yaml"], "{tmp}/MISSING.yaml"),
    ("bag", ["reindex", "{tmp}/MISSING"], "{tmp}/MISSING: no such bag directory"),
    ("commission", ["--bridge", "MISSING.yaml", "--status"], "--bridge MISSING.yaml: not a ROS node name"),
    ("commission", ["--state", "{tmp}/MISSING.json", "--status"], "--state {tmp}/MISSING.json: no such state file"),
    ("commission", ["--robot", "{tmp}/MISSING.yaml", "--status"], "{tmp}/MISSING.yaml"),
    ("modes", ["plot", "--input", "{tmp}/MISSING"], "--input {tmp}/MISSING: no such directory"),
    ("modes", ["--robot", "{tmp}/MISSING.yaml", "linear"], "{tmp}/MISSING.yaml"),
    ("sim", ["excite", "--mode", "1", "--controller-config", "{tmp}/MISSING.yaml"], "{tmp}/MISSING.yaml"),
    ("sim", ["drive", "--map", "{tmp}/MISSING.yaml", "--speed", "0.1"], "--map {tmp}/MISSING.yaml: no such gait map"),
    ("sim", ["grid", "--resume", "{tmp}/MISSING.json"], "--resume {tmp}/MISSING.json: no such grid record"),
    ("up", ["--controller-config", "{tmp}/MISSING.yaml", "--duration", "1"], "{tmp}/MISSING.yaml"),
    ("up", ["--params-file", "{tmp}/MISSING.yaml", "--duration", "1"], "{tmp}/MISSING.yaml"),
], ids=lambda v: v if isinstance(v, str) and "{" not in v else None)
def test_every_missing_file_argument_exits_2_naming_it(module, argv, needle, tmp_path):
    p = run(module, *[a.format(tmp=tmp_path) for a in argv])
    one_line_error(p, needle.format(tmp=tmp_path))
