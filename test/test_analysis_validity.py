"""ebert-analyze stands behind its numbers only when the run oscillated: an empty bag or a
still plant is reported invalid (exit 1, "valid": false and the reason); bags of different
recordings are refused unless --merge-runs, the consecutive pieces of one split run are not."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ebert_control.recording.bag import BagRecorder, typestore

TOPICS = {"mode_projection": "ebert_msgs/msg/ModeProjection", "control_signal": "ebert_msgs/msg/ControlSignal"}


def _bag(path, start_s=0.0, seconds=3.0, amplitude=0.1, f=3.0, fire=True):
    """mode_projection and control_signal of a mode-3 run (xd_b = amplitude sin 2 pi f t), one
    firing per half period when `fire`; receive times from start_s on."""
    store = typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    rec = BagRecorder(path, TOPICS, store=store)
    for k in range(int(seconds * 1000)):
        t = start_s + k * 1e-3
        hdr = Header(Time(int(t), int(round((t % 1) * 1e9))), "")
        ns = int(round(t * 1e9))
        xd = amplitude * np.sin(2 * np.pi * f * t)
        fired = fire and (t * 2 * f) % 1.0 < 0.3
        rec.write("mode_projection", ns, store.serialize_cdr(
            T["ebert_msgs/msg/ModeProjection"](hdr, 3, -xd, xd, False), TOPICS["mode_projection"]))
        rec.write("control_signal", ns, store.serialize_cdr(
            T["ebert_msgs/msg/ControlSignal"](hdr, 3, -xd, xd, not fired, fired, 0.05 if fired else 0.0,
                                              np.zeros(4, dtype=bool)), TOPICS["control_signal"]))
    rec.close()
    return rec.paths[0]


def analyze(*argv):
    return subprocess.run([sys.executable, "-m", "ebert_control.cli.analyze", *map(str, argv), "--json"],
                          capture_output=True, text=True, timeout=120)


def test_a_bag_without_messages_is_not_a_result(tmp_path):
    rec = BagRecorder(tmp_path / "empty", TOPICS, store=typestore())
    rec.close()
    p = analyze(rec.paths[0])
    assert p.returncode == 1, p.stderr[-2000:]
    r = json.loads(p.stdout)
    assert r["valid"] is False and r["reason"].startswith("0 fresh mode_projection samples: nothing to analyse")
    assert p.stderr.strip().endswith(r["reason"])


def test_a_plant_that_did_not_move_is_not_a_result(tmp_path):
    p = analyze(_bag(tmp_path / "still", amplitude=1e-21, fire=False))
    assert p.returncode == 1, p.stderr[-2000:]
    r = json.loads(p.stdout)
    assert r["valid"] is False
    assert "nothing oscillated: xd_b amplitude" in r["reason"] and "the controller never fired" in r["reason"]
    report = open(r["report"]).read()
    assert "**Not a valid result:" in report


def test_an_oscillating_run_is_valid(tmp_path):
    p = analyze(_bag(tmp_path / "run"))
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout)
    assert r["valid"] is True and r["reason"] == ""
    assert r["dominant_frequency_hz"] == pytest.approx(3.0, rel=0.02)
    assert r["predicted_frequency_hz"] == pytest.approx(3.335, rel=0.01)      # config/modes.yaml, standing M3
    assert len(r["firing_times_s"]) >= 15


def test_bags_of_different_runs_are_not_merged_unless_asked(tmp_path):
    a, b = _bag(tmp_path / "a", start_s=0.0), _bag(tmp_path / "b", start_s=1.0)        # overlapping in time
    p = analyze(a, b)
    assert p.returncode == 2, p.stderr[-2000:]
    assert p.stderr.strip() == (f"ebert-analyze: the bags are not one run: {a} and {b} overlap in time (two "
                                "recordings, not the pieces of one); analyse them one by one, or pass --merge-runs")
    p = analyze(a, b, "--merge-runs")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "overlap" in json.loads(p.stdout)["merged_runs"]


def test_bags_far_apart_in_time_are_different_runs(tmp_path):
    a, b = _bag(tmp_path / "a", start_s=0.0, seconds=1.0), _bag(tmp_path / "b", start_s=60.0, seconds=1.0)
    p = analyze(a, b)
    assert p.returncode == 2 and "starts 59.0 s after" in p.stderr, p.stderr


def test_the_pieces_of_one_split_run_are_analysed_together(tmp_path):
    a, b = _bag(tmp_path / "r_0", start_s=0.0, seconds=1.5), _bag(tmp_path / "r_1", start_s=1.5, seconds=1.5)
    p = analyze(a, b)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout)
    assert r["topics"]["projection"] == 3000 and "merged_runs" not in r
