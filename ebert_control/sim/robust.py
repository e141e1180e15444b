"""Gaits that survive a model that is wrong by a few per cent.

A perturbation changes the simulated plant only: the trunk mass, every spring rate, the feet's
friction and a transport delay between a command and the motors. The controller and the
estimators keep the nominal model (the nominal stiffness turns q and theta into tau, the mode
vectors and tau_z's offset are the nominal ones), as on a robot whose description is off.

- `sample(n, seed)`: n perturbations drawn uniformly from RANGES (seeded, reproducible).
- `TRIAL_SET`: the fixed small set the robust objective averages over (the nominal model and
  three corners of RANGES), the same for every trial so that trials compare.
- `robustness(mode, row, n, seed)`: a locomotion row over n randomised models: success rate
  (upright and walking forward faster than WALK_MIN_SPEED) and the velocities.
- `optimise_robust(...)`: CMA-ES (Optuna) whose objective is the mean forward velocity over
  TRIAL_SET, a trial failing when any of its models falls.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from .. import config
from ..control.controller import table_values

# the ranges: factors on the trunk mass and on every spring rate, the friction coefficient
# of feet and floor, the command's delay in control cycles (1 kHz: milliseconds)
RANGES = {"trunk_mass": (0.9, 1.1), "stiffness": (0.9, 1.1), "friction": (0.7, 1.3), "delay_ms": (0, 4)}
WALK_MIN_SPEED = 0.03       # m/s over the stepping time: slower is not walking
FALLEN_PENALTY = -1.0       # m/s: a trial in which any model falls scores below any upright one


@dataclasses.dataclass(frozen=True)
class Perturbation:
    trunk_mass: float = 1.0     # factor
    stiffness: float = 1.0      # factor on every spring (shoulder and the hip-knee matrix)
    friction: float = 1.0       # sliding friction coefficient of feet and floor
    delay_ms: int = 0           # control cycles (1 ms) between a command and the motors

    def __post_init__(self):
        for name, (lo, hi) in RANGES.items():
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"perturbation {name} = {v} outside [{lo}, {hi}]")
        if int(self.delay_ms) != self.delay_ms:
            raise ValueError(f"perturbation delay_ms = {self.delay_ms}: whole milliseconds only")

    def plant(self, robot):
        """The perturbed robot that the simulator builds its physics from."""
        return dataclasses.replace(robot, trunk_mass=robot.trunk_mass * self.trunk_mass,
                                   k_shoulder=robot.k_shoulder * self.stiffness,
                                   k_hip_knee=np.asarray(robot.k_hip_knee) * self.stiffness)

    def sim_options(self, robot) -> dict:
        return {"plant": self.plant(robot), "friction": self.friction, "delay_cycles": int(self.delay_ms)}

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


NOMINAL = Perturbation()
TRIAL_SET = (NOMINAL,
             Perturbation(trunk_mass=1.1, stiffness=0.9, friction=0.7, delay_ms=4),    # heavy, soft, slippery, late
             Perturbation(trunk_mass=0.9, stiffness=1.1, friction=1.3, delay_ms=0),    # light, stiff, grippy
             Perturbation(trunk_mass=0.9, stiffness=0.9, friction=0.85, delay_ms=2))


def trial_set(n_random: int = 0, seed: int = 1000) -> tuple:
    """TRIAL_SET and n_random more models from sample(n_random, seed) (a seed other than
    robustness()'s default, so that an evaluation with it stays out of sample)."""
    return TRIAL_SET + (tuple(sample(n_random, seed)) if n_random else ())


def sample(n: int, seed: int = 0) -> list[Perturbation]:
    """n perturbations, uniform in RANGES (the delay uniform over its whole milliseconds)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, not {n}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        lo, hi = RANGES["delay_ms"]
        out.append(Perturbation(trunk_mass=float(rng.uniform(*RANGES["trunk_mass"])),
                                stiffness=float(rng.uniform(*RANGES["stiffness"])),
                                friction=float(rng.uniform(*RANGES["friction"])),
                                delay_ms=int(rng.integers(lo, hi + 1))))
    return out


def load_row(mode_index: int, path: str | Path | None = None, profile: str = "sim") -> tuple[dict, str]:
    """The mode's locomotion row of a controller file as step() params, and the file it came
    from. Default: config/controller_robust.yaml, else config/controller_optimised.yaml, the
    first whose row differs from the published one (a file that keeps the published row has
    no result for that mode), else controller.yaml's published row."""
    if path is None:
        published = config.config_dir() / "controller.yaml"
        base = table_values(config.load("controller", published), profile, mode_index, stepping=True)
        path = published
        for name in ("controller_robust.yaml", "controller_optimised.yaml"):
            p = config.config_dir() / name
            if p.is_file():
                cfg = config.load("controller", p)
                if mode_index in cfg.profiles[profile].locomotion and \
                        table_values(cfg, profile, mode_index, stepping=True) != base:
                    path = p
                    break
    cfg = config.load("controller", Path(path))
    return dict(table_values(cfg, profile, mode_index, stepping=True)), str(path)


def run_model(mode_index: int, params: dict, perturbation: Perturbation = NOMINAL, excite_seconds: float = 3.0,
              step_seconds: float = 8.0, gait: bool = False) -> dict:
    """One stepping run of a row in one (perturbed) model; the record of experiments.step."""
    from ..robot import default
    from .experiments import step

    robot = default()
    r = step(robot, mode_index, excite_seconds=excite_seconds, step_seconds=step_seconds, params=params,
             sim_options=perturbation.sim_options(robot), gait=gait)
    r.pop("_log", None)
    return r


def robust_objective(mode_index: int, params: dict, models=TRIAL_SET, excite_seconds: float = 3.0,
                     step_seconds: float = 8.0) -> dict:
    """Mean forward velocity over `models`; FALLEN_PENALTY if any model falls (the remaining
    models are not run: the trial has failed)."""
    runs = []
    for p in models:
        r = run_model(mode_index, params, p, excite_seconds, step_seconds)
        runs.append({**p.as_dict(), "forward_velocity_mps": r["forward_velocity_mps"], "upright": r["upright"]})
        if not r["upright"]:
            break
    fell = not all(r["upright"] for r in runs)
    v = [r["forward_velocity_mps"] for r in runs]
    return {"objective": FALLEN_PENALTY if fell else float(np.mean(v)), "fell": fell, "runs": runs,
            "velocity_min_mps": float(min(v))}


def robustness(mode_index: int, params: dict, n: int = 20, seed: int = 0, excite_seconds: float = 3.0,
               step_seconds: float = 8.0, progress=None) -> dict:
    """A row over n randomised models (sample(n, seed)): success = upright and forward
    velocity > WALK_MIN_SPEED."""
    wall = time.perf_counter()
    rows = []
    for k, p in enumerate(sample(n, seed)):
        r = run_model(mode_index, params, p, excite_seconds, step_seconds)
        ok = bool(r["upright"] and r["forward_velocity_mps"] > WALK_MIN_SPEED)
        rows.append({**p.as_dict(), "forward_velocity_mps": r["forward_velocity_mps"], "upright": r["upright"],
                     "success": ok})
        if progress is not None:
            progress(k + 1, n)
    v = np.array([r["forward_velocity_mps"] for r in rows])
    return {"mode": mode_index, "success_rate": float(np.mean([r["success"] for r in rows])),
            "velocity_mps": {"mean": float(v.mean()), "min": float(v.min())},
            "perturbations": rows, "models": n, "seed": seed, "ranges": {k: list(v) for k, v in RANGES.items()},
            "walk_min_speed_mps": WALK_MIN_SPEED, "params": {k: (list(v) if isinstance(v, tuple) else v)
                                                             for k, v in params.items()},
            "excite_seconds": excite_seconds, "step_seconds": step_seconds, "wall_s": time.perf_counter() - wall}


# ---- robust optimisation -------------------------------------------------------------------

STEP_RANGE = 0.25          # rad: each step searched within +-0.25 of the start row (a refinement)
STEP_BOUND = 0.8           # rad: and never beyond +-0.8
THETA_HAT_OCTAVES = 1.0    # theta_hat from x0 / 2 to x0 * 2
EPS_TAU_RANGE = (0.0, 0.2)        # N m: extension eps_tau
VELOCITY_RANGE = (1.0, 5.0)       # rad/s: extension velocity limit, never above the hardware's 5
ASYMMETRY_RANGE = 0.15            # rad: extension left/right asymmetry, added to the right legs' steps


def robust_space(start: dict, extensions=(), step_range: float = STEP_RANGE) -> dict:
    """(low, high) per searched variable around the start row (step() params). Always: front
    and hind hip and knee steps (left = right) and log2 theta_hat; extensions add eps_tau,
    velocity_limit and asym (a right-minus-left offset per pair and joint)."""
    s = start["step"]
    centre = {"front_hip": (s[0] + s[2]) / 2, "front_knee": (s[1] + s[3]) / 2,
              "hind_hip": (s[4] + s[6]) / 2, "hind_knee": (s[5] + s[7]) / 2}
    space = {k: (max(c - step_range, -STEP_BOUND), min(c + step_range, STEP_BOUND)) for k, c in centre.items()}
    lt = float(np.log2(start["theta_hat"]))
    space["theta_hat_log2"] = (lt - THETA_HAT_OCTAVES, min(lt + THETA_HAT_OCTAVES, 0.0))
    if "eps_tau" in extensions:
        space["eps_tau"] = EPS_TAU_RANGE
    if "velocity_limit" in extensions:
        space["velocity_limit"] = VELOCITY_RANGE
    if "asymmetric" in extensions:
        for k in centre:
            space[f"asym_{k}"] = (-ASYMMETRY_RANGE, ASYMMETRY_RANGE)
    return space


def start_values(start: dict, extensions=()) -> dict:
    """The start row as values of robust_space (its asymmetry kept, clipped to the range)."""
    s = start["step"]
    v = {"front_hip": (s[0] + s[2]) / 2, "front_knee": (s[1] + s[3]) / 2,
         "hind_hip": (s[4] + s[6]) / 2, "hind_knee": (s[5] + s[7]) / 2,
         "theta_hat_log2": float(np.log2(start["theta_hat"]))}
    if "eps_tau" in extensions:
        v["eps_tau"] = float(np.clip(start["eps_tau"], *EPS_TAU_RANGE))
    if "velocity_limit" in extensions:
        v["velocity_limit"] = float(np.clip(start["velocity_limit"], *VELOCITY_RANGE))
    if "asymmetric" in extensions:
        for k, (right, left) in {"front_hip": (s[0], s[2]), "front_knee": (s[1], s[3]),
                                 "hind_hip": (s[4], s[6]), "hind_knee": (s[5], s[7])}.items():
            v[f"asym_{k}"] = float(np.clip(right - left, -ASYMMETRY_RANGE, ASYMMETRY_RANGE))
    return v


def values_to_params(values: dict, start: dict) -> dict:
    """Searched values -> step() params (unsearched entries from the start row). With an
    asymmetry a, the right leg's step is centre + a/2 and the left's centre - a/2."""
    def pair(name):
        c, a = float(values[name]), float(values.get(f"asym_{name}", 0.0))
        return c + a / 2, c - a / 2                      # right, left
    fh, fk, hh, hk = pair("front_hip"), pair("front_knee"), pair("hind_hip"), pair("hind_knee")
    step = (fh[0], fk[0], fh[1], fk[1], hh[0], hk[0], hh[1], hk[1])   # FR, FL, HR, HL x hip, knee
    return {"step": tuple(round(v, 6) for v in step), "theta_hat": round(float(2.0 ** values["theta_hat_log2"]), 6),
            "eps_tau": round(float(values.get("eps_tau", start["eps_tau"])), 6),
            "velocity_limit": round(float(values.get("velocity_limit", start["velocity_limit"])), 6)}


def optimise_robust(mode_index: int, trials: int, storage: str, start: dict, extensions=(), seed: int = 0,
                    study_name: str | None = None, excite_seconds: float = 3.0, step_seconds: float = 8.0,
                    on_trial=None, models=TRIAL_SET, step_range: float = STEP_RANGE) -> dict:
    """CMA-ES over robust_space(start, extensions, step_range) with robust_objective over
    `models` (TRIAL_SET; (NOMINAL,) searches for a gait in the nominal model only); one
    process (the objective is Python-bound). Trial 0 of a new study is the start row."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    name = study_name or f"ebert_robust_mode{mode_index}_" + ("_".join(sorted(extensions)) or "steps")
    sampler = optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    study = optuna.create_study(study_name=name, storage=storage, direction="maximize", load_if_exists=True,
                                sampler=sampler)
    space = robust_space(start, extensions, step_range)
    if not study.get_trials(deepcopy=False):
        v0 = start_values(start, extensions)
        study.enqueue_trial({k: float(np.clip(v0[k], *space[k])) for k in space})
    wall = time.perf_counter()

    def objective(trial):
        values = {k: trial.suggest_float(k, lo, hi) for k, (lo, hi) in space.items()}
        params = values_to_params(values, start)
        t0 = time.perf_counter()
        r = robust_objective(mode_index, params, models, excite_seconds=excite_seconds, step_seconds=step_seconds)
        trial.set_user_attr("params", {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()})
        trial.set_user_attr("runs", r["runs"])
        trial.set_user_attr("fell", r["fell"])
        trial.set_user_attr("velocity_min_mps", r["velocity_min_mps"])
        trial.set_user_attr("wall_s", time.perf_counter() - t0)
        if on_trial is not None:
            on_trial(trial.number, r, params)
        return r["objective"]

    study.optimize(objective, n_trials=trials, gc_after_trial=False)
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    best = max(done, key=lambda t: t.value)
    first = next((t for t in done if t.number == 0), None)
    return {"mode": mode_index, "study": name, "storage": storage, "extensions": list(extensions), "seed": seed,
            "trials_in_study": len(done), "wall_s": time.perf_counter() - wall,
            "start_params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in start.items()},
            "start_objective": first.value if first else None, "best_trial": best.number,
            "best_objective": best.value, "best_params": best.user_attrs["params"],
            "best_runs": best.user_attrs["runs"], "best_velocity_min_mps": best.user_attrs["velocity_min_mps"],
            "trial_wall_s_median": float(np.median([t.user_attrs.get("wall_s", np.nan) for t in done]))}


def write_rows(path: Path, rows: dict, header: str, profile: str = "sim") -> None:
    """A complete controller YAML (controller.yaml's published values) with the locomotion rows
    of `rows` (mode -> step() params) replaced; checked against the schema after writing."""
    base = config.load("controller", path if Path(path).is_file() else None)
    rows_at = {}
    for mode_index, p in rows.items():
        s = p["step"]
        rows_at[f"profiles.{profile}.locomotion.{int(mode_index)}"] = {
            "velocity_limit": float(p["velocity_limit"]), "theta_hat": float(p["theta_hat"]),
            "eps_tau": float(p["eps_tau"]), "step": [[float(s[2 * k]), float(s[2 * k + 1])] for k in range(4)]}
    base = config.with_values(base, rows_at, str(path))
    config.write_yaml(Path(path), base, header=header)
    config.load("controller", path)
