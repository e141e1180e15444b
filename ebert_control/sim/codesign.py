"""Co-design explorer: the six linear modes over a grid of design parameters.

A design point changes the robot description: a spring scale, the trunk's mass, a posture
angle. At each point the linear analysis gives six frequencies and mode vectors. Mode
identity is carried through crossings by the modal assurance criterion (MAC) between the
task-space vectors (rotations scaled by the radius of gyration): starting from the grid
point nearest the unchanged robot, each point's modes are matched one to one (the
assignment of largest total MAC) to those of an already matched neighbour on the grid, so
"M3" at every point is the mode that continues the robot's own M3, whatever its place in
ascending order there.

Parameters (name: meaning):
  springs.hip_knee_scale   factor on the coupled hip-knee stiffness matrix
  springs.shoulder_scale   factor on the shoulder stiffness
  trunk.mass               kg; the trunk's inertia scales with it (same mass distribution)
  posture.<front|hind>_<shoulder|hip|knee>
                           rad, theta0 of that joint pair in the analysed posture (both sides)
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..robot import Robot

if TYPE_CHECKING:
    import optuna
    from matplotlib.figure import Figure

    from ..modes.linear import LinearAnalysis

JOINTS = ("shoulder", "hip", "knee")
PARAMETERS = ("springs.hip_knee_scale", "springs.shoulder_scale", "trunk.mass") + tuple(
    f"posture.{pair}_{j}" for pair in ("front", "hind") for j in JOINTS)


def parse_range(name: str, text: str) -> np.ndarray:
    """'lo:hi:n' -> n values from lo to hi (n >= 1; n = 1 takes lo), or a single value."""
    if name not in PARAMETERS:
        raise ValueError(f"--param {name}: unknown parameter (known: {', '.join(PARAMETERS)})")
    parts = text.split(":")
    try:
        if len(parts) == 1:
            return np.array([float(parts[0])])
        if len(parts) != 3:
            raise ValueError
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"--param {name} {text}: expected LO:HI:N (e.g. 0.5:2:16) or one value") from None
    if n < 1 or not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"--param {name} {text}: N must be at least 1 and LO, HI finite")
    values = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
    if name.startswith("springs.") or name == "trunk.mass":
        if np.any(values <= 0):
            raise ValueError(f"--param {name} {text}: must stay above 0")
    return values


def nominal(robot: Robot, name: str, posture: str) -> float:
    """The unchanged robot's value of a parameter."""
    if name.startswith("springs."):
        return 1.0
    if name == "trunk.mass":
        return float(robot.trunk_mass)
    pair, joint = name.split(".")[1].split("_")
    leg = 0 if pair == "front" else 2
    return float(robot.theta0(posture)[3 * leg + JOINTS.index(joint)])


def design(robot: Robot, params: dict, posture: str) -> Robot:
    """The robot description with the parameters of one design point."""
    changes: dict = {}
    theta0 = robot.theta0(posture)
    for name, value in params.items():
        value = float(value)
        if name == "springs.hip_knee_scale":
            changes["k_hip_knee"] = robot.k_hip_knee * value
        elif name == "springs.shoulder_scale":
            changes["k_shoulder"] = robot.k_shoulder * value
        elif name == "trunk.mass":
            changes["trunk_mass"] = value
            changes["trunk_inertia_origin"] = robot.trunk_inertia_origin * (value / robot.trunk_mass)
        elif name.startswith("posture."):
            pair, joint = name.split(".")[1].split("_")
            legs = (0, 1) if pair == "front" else (2, 3)
            for leg in legs:
                theta0[3 * leg + JOINTS.index(joint)] = value
        else:
            raise ValueError(f"unknown parameter {name!r} (known: {', '.join(PARAMETERS)})")
    changes["postures"] = {**robot.postures, posture: theta0}
    return dataclasses.replace(robot, **changes)


def linear_point(robot: Robot, params: dict, posture: str) -> dict:
    """The linear modes of one design point: ascending frequencies, dominant axes and the
    unit scaled task-space vectors (6, 6), or the reason there is no equilibrium."""
    from ..modes.linear import analyse, task_scale

    rob = design(robot, params, posture)
    try:
        a = analyse(rob, posture)
    except (ValueError, RuntimeError) as exc:          # ConfigError is a ValueError
        return {"params": params, "error": str(exc)}
    scale = task_scale(rob)
    vectors = np.array([scale * m.v for m in a.modes])
    return {"params": params, "frequencies_hz": [m.frequency_hz for m in a.modes],
            "dominant": [m.dominant for m in a.modes], "vectors": vectors.tolist()}


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MAC matrix (6, 6) between the rows of a and b: |a_i . b_j|^2 / (|a_i|^2 |b_j|^2)."""
    num = (a @ b.T) ** 2
    return num / np.outer(np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", b, b))


def track(points: list, grids: dict, reference: dict) -> None:
    """Mode identity through the grid, in place: each valid point gains "order" (order[k] =
    the index in ascending frequency of the mode that continues the reference's mode k+1)
    and "mac" (the MAC of each matched pair with the neighbour it was matched from)."""
    from scipy.optimize import linear_sum_assignment

    names = list(grids)
    index = {}
    for i, p in enumerate(points):
        if "error" not in p:
            index[tuple(int(np.argmin(np.abs(grids[n] - p["params"][n]))) for n in names)] = i
    if not index:
        return
    ref_key = tuple(int(np.argmin(np.abs(grids[n] - reference[n]))) for n in names)
    start = min(index, key=lambda k: sum((a - b) ** 2 for a, b in zip(k, ref_key, strict=False)))
    first = points[index[start]]
    first["order"], first["mac"] = list(range(6)), [1.0] * 6
    queue, seen = deque([start]), {start}
    while queue:
        key = queue.popleft()
        base = points[index[key]]
        vb = np.asarray(base["vectors"])[base["order"]]
        for d, step in itertools.product(range(len(names)), (-1, 1)):
            nb = tuple(k + (step if j == d else 0) for j, k in enumerate(key))
            if nb in seen or nb not in index:
                continue
            seen.add(nb)
            p = points[index[nb]]
            m = mac(vb, np.asarray(p["vectors"]))
            rows, cols = linear_sum_assignment(-m)
            p["order"] = [int(c) for c in cols[np.argsort(rows)]]
            p["mac"] = [float(m[r, c]) for r, c in zip(rows, cols, strict=False)]
            queue.append(nb)


def tracked(point: dict) -> dict:
    """A point's output record: frequencies and dominant axes in tracked identity order."""
    out = {"params": point["params"]}
    if "error" in point or "order" not in point:
        out.update(frequencies_hz=None, dominant=None, error=point.get("error", "not connected to the reference"))
        return out
    order = point["order"]
    out.update(frequencies_hz=[point["frequencies_hz"][k] for k in order],
               dominant=[point["dominant"][k] for k in order],
               ascending_hz=point["frequencies_hz"], mac_min=min(point["mac"]))
    for key in ("sim",):
        if key in point:
            out[key] = point[key]
    return out


# ---- simulated excitation and gait per design point ------------------------------------------------

def _matching_mode(analysis: LinearAnalysis, reference: LinearAnalysis, mode_index: int) -> int:
    """The design's mode (1..6) with the largest MAC against the reference analysis's `mode`."""
    # LinearMode.v: the mode shapes in task-scaled coordinates, unit once scaled
    ref = reference.modes[mode_index - 1].v
    vs = np.array([m.v for m in analysis.modes])
    return int(np.argmax(mac(ref[None], vs)[0])) + 1


def simulate_point(robot: Robot, params: dict, posture: str, kind: str, mode_index: int, seconds: float,
                   excite_seconds: float = 3.0, profile: str = "sim") -> dict:
    """kind excite: bang-bang excitation with pinned feet at `posture` for `seconds` (amplitude,
    frequency, eta); kind step: the gait of `mode` at the stepping posture (excite_seconds of
    excitation, then `seconds` stepping; the published locomotion row) with forward speed and
    cost of transport = positive motor work / (total mass x g x distance)."""
    from .. import config
    from ..analysis.run import amplitude, eta, peaks, spectrum, whole_cycles
    from ..control.controller import table_values
    from ..modes.linear import analyse, modes_file_entry
    from .experiments import FAST_MODE_VELOCITY, setup_run, upright

    where = posture if kind == "excite" else "stepping"
    rob = design(robot, params, posture)
    try:
        analysis = analyse(rob, where)
    except (ValueError, RuntimeError) as exc:
        return {"error": str(exc)}
    m = _matching_mode(analysis, analyse(robot, where), mode_index)
    modes_cfg = config.with_values(config.load("modes"), {"postures": {where: modes_file_entry(analysis)}})
    table = table_values(config.load("controller"), profile, mode_index, stepping=kind == "step")
    if kind == "excite":
        vel = FAST_MODE_VELOCITY.get(mode_index, table["velocity_limit"])
        sim, proj, ctl = setup_run(rob, modes_cfg, where, m, "pinned", profile, table, vel, 1.0)
        ctl.set(operating_mode="excite")
        a = sim.run(ctl, proj, seconds).arrays()
        half = a["t"] >= seconds / 2
        sv = sim.scale * analysis.modes[m - 1].v
        disp = ((a["x"] - analysis.x_eq) * sim.scale) @ (sv / np.linalg.norm(sv))
        f, p = spectrum(a["t"][half], a["xd_b"][half])
        pk = peaks(f, p, n=1, f_min=0.3)
        window = whole_cycles(a["t"][half], a["xd_b"][half])
        e = eta(a["t"], np.einsum("ij,ij->i", a["thetad"], a["tau"]), np.einsum("ij,ij->i", a["qd"], a["tau"]), window)
        return {"kind": kind, "mode": mode_index, "design_mode": m, "amplitude_m": float(amplitude(disp[half])),
                "frequency_hz": pk[0] if pk else None, "linear_hz": analysis.modes[m - 1].frequency_hz, "eta": e}
    sim, proj, ctl = setup_run(rob, modes_cfg, where, m, "free", profile, table, table["velocity_limit"], 1.0,
                               step=table["step"])
    ctl.set(operating_mode="excite")
    sim.run(ctl, proj, excite_seconds, record=())
    x0 = sim.pose()
    ctl.set(operating_mode="step")
    a = sim.run(ctl, proj, seconds, record=("t", "x", "theta", "tau")).arrays()
    x1 = sim.pose()
    dx = float(x1[0] - x0[0])
    power = np.diff(a["theta"], axis=0) / sim.dt * a["tau"][1:]          # per motor, W
    work = float(np.sum(np.maximum(power, 0.0)) * sim.dt)                  # no regeneration: each motor's positive work
    mass = float(np.sum(sim.model.body_mass))
    dist = abs(dx)
    return {"kind": kind, "mode": mode_index, "design_mode": m, "forward_velocity_mps": dx / seconds,
            "upright": upright(a["x"]), "positive_work_j": work,
            "cost_of_transport": work / (mass * rob.gravity * dist) if dist > 1e-4 else None,
            "linear_hz": analysis.modes[m - 1].frequency_hz}


# ---- the sweep as an Optuna grid study --------------------------------------------------------------

def grid_points(grids: dict) -> list[dict]:
    names = list(grids)
    return [dict(zip(names, (float(v) for v in values), strict=True))
            for values in itertools.product(*(grids[n] for n in names))]


def evaluate(spec: dict, params: dict) -> dict:
    """One design point: the linear modes, and the simulation when spec asks for it."""
    from ..robot import default, load

    robot = load(spec["robot"]) if spec.get("robot") else default()
    point = linear_point(robot, params, spec["posture"])
    sim = spec.get("sim")
    if sim and "error" not in point:
        point["sim"] = simulate_point(robot, params, spec["posture"], sim["kind"], sim["mode"], sim["seconds"])
    return point


def _objective(trial: optuna.Trial, spec: dict) -> float:
    params = {n: trial.suggest_float(n, float(min(v)), float(max(v))) for n, v in spec["grids"].items()}
    point = evaluate(spec, params)
    trial.set_user_attr("point", point)
    return point["frequencies_hz"][0] if "frequencies_hz" in point else float("nan")


def _sampler(grids: dict, seed: int = 0) -> optuna.samplers.GridSampler:
    import optuna

    return optuna.samplers.GridSampler({n: [float(x) for x in v] for n, v in grids.items()}, seed=seed)


def worker(storage: str, study_name: str, spec: dict, seed: int) -> None:
    """One worker process: grid points until the grid is done; SIGINT ends it after the point in progress."""
    import signal

    import optuna

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=study_name, storage=storage, sampler=_sampler(spec["grids"], seed))

    def after(study: optuna.Study, _trial: optuna.trial.FrozenTrial) -> None:
        if stop:
            study.stop()

    left = _left(study, spec["grids"])
    if left:       # an exhausted grid sampler would evaluate points again
        study.optimize(lambda t: _objective(t, spec), n_trials=left, callbacks=[after], gc_after_trial=False)


def _left(study: optuna.Study, grids: dict) -> int:
    import optuna

    done = {tuple(round(t.params[n], 12) for n in grids) for t in study.get_trials(
        deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)) if set(t.params) == set(grids)}
    return int(np.prod([len(v) for v in grids.values()])) - len(done)


def study_name_for(spec: dict) -> str:
    import hashlib
    import json

    key = json.dumps({"grids": {n: [float(x) for x in v] for n, v in spec["grids"].items()},
                      "posture": spec["posture"], "sim": spec.get("sim"), "robot": spec.get("robot")}, sort_keys=True)
    return "ebert_sweep_" + hashlib.sha1(key.encode()).hexdigest()[:10]


def sweep(spec: dict, storage: str, study_name: str | None = None, workers: int = 1,
          progress: Callable[[int, int], object] | None = None) -> dict:
    """Every grid point of spec["grids"] (a study continues: finished points are kept), then
    mode identity by MAC. Returns {"points": [...], "study", "storage", "complete", "wall_s"}."""
    import multiprocessing as mp
    import time

    import optuna

    from ..jobs import supervise

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    name = study_name or study_name_for(spec)
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True, sampler=_sampler(spec["grids"]))
    total = int(np.prod([len(v) for v in spec["grids"].values()]))
    wall = time.perf_counter()
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=worker, args=(storage, name, spec, k)) for k in range(workers)] \
        if _left(study, spec["grids"]) else []
    def show() -> None:
        if progress is not None:
            progress(len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))), total)

    done = supervise(procs, poll_s=0.2, on_poll=show)
    failed = done.failed()
    if failed and not done.interrupts:
        raise RuntimeError(f"sweep worker(s) failed with exit codes {failed}")
    by_key = {}
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        p = t.user_attrs["point"]
        by_key[tuple(round(p["params"][n], 12) for n in spec["grids"])] = p
    points = [by_key[k] for k in sorted(by_key)]
    track(points, {n: np.asarray(v, float) for n, v in spec["grids"].items()}, spec["reference"])
    return {"study": name, "storage": storage, "complete": len(points) >= total, "points_done": len(points),
            "points_total": total, "wall_s": time.perf_counter() - wall,
            "points": [tracked(p) for p in points]}


# ---- output -------------------------------------------------------------------------------------

AXIS_COLORS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green", "roll": "tab:red", "pitch": "tab:purple",
               "yaw": "tab:brown"}


def write_csv(path: str | Path, points: list, names: list) -> None:
    import csv

    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        sim_keys = sorted({k for p in points for k in (p.get("sim") or {}) if k not in ("kind", "mode")})
        out.writerow(names + [f"M{k}_hz" for k in range(1, 7)] + [f"M{k}_dominant" for k in range(1, 7)]
                     + ["mac_min", "error"] + [f"sim_{k}" for k in sim_keys])
        for p in points:
            f_hz = p["frequencies_hz"] or [""] * 6
            dom = p["dominant"] or [""] * 6
            sim = p.get("sim") or {}
            out.writerow([p["params"][n] for n in names] + list(f_hz) + list(dom)
                         + [p.get("mac_min", ""), p.get("error", "")] + [sim.get(k, "") for k in sim_keys])


def plot(points: list, grids: dict, reference: dict, stamp: str) -> Figure:
    """Frequency against each parameter (the others at the grid value nearest the unchanged
    robot), one line per tracked mode, markers coloured by the dominant motion there."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    names = list(grids)
    near = {n: float(grids[n][int(np.argmin(np.abs(np.asarray(grids[n]) - reference[n])))]) for n in names}
    fig = Figure(figsize=(6 * len(names), 4.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(names), squeeze=False)).ravel()
    for ax, n in zip(axes, names, strict=False):
        line = [p for p in points if p["frequencies_hz"] is not None
                and all(abs(p["params"][o] - near[o]) < 1e-12 for o in names if o != n)]
        line.sort(key=lambda p: p["params"][n])
        xs = [p["params"][n] for p in line]
        for k in range(6):
            ys = [p["frequencies_hz"][k] for p in line]
            ax.plot(xs, ys, "-", color="0.7", lw=1)
            ax.scatter(xs, ys, c=[AXIS_COLORS[p["dominant"][k]] for p in line], s=18, zorder=3)
            if line:
                ax.annotate(f"M{k + 1}", (xs[-1], ys[-1]), textcoords="offset points", xytext=(4, 0), fontsize=8)
        ax.axvline(reference[n], color="k", lw=0.8, ls=":")
        ax.set_xlabel(n + ("" if n.startswith("springs.") else (" [kg]" if n == "trunk.mass" else " [rad]")))
        ax.set_ylabel("linear frequency [Hz]")
        others = ", ".join(f"{o} = {near[o]:.3g}" for o in names if o != n)
        ax.set_title(f"modes against {n}" + (f"\n({others})" if others else ""), fontsize=9)
        ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], marker="o", ls="", color=c, label=a) for a, c in AXIS_COLORS.items()]
    axes[-1].legend(handles=handles, title="dominant", fontsize=8, loc="upper left")
    fig.text(0.99, 0.005, stamp, fontsize=6, ha="right", va="bottom", color="0.4")
    return fig
