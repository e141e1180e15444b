"""One optimisation study on a real PostgreSQL server shared by two ebert-sim processes (as two
machines would share it), one of them killed (SIGKILL) in the middle of a trial: its trial is
marked failed through the storage's heartbeat, its parameters are run again by the survivor,
which finishes its own budget; no trial is left running."""
import json
import os
import signal
import subprocess
import sys
import time
import warnings

import pytest
from pg_cluster import Cluster, unavailable
from waiting import wait_for

from ebert_control.sim import optimise as opt

optuna = pytest.importorskip("optuna")


@pytest.fixture(scope="module")
def postgres():
    why = unavailable()
    if why:
        print(f"\nskipping the PostgreSQL study test: {why}", file=sys.stderr)
        pytest.skip(why)
    cluster = Cluster()
    try:
        yield cluster.start()
    finally:
        cluster.stop()


STUDY = "pg_two_workers"
B_TRIALS = 14
SHORT = ["--mode", "3", "--excite", "0.3", "--seconds", "1.0", "--heartbeat", "1", "--grace", "2", "--json"]


def _cli(storage, out, trials, **kw):
    return subprocess.Popen([sys.executable, "-m", "ebert_control.cli.sim", "optimise", *SHORT, "--trials", str(trials),
                             "--storage", storage, "--study", STUDY, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


_STORAGES = {}


def _trials(url):
    storage = _STORAGES.setdefault(url, optuna.storages.RDBStorage(url))     # one engine for all the polls
    try:
        return optuna.load_study(study_name=STUDY, storage=storage).get_trials(deepcopy=False)
    except KeyError:                                  # the study is not created yet
        return []


def test_a_worker_killed_mid_trial_leaves_the_study_consistent(postgres, tmp_path):
    S = optuna.trial.TrialState
    t0 = time.monotonic()
    a = _cli(postgres, tmp_path / "a", 40, start_new_session=True)       # the machine that will die
    try:
        first = wait_for(lambda: [t for t in _trials(postgres) if "worker" in t.user_attrs], 90,
                         "worker A in its first trial", lambda: a.poll(), interval=0.2)
        a_tag = first[0].user_attrs["worker"]
        # A has made the study: B joins it, with a budget that outlasts A's heartbeat grace after the
        # kill however fast its trials run (B marks A's trial failed at the start of a later trial)
        b = _cli(postgres, tmp_path / "b", B_TRIALS)
        wait_for(lambda: [t for t in _trials(postgres) if t.state == S.COMPLETE and t.user_attrs["worker"] != a_tag],
                 120, "a trial completed by worker B (both adding trials to one study)",
                 lambda: [(t.number, t.state.name, t.user_attrs.get("worker")) for t in _trials(postgres)],
                 interval=0.2)
        def a_running():
            return [t for t in _trials(postgres) if t.state == S.RUNNING and t.params
                    and t.user_attrs.get("worker") == a_tag]

        # A trial seen running can complete before a signal lands (A then dies between two trials):
        # A is frozen (SIGSTOP) first and the study read again; if the trial had completed, A goes
        # on (SIGCONT) to its next one
        for _ in range(5):
            wait_for(a_running, 30, "worker A in a trial with its parameters drawn",
                     lambda: [(t.number, t.state.name) for t in _trials(postgres)], interval=0.05)
            os.killpg(a.pid, signal.SIGSTOP)
            if a_running():
                break
            os.killpg(a.pid, signal.SIGCONT)
        else:
            raise AssertionError("worker A completed each of 5 trials seen running before it was stopped")
        t_kill = time.monotonic() - t0
        os.killpg(a.pid, signal.SIGKILL)                  # the whole of A: its CLI and its worker process
        a.wait(timeout=10)
    finally:
        if a.poll() is None:
            os.killpg(a.pid, signal.SIGKILL)
    out, err = b.communicate(timeout=120)
    t_b = time.monotonic() - t0
    print(f"A killed at {t_kill:.1f} s, B done at {t_b:.1f} s", file=sys.stderr)
    assert b.returncode == 0, err[-3000:]
    r = json.loads(out)
    trials = _trials(postgres)
    by = {t.number: t for t in trials}
    unfinished = [t for t in trials if t.user_attrs.get("worker") == a_tag and t.state != S.COMPLETE]
    assert len(unfinished) == 1, [(t.number, t.state.name, t.user_attrs.get("worker")) for t in trials]   # A died in it
    killed = unfinished[0]
    assert [t.number for t in trials if t.state in (S.RUNNING, S.WAITING)] == [], \
        [(t.number, t.state.name) for t in trials]
    # the dead worker's trial, marked failed
    assert by[killed.number].state == S.FAIL, \
        [(t.number, t.state.name, t.user_attrs.get("worker")) for t in trials]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        retries = [t for t in trials if optuna.storages.RetryHeartbeatStaleTrialCallback.retried_trial_number(t)
                   == killed.number]
    assert len(retries) == 1 and retries[0].state == S.COMPLETE and retries[0].user_attrs["worker"] != a_tag
    if killed.params:      # A could have finished that trial and started the next as the kill landed
        # the same point, run again by the survivor (the kill can land while A draws the point:
        # the parameters it had drawn by then)
        assert set(killed.params) <= set(retries[0].params)
        assert {k: retries[0].params[k] for k in killed.params} == pytest.approx(killed.params)
    b_done = [t for t in trials if t.state == S.COMPLETE and t.user_attrs["worker"] != a_tag]
    assert len(b_done) == B_TRIALS                                 # B's whole budget (the retry among them)
    assert r["trials_failed_in_study"] == 1, (r, [(t.number, t.state.name, t.user_attrs.get("worker")) for t in trials])
    study = optuna.load_study(study_name=STUDY, storage=postgres)
    runs = opt.runs_of(study)
    assert len(runs) == 2 and {x["trials"] for x in runs} == {40, B_TRIALS}
    assert {x["model_hash"] for x in runs} == {study.user_attrs["model_hash"]} == {opt.model_hash()}
    assert all(x["seed"] == 0 and x["code_version"] for x in runs)
