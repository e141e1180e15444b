"""The gait map: what each mode's gait does as its theta_hat and step lengths are scaled, measured
in the simulation (free feet, stepping posture), for the gait selector (control/gait_selector.py).

Each point is one `experiments.step` run (excitation from rest, then stepping) of a mode's
locomotion row with theta_hat = factor x the row's and every step = scale x the row's. The
points are the trials of an Optuna study with a grid sampler on an RDB storage (the
optimisation's storage: SQLite by default, PostgreSQL to share a sweep across machines), so
that `--workers` on one machine and workers on several machines share one sweep; a trial
records the point's measurements in its user attributes. The map file is built from the
study's finished trials (a point run twice, as a grid sampler can do with parallel workers,
counts once).

Measured per point, over the last `window_seconds` of the stepping time (WINDOW_S, the window
`ebert-sim drive` reports, or the whole stepping time if shorter): forward velocity (trunk x
displacement / window), the slowest forward velocity over consecutive SEGMENT_S segments of the
window (a gait that stalls or walks back for a while shows there, not in the mean), lateral
drift (y) and yaw rate. Over the whole stepping time: stride frequency and length
(experiments.gait_metrics: from the feet's touchdowns), upright (experiments.upright), and the
cost of transport (positive motor work / (m g distance), gait_metrics), which exists only for a
point that moved forward: elsewhere the field is left out.

The map records the model hash (robot, modes and controller files as validated) it was built
for; `load` refuses a map whose hash differs from the current files' (the rows changed:
regenerate it).
"""
from __future__ import annotations

import datetime
import math
import os
import time
from pathlib import Path

import numpy as np

from .. import config
from ..control.controller import table_values

THETA_HAT_FACTORS = (0.5, 0.75, 1.0, 1.25)
STEP_SCALES = (0.5, 0.75, 1.0, 1.25)
STEP_MAX = 1.0            # rad: the controller's bound on a step (config's schema, Params' check)
WINDOW_S = 10.0           # s: speeds over the last WINDOW_S of stepping (sim/drive.py's WINDOW_S)
SEGMENT_S = 2.0           # s: the segments of the window whose slowest speed is recorded


def base_row(mode_index: int, profile: str = "sim") -> dict:
    """The mode's locomotion row of the controller file in use."""
    t = table_values(config.load("controller"), profile, mode_index, stepping=True)
    return {"theta_hat": t["theta_hat"], "eps_tau": t["eps_tau"], "velocity_limit": t["velocity_limit"],
            "step": [[t["step"][2 * k], t["step"][2 * k + 1]] for k in range(4)]}


def point_params(mode_index: int, factor: float, scale: float, profile: str = "sim") -> dict | None:
    """The controller parameters of a grid point, or None when they leave the controller's bounds
    (theta_hat <= 1 rad, steps within +-1 rad)."""
    row = base_row(mode_index, profile)
    theta_hat = factor * row["theta_hat"]
    step = tuple(scale * v for pair in row["step"] for v in pair)
    if not 0.0 < theta_hat <= 1.0 or any(abs(v) > STEP_MAX for v in step):
        return None
    return {"theta_hat": theta_hat, "step": step}


def window_of(step_seconds: float, window_seconds: float | None = None) -> float:
    """The measuring window: `window_seconds` (default WINDOW_S), at most the stepping time."""
    return min(WINDOW_S if window_seconds is None else window_seconds, step_seconds)


def window_speeds(t: np.ndarray, x: np.ndarray, window: float) -> dict:
    """Over the last `window` s of a log (t, trunk pose x): mean forward and lateral speed, yaw
    rate, and the slowest mean forward speed over consecutive SEGMENT_S segments (the whole
    window if shorter)."""
    t0 = t[-1] - window
    k = min(int(np.searchsorted(t, t0 - 1e-9)), len(t) - 1)
    span = t[-1] - t[k]
    yaw = np.unwrap(x[:, 5])
    if span <= 0:
        return {"velocity_mps": 0.0, "velocity_min_mps": 0.0, "lateral_mps": 0.0, "yaw_rate_rps": 0.0}
    n = max(1, int(span / SEGMENT_S + 1e-9))
    edges = [min(int(np.searchsorted(t, t[k] + i * span / n - 1e-9)), len(t) - 1) for i in range(n + 1)]
    seg = [(x[b, 0] - x[a, 0]) / (t[b] - t[a]) for a, b in zip(edges, edges[1:], strict=False)
           if t[b] > t[a]]
    return {"velocity_mps": float((x[-1, 0] - x[k, 0]) / span), "velocity_min_mps": float(min(seg)),
            "lateral_mps": float((x[-1, 1] - x[k, 1]) / span), "yaw_rate_rps": float((yaw[-1] - yaw[k]) / span)}


def measure(mode_index: int, factor: float, scale: float, excite_seconds: float, step_seconds: float,
            profile: str = "sim", window_seconds: float | None = None) -> dict:
    """One point: run it and return its measurements (a point outside the bounds: skipped)."""
    from ..robot import default
    from .experiments import step

    p = point_params(mode_index, factor, scale, profile)
    if p is None:
        return {"skipped": "theta_hat or a step outside the controller's bounds"}
    r = step(default(), mode_index, excite_seconds=excite_seconds, step_seconds=step_seconds, profile=profile, params=p,
             keep_log=False, gait=True)
    log = r["_log"]
    w = window_speeds(np.asarray(log["t"]), np.asarray(log["x"]), window_of(step_seconds, window_seconds))
    g = r["gait"]
    out = {"theta_hat": p["theta_hat"], "theta_hat_factor": factor, "step_scale": scale, **w,
           "stride_hz": g["stride_frequency_hz"], "stride_m": g["stride_length_m"], "upright": bool(r["upright"]),
           "valid": bool(r["valid"])}
    if g["cost_of_transport"] is not None:
        out["cost_of_transport"] = float(g["cost_of_transport"])
    return out


def search_space(modes, factors, scales) -> dict:
    return {"mode": list(modes), "theta_hat_factor": list(factors), "step_scale": list(scales)}


MEASURES = 3              # what a point records; a change of it is another study


def study_name(modes, factors, scales, profile: str, model: str, excite_seconds: float, step_seconds: float,
               window_seconds: float) -> str:
    """The sweep's study: one per grid, model, run times and measuring window (and MEASURES)."""
    import hashlib

    key = repr((sorted(modes), sorted(factors), sorted(scales), profile, model, MEASURES,
                float(excite_seconds), float(step_seconds), float(window_seconds)))
    return f"ebert_gaitmap_{profile}_{hashlib.sha256(key.encode()).hexdigest()[:10]}"


def _objective(trial, space, excite_seconds, step_seconds, window_seconds, profile):
    import socket

    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    mode_index = trial.suggest_categorical("mode", space["mode"])
    factor = trial.suggest_categorical("theta_hat_factor", space["theta_hat_factor"])
    scale = trial.suggest_categorical("step_scale", space["step_scale"])
    r = measure(mode_index, factor, scale, excite_seconds, step_seconds, profile, window_seconds)
    trial.set_user_attr("point", r)
    return r.get("velocity_mps", 0.0) if r.get("upright", False) else -1.0


def _worker(storage, name, space, excite_seconds, step_seconds, window_seconds, profile, heartbeat):
    import signal

    import optuna

    from .optimise import storage_of

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=name, storage=storage_of(storage, *heartbeat),
                              sampler=optuna.samplers.GridSampler(space, seed=None))

    def after(study, _trial):
        if stop:
            study.stop()

    study.optimize(lambda t: _objective(t, space, excite_seconds, step_seconds, window_seconds, profile), n_trials=None,
                   callbacks=[after], gc_after_trial=False)


def points_of(study) -> dict:
    """{mode: [point, ...]} from the study's finished trials, one per grid point (the first)."""
    import optuna

    seen, out = set(), {}
    for t in sorted(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)),
                    key=lambda t: t.number):
        key = (t.params["mode"], t.params["theta_hat_factor"], t.params["step_scale"])
        if key in seen or "skipped" in t.user_attrs["point"]:
            seen.add(key)
            continue
        seen.add(key)
        out.setdefault(int(t.params["mode"]), []).append(t.user_attrs["point"])
    for pts in out.values():
        pts.sort(key=lambda p: (p["theta_hat_factor"], p["step_scale"]))
    return out


def sweep(modes, storage: str, workers: int = 1, factors=THETA_HAT_FACTORS, scales=STEP_SCALES,
          excite_seconds: float = 3.0, step_seconds: float = 8.0, profile: str = "sim", progress=None,
          heartbeat=(10, 60), window_seconds: float | None = None) -> dict:
    """Run (or continue) the grid study; returns its summary and the points by mode. The speeds
    are measured over window_of(step_seconds, window_seconds)."""
    import multiprocessing as mp

    import optuna

    from ..jobs import supervise
    from .optimise import model_hash, record_run, storage_of

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = search_space(modes, factors, scales)
    mh = model_hash()
    window = window_of(step_seconds, window_seconds)
    name = study_name(modes, factors, scales, profile, mh, excite_seconds, step_seconds, window)
    study = optuna.create_study(study_name=name, storage=storage_of(storage, *heartbeat), direction="maximize",
                                load_if_exists=True, sampler=optuna.samplers.GridSampler(space))
    total = len(modes) * len(factors) * len(scales)
    run = record_run(study, {"kind": "gaitmap", "grid_points": total, "workers": workers, "seed": None,
                             "trials": total, "excite_seconds": excite_seconds, "step_seconds": step_seconds,
                             "window_seconds": window, "profile": profile, "modes": list(modes)})
    ctx = mp.get_context("spawn")
    # a grid sampler on a finished grid would still run one trial per worker: start none
    procs = [ctx.Process(target=_worker, args=(storage, name, space, excite_seconds, step_seconds, window, profile,
                                                         heartbeat))
             for _ in range(workers if len(points_done(study)) < total else 0)]
    wall = time.perf_counter()
    done = supervise(procs, poll_s=1.0,
                     on_poll=None if progress is None else lambda: progress(len(points_done(study)), total))
    interrupted = done.forwarded
    failed = done.failed()
    if failed and not interrupted:
        raise RuntimeError(f"gait map worker(s) failed with exit codes {failed}")
    pts = points_of(study)
    done = len(points_done(study))
    return {"study": name, "storage": storage, "model_hash": mh, "run": run, "window_seconds": window,
            "grid_points": total,            "points_done": done, "complete": done >= total, "interrupted": interrupted,
            "wall_s": time.perf_counter() - wall, "points": pts}


def points_done(study) -> set:
    import optuna

    return {(t.params["mode"], t.params["theta_hat_factor"], t.params["step_scale"])
            for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))}


def gaitmap_data(r: dict, modes, factors, scales, excite_seconds, step_seconds, profile: str) -> dict:
    """The map file's content: provenance, then per mode the base row and the points."""
    from .optimise import code_version

    cot = any("cost_of_transport" in p for pts in r["points"].values() for p in pts)
    return {
        "source": {
            "generated_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "code_version": code_version(), "model_hash": r["model_hash"],
            "controller_config": _relative(config.file_of("controller")), "profile": profile,
            "excite_seconds": float(excite_seconds), "step_seconds": float(step_seconds),
            "window_seconds": float(r["window_seconds"]),
            "theta_hat_factors": [float(f) for f in factors], "step_scales": [float(s) for s in scales],
            "feet": "free", "ground": "flat plane, friction 1 (the simulation's)", "study": r["study"],
            "cost_of_transport": "measured" if cot else "not measured",
        },
        "modes": {int(m): {"base": base_row(m, profile), "points": [_clean(p) for p in r["points"].get(m, [])]}
                  for m in modes},
    }


def _relative(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(config.config_dir().resolve().parent))
    except ValueError:
        return str(path)


def _clean(p: dict) -> dict:
    out = {}
    for k, v in p.items():
        if k == "valid" or v is None:                 # no spectral peak: no stride frequency or length
            continue
        out[k] = round(float(v), 6) if isinstance(v, float) and math.isfinite(v) else v
    return out


def write(path: Path, data: dict) -> None:
    src = data["source"]
    header = (f"# Gait map (ebert-sim gaitmap): per mode, theta_hat x {src['theta_hat_factors']} and steps x "
              f"{src['step_scales']} of the locomotion rows of\n# {src['controller_config']}, "
              "free feet on flat ground, "
              f"{src['excite_seconds']:g} s excitation + {src['step_seconds']:g} s stepping per point,\n"
              f"# speeds over its last {src['window_seconds']:g} s.\n"
              f"# Generated {src['generated_utc']} at {src['code_version']}; model hash {src['model_hash']}. "
              "Simulation only: not measured on the robot.\n")
    config.write_yaml(Path(path), data, header=header)
    config.load("gaitmap", path)


def load(path=None, check_model: bool = True) -> config.Settings:
    """The gait map (config/gaitmap.yaml by default), validated; with check_model, refused
    (ConfigError) when the model it was built for is not the current one."""
    from ..schema import ConfigError
    from .optimise import model_hash

    file = Path(path) if path is not None else config.file_of("gaitmap")
    data = config.load("gaitmap", file)
    if check_model:
        src = data.source
        ctl = Path(src.controller_config)
        ctl = ctl if ctl.is_absolute() else config.config_dir().parent / ctl
        with config.use_file("controller", ctl if ctl.is_file() else None):
            now = model_hash()
        if now != src.model_hash:
            raise ConfigError(str(file), "source.model_hash",
                              f"built for model {src.model_hash}, the current "
                              f"robot/modes/{src.controller_config} "
                              f"hash to {now}: regenerate it (ebert-sim gaitmap, `make gaitmap`)")
    return data
