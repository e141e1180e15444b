"""Step-length optimisation (docs/method.md section 7): Optuna's CMA-ES over the front and hind
hip and knee steps (left = right) and theta_hat; each trial excites the mode, then steps for
8 s with free feet; the objective is the forward velocity.

The study lives in an Optuna RDB storage (SQLite file by default, any Optuna URL such as
postgresql://... so that several machines share one study). Workers are processes (the
simulation is Python-bound: threads would share one core), each pulling trials from the
same study; the parent shows one progress bar over all of them.

Many machines, one study: every worker's storage has a heartbeat (HEARTBEAT_S): a trial whose
worker died (killed, power lost, network gone) stops beating, and the next trial any worker
starts after GRACE_S marks it failed and queues its parameters again (RetryFailedTrialCallback,
once), so a dead machine leaves no trial running for ever and loses no point of the search.

Repeatability: each run stores its seed, budget, worker count, the model hash (robot, modes
and controller files as validated) and the code version in the study's user attributes
(`run:<UTC time>:<host>:<pid>`), and the study keeps the model hash of its first run: a run
whose model differs is refused (its trials would not be comparable).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

from .. import config
from ..control.controller import table_values
from ..jobs import supervise

PARAMS = ("front_hip", "front_knee", "hind_hip", "hind_knee", "theta_hat")
STEP_RANGE = 0.5          # rad: each step searched within +-0.5 of its published value: wide
                          # enough to flip its sign (in this model the published signs often
                          # latch the stepping law or walk backwards)
STEP_BOUND = 0.8          # rad: and never beyond +-0.8 (the published steps reach 0.40)
THETA_HAT_OCTAVES = 1.5   # theta_hat searched from x0 / 2**1.5 to x0 * 2**1.5 (log scale)
FALLEN_PENALTY = -1.0     # m/s: a trial that falls over (experiments.step: upright) scores below any upright one
HEARTBEAT_S = 10.0        # s between a running trial's heartbeats in the storage
GRACE_S = 60.0            # s without a heartbeat after which a running trial counts as its worker's death


def start_point(mode_index: int, profile: str = "sim") -> dict:
    """The published locomotion row as the optimiser's x0 (left and right averaged)."""
    t = table_values(config.load("controller"), profile, mode_index, stepping=True)
    s = t["step"]                        # FR hip, FR knee, FL hip, FL knee, HR hip, HR knee, HL hip, HL knee
    return {"front_hip": (s[0] + s[2]) / 2, "front_knee": (s[1] + s[3]) / 2, "hind_hip": (s[4] + s[6]) / 2,
            "hind_knee": (s[5] + s[7]) / 2, "theta_hat": t["theta_hat"]}


def as_controller_params(p: dict) -> dict:
    """Trial parameters -> controller step tuple [FR, FL, HR, HL] x [hip, knee] and theta_hat."""
    front, hind = (p["front_hip"], p["front_knee"]), (p["hind_hip"], p["hind_knee"])
    return {"step": (*front, *front, *hind, *hind), "theta_hat": p["theta_hat"]}


def evaluate(mode_index: int, p: dict, excite_seconds: float = 3.0, step_seconds: float = 8.0,
             profile: str = "sim") -> dict:
    from ..robot import default
    from .experiments import step

    r = step(default(), mode_index, excite_seconds=excite_seconds, step_seconds=step_seconds, profile=profile,
             params=as_controller_params(p))
    r["objective"] = r["forward_velocity_mps"] if r["upright"] else FALLEN_PENALTY
    return r


def search_space(mode_index: int, profile: str = "sim") -> dict:
    """(low, high) per searched variable, centred on the published values: CMA-ES starts
    at the centre of the box (Optuna 4.9 deprecated x0/sigma0; sigma0 is a sixth of the range)."""
    x0 = start_point(mode_index, profile)
    space = {}
    for k in PARAMS[:4]:
        c = min(max(x0[k], -STEP_BOUND + STEP_RANGE), STEP_BOUND - STEP_RANGE)
        space[k] = (c - STEP_RANGE, c + STEP_RANGE)
    log2 = np.log2(x0["theta_hat"])
    space["theta_hat_log2"] = (log2 - THETA_HAT_OCTAVES, log2 + THETA_HAT_OCTAVES)
    return space


def trial_params(values: dict) -> dict:
    """Searched variables -> step and theta_hat parameters."""
    p = {k: float(values[k]) for k in PARAMS[:4]}
    p["theta_hat"] = float(2.0 ** values["theta_hat_log2"])
    return p


def storage_of(url: str, heartbeat_s: float = HEARTBEAT_S, grace_s: float = GRACE_S):
    """The RDB storage of `url` with the heartbeat that fails a dead worker's trial after
    grace_s and runs its parameters once more."""
    import warnings

    import optuna
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    with warnings.catch_warnings():                  # the heartbeat is "experimental" in Optuna 5
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(url, heartbeat_interval=int(max(1, round(heartbeat_s))),
                                          grace_period=int(max(1, round(grace_s))),
                                          heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=1))


def model_hash() -> str:
    """sha256 (first 16 hex digits) of the robot, modes and controller files as loaded and
    validated (the files the run reads, $EBERT_CONTROLLER_CONFIG included): comments and
    layout do not change it, any value a simulated gait reads does."""
    import hashlib
    import json

    data = {kind: config.as_dict(config.load(kind)) for kind in ("robot", "modes", "controller")}
    modes = data["modes"]
    # of the modes file, what a simulated run reads (equilibria, w, v, frequencies): not its
    # description, nor the nnm tables, which only the nnm injection of `ebert-sim excite` uses
    data["modes"] = {"source": modes["source"], "postures": {
        name: {**{k: v for k, v in section.items() if k != "modes"},
               "modes": {m: {k: v for k, v in entry.items() if k != "nnm"} for m, entry in section["modes"].items()}}
        for name, section in modes["postures"].items()}}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def code_version() -> str:
    """`git describe --always --dirty` of the source tree this package runs from, else the
    installed package's version."""
    from ..provenance import describe

    described = describe()
    if described:
        return "git " + described
    from importlib.metadata import PackageNotFoundError, version

    try:
        return "ebert_control " + version("ebert_control")
    except PackageNotFoundError:
        return "unknown"


def _objective(trial, mode_index, excite_seconds, step_seconds, profile):
    import socket

    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    values = {k: trial.suggest_float(k, lo, hi) for k, (lo, hi) in search_space(mode_index, profile).items()}
    p = trial_params(values)
    r = evaluate(mode_index, p, excite_seconds, step_seconds, profile)
    trial.set_user_attr("params", p)
    trial.set_user_attr("forward_velocity_mps", r["forward_velocity_mps"])
    trial.set_user_attr("upright", r["upright"])
    trial.set_user_attr("min_height_m", r["min_height_m"])
    trial.set_user_attr("gait_frequency_peaks_hz", r["gait_frequency_peaks_hz"])
    return r["objective"]


def _sampler(seed: int | None):
    import optuna

    return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)


def _worker(storage: str, study_name: str, mode_index: int, n_trials: int, seed, excite_seconds, step_seconds, profile,
            heartbeat=(HEARTBEAT_S, GRACE_S)):
    """One worker process. SIGINT (the parent's, or a terminal's Ctrl-C) ends it after the
    trial in progress, which is completed and stored: no trial is left half-run in the study."""
    import signal

    import optuna

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=study_name, storage=storage_of(storage, *heartbeat), sampler=_sampler(seed))

    def after_trial(study, _trial):
        if stop:
            study.stop()

    study.optimize(lambda t: _objective(t, mode_index, excite_seconds, step_seconds, profile), n_trials=n_trials,
                   gc_after_trial=False, callbacks=[after_trial])


def default_storage(out_dir: Path) -> str:
    out_dir.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{(out_dir / 'optuna.db').resolve()}"


def optimise(mode_index: int, trials: int, storage: str, study_name: str | None = None, workers: int = 1,
             seed: int | None = 0, excite_seconds: float = 3.0, step_seconds: float = 8.0, profile: str = "sim",
             progress: bool = True, heartbeat=(HEARTBEAT_S, GRACE_S)) -> dict:
    """Run `trials` more trials of the study (created if new, continued if it exists).
    heartbeat: (interval, grace) in s of the storage's heartbeat (see the module's docstring)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study_name = study_name or f"ebert_step_mode{mode_index}_{profile}"
    study = optuna.create_study(study_name=study_name, storage=storage_of(storage, *heartbeat), direction="maximize",
                                load_if_exists=True, sampler=_sampler(seed))
    run = record_run(study, {"seed": seed, "trials": trials, "workers": workers, "excite_seconds": excite_seconds,
                             "step_seconds": step_seconds, "profile": profile, "mode": mode_index})
    done0 = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    if not study.get_trials(deepcopy=False):
        x0 = start_point(mode_index, profile)                       # the published values are trial 0
        study.enqueue_trial({**{k: x0[k] for k in PARAMS[:4]}, "theta_hat_log2": float(np.log2(x0["theta_hat"]))})
    shares = [trials // workers + (1 if k < trials % workers else 0) for k in range(workers)]
    ctx = mp.get_context("spawn")                             # no forked ROS/MuJoCo state
    wall = time.perf_counter()
    procs = [ctx.Process(target=_worker, args=(storage, study_name, mode_index, n, None if seed is None else seed + k,
                                               excite_seconds, step_seconds, profile, heartbeat))
             for k, n in enumerate(shares) if n]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=trials, desc=f"mode {mode_index} CMA-ES", unit="trial")

    def show():
        done = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))) - done0
        bar.n = min(done, trials)
        best = _best(study)
        if best is not None:
            bar.set_postfix(best=f"{best.value:+.4f} m/s")
        bar.refresh()

    # Ctrl-C is counted by a handler, not raised as a KeyboardInterrupt: one raised inside the
    # storage layer's calls (SQLAlchemy, sqlite) can be swallowed there, and the run would go on
    try:
        done = supervise(procs, poll_s=0.1, on_poll=show if bar is not None else None, abandon=True,
                         on_interrupt=lambda: print("stopping after the trials in progress (Ctrl-C again to "
                                                    "abandon them)", file=sys.stderr))
    finally:
        if bar is not None:
            bar.close()
    interrupted = done.interrupts > 0
    wall = time.perf_counter() - wall
    failed = done.failed()
    if failed and not interrupted:
        raise RuntimeError(f"optimisation worker(s) failed with exit codes {failed}")
    best = _best(study)
    completed = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    start = next((t for t in completed if t.number == 0), None)
    base = {"mode": mode_index, "profile": profile, "study": study_name, "storage": storage, "trials": trials,
            "trials_done": len(completed) - done0, "trials_in_study": len(completed), "workers": workers,
            "wall_s": wall, "interrupted": interrupted, "run": run,
            "trials_failed_in_study": len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))),
            "start_params": start_point(mode_index, profile),
            "start_forward_velocity_mps": start.user_attrs.get("forward_velocity_mps") if start else None}
    if best is None:
        return {**base, "best_params": None, "best_forward_velocity_mps": None, "best_upright": None,
                "best_trial": None, "best_gait_frequency_peaks_hz": None, "improved": False}
    improved = best.number != 0 and (start is None or best.value > start.value)
    return {**base,
            "improved": improved,
            "best_params": best.user_attrs["params"],
            "best_forward_velocity_mps": best.user_attrs["forward_velocity_mps"],
            "best_upright": best.user_attrs["upright"], "best_trial": best.number,
            "best_gait_frequency_peaks_hz": best.user_attrs.get("gait_frequency_peaks_hz")}


def record_run(study, budget: dict) -> dict:
    """Store this run's seed, budget, model hash and code version in the study's user attributes
    (one key per run: runs on several machines never overwrite each other). The study keeps
    the model hash of its first run; a run of another model is refused (UsageError)."""
    import datetime
    import socket

    from ..errors import UsageError

    mh = model_hash()
    attrs = study.user_attrs
    if attrs.get("model_hash", mh) != mh:
        raise UsageError(f"study {study.study_name}: built with model hash {attrs['model_hash']}, this run's model "
                         f"(robot.yaml, modes.yaml, {config.file_of('controller')}) hashes to {mh}: "
                         "run it as another --study")
    if "model_hash" not in attrs:
        study.set_user_attr("model_hash", mh)
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    run = {**budget, "model_hash": mh, "code_version": code_version(),
           "controller_config": str(config.file_of("controller")),
           "host": socket.gethostname(), "pid": os.getpid(), "started_utc": now}
    study.set_user_attr(f"run:{now}:{run['host']}:{run['pid']}", run)
    return run


def runs_of(study) -> list[dict]:
    """Every run's record in the study, oldest first."""
    return sorted((v for k, v in study.user_attrs.items() if k.startswith("run:")), key=lambda r: r["started_utc"])


def _best(study):
    import optuna

    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return max(done, key=lambda t: t.value) if done else None


def write_profile(path: Path, mode_index: int, params: dict, profile: str = "sim") -> dict:
    """Write the best parameters into a controller profile file: a complete controller YAML
    (a copy of config/controller.yaml, or the file itself if it exists) with the mode's
    locomotion row of `profile` replaced; the controller node loads it via controller_config."""
    base = config.load("controller", path if Path(path).is_file() else None)
    p = as_controller_params(params)
    row = config.as_dict(base.profiles[profile].locomotion.get(mode_index)) or {}
    step = p["step"]
    row.update(theta_hat=round(float(p["theta_hat"]), 6),
               step=[[round(float(step[2 * k]), 6), round(float(step[2 * k + 1]), 6)] for k in range(4)])
    published = table_values(config.load("controller"), profile, mode_index, True)
    row.setdefault("velocity_limit", published["velocity_limit"])
    row.setdefault("eps_tau", published["eps_tau"])
    base = config.with_values(base, {f"profiles.{profile}.locomotion.{mode_index}": row}, str(path))
    config.write_yaml(Path(path), base, header=f"# Controller parameters with optimised locomotion rows "
                                                f"(ebert-sim optimise); last: mode {mode_index}, profile {profile}.\n")
    config.load("controller", path)                 # what we wrote passes the schema
    return row
