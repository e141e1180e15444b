"""Simulation experiments of docs/method.md section 7 (headless, as fast as possible)."""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from .. import config
from ..analysis.run import (
    DISPLACEMENT_FLOOR,
    MIN_PERIODS,
    XD_B_FLOOR,
    amplitude,
    eta,
    peaks,
    spectrum,
    validity,
    whole_cycles,
)
from ..control.controller import Controller, Params, table_values
from ..estimation.projection import projector_from_modes
from ..robot import N_JOINTS, Robot
from .simulator import Simulation

# The fast modes need a higher motor velocity limit than the published 1 rad/s to push at
# their own frequency (at 1 rad/s a push cannot follow their period and the oscillation locks
# below it); 5 rad/s is the hardware maximum.
FAST_MODE_VELOCITY = {5: 5.0, 6: 5.0}
TRUNK_CLEARANCE = 0.05    # m: trunk height below which its box (3 cm half-height) is on the floor
FORWARD_MIN_SPEED = 0.001  # m/s: a grid cell whose trunk gains less than this on average drifts, it does not walk


def setup_run(robot: Robot, modes_cfg: config.Settings, posture: str, mode_index: int, feet: str, profile: str,
              table: dict, velocity_limit: float, settle: float, physics_dt: float | None = None, step=None,
              tau_eq: str | None = None, injection: str = "linear", sim_options: dict | None = None,
              projection: str = "linear"):
    """A settled simulation, the mode's projector and a controller with the given table row;
    tau_eq (model | measured) and its settle period from controller.yaml's common section
    unless given; injection nnm reads the modes file's nnm tables, projection nnm the same
    table through estimation/projection.py (as the tau_z node does). sim_options: more
    Simulation keywords (plant, friction, delay_cycles, damping ...)."""
    from ..control.injection import tables_from_modes

    common = config.load("controller").common
    sim = Simulation(robot, posture, feet=feet, **({} if physics_dt is None else {"physics_dt": physics_dt}),
                     **(sim_options or {}))
    sim.settle(settle)
    proj = projector_from_modes(modes_cfg, posture, mode_index, robot, projection)
    w = {p: {m: e.w for m, e in s.modes.items()} for p, s in modes_cfg.postures.items()}
    params = Params(mode=mode_index, posture=posture, profile=profile, theta_hat=table["theta_hat"],
                    eps_tau=table["eps_tau"],
                    velocity_limit=velocity_limit, tau_eq=tau_eq or common.tau_eq,
                    tau_eq_settle=common.tau_eq_settle, injection=injection,
                    **({} if step is None else {"step": tuple(step)}))
    tables = tables_from_modes(modes_cfg) if injection == "nnm" else {}
    ctl = Controller(w, {p: robot.theta0(p) for p in modes_cfg.postures}, params, sim.dt, tables)
    return sim, proj, ctl


def sea_work_rates(theta: np.ndarray, q: np.ndarray, k_full: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(motor power thetad^T tau, link power qd^T tau) per sample of a simulation log, exact for
    the simulator's zero-order hold: theta[i] is the motor position held over the cycle ending
    at sample i, q[i] the link position at sample i; the motors jump to theta[i + 1] at sample
    i and stay there while the links move to q[i + 1]. The motor's work in that jump is
    dtheta^T K (theta_mid - q[i]) (the spring torque halfway through the jump: pairing the
    difference with the torque after it overstates the work by dtheta^T K dtheta / 2 a cycle),
    the link's work over the cycle dq^T K (theta[i + 1] - q_mid) (the torque is linear in q).
    Summed, motor work minus link work is exactly the change of the springs' energy. The last
    sample, with no next one, gets zero."""
    dth = np.diff(theta, axis=0)
    dq = np.diff(q, axis=0)
    motor = np.einsum("ij,ij->i", dth, (0.5 * (theta[:-1] + theta[1:]) - q[:-1]) @ k_full.T) / dt
    link = np.einsum("ij,ij->i", dq, (theta[1:] - 0.5 * (q[:-1] + q[1:])) @ k_full.T) / dt
    return np.append(motor, 0.0), np.append(link, 0.0)


def upright(x: np.ndarray) -> bool:
    """Roll and pitch stayed within 45 degrees and the trunk never touched the floor (its box
    is 3 cm half-height): crawling on the belly is not walking."""
    return bool(np.all(np.abs(x[:, 3:5]) < 0.8) and x[:, 2].min() > TRUNK_CLEARANCE)


def excite(robot: Robot, mode_index: int, seconds: float = 12.0, profile: str = "sim", posture: str = "standing",
           velocity_limit: float | None = None, controller_on: bool = True, settle: float = 1.0,
           physics_dt: float | None = None, tau_eq: str | None = None, injection: str = "linear",
           theta_hat: float | None = None, sim_options: dict | None = None, projection: str = "linear") -> dict:
    """Bang-bang excitation from rest with pinned feet; returns the record (and the log).
    tau_eq measured: the first tau_eq_settle seconds hold theta0 while tau_z is averaged.
    injection: linear (along w) or nnm (the modes file's nnm table); projection: tau_z
    along w (linear) or along the table's direction at the current energy (nnm; the record's
    "projection" is what was used, "projection_fallback" why not nnm); theta_hat: instead of
    the table's. eta: over the whole cycles of the second half, powers from sea_work_rates."""
    from ..modes.hysteresis import hysteresis

    table = table_values(config.load("controller"), profile, mode_index, stepping=False)
    if theta_hat is not None:
        table["theta_hat"] = theta_hat
    if velocity_limit is None:
        velocity_limit = FAST_MODE_VELOCITY.get(mode_index, table["velocity_limit"])
    sim, proj, ctl = setup_run(robot, config.load("modes"), posture, mode_index, "pinned", profile, table,
                               velocity_limit, settle, physics_dt, tau_eq=tau_eq, injection=injection,
                               sim_options=sim_options, projection=projection)
    if controller_on:
        ctl.set(operating_mode="excite")
    wall = time.perf_counter()
    log = sim.run(ctl, proj, seconds)
    wall = time.perf_counter() - wall
    a = log.arrays()
    half = a["t"] >= seconds / 2                      # the sustained part
    f, p = spectrum(a["t"][half], a["xd_b"][half])
    pk = peaks(f, p, n=2, f_min=0.3)
    lin = sim.analysis.modes[mode_index - 1]
    # amplitude along the mode: displacement projected on the unit (scaled) mode direction
    sv = sim.scale * lin.v
    disp = ((a["x"] - sim.analysis.x_eq) * sim.scale) @ (sv / np.linalg.norm(sv))
    window = whole_cycles(a["t"][half], a["xd_b"][half])
    motor_p, link_p = sea_work_rates(a["theta"], a["q"], np.kron(np.eye(4), sim.k_leg), sim.dt)
    eta_v = eta(a["t"], motor_p, link_p, window)
    q_amp = amplitude(a["q"][half] - a["q"][half].mean(axis=0))
    th_amp = amplitude(a["theta"][half] - a["theta"][half].mean(axis=0))
    fired = np.array(a["state"]) == 2
    starts = np.nonzero(fired[1:] & ~fired[:-1])[0] + 1
    xd_amp = amplitude(a["xd_b"][half]) if half.any() else 0.0
    at_fire = np.abs(a["xd_b"][starts]) / max(xd_amp, 1e-12) if len(starts) else np.zeros(0)
    amp = float(amplitude(disp[half])) if half.any() else 0.0
    hyst = hysteresis(((a["x"] - sim.analysis.x_eq) * sim.scale)[half], sv)
    work = float(np.trapezoid(motor_p[half], a["t"][half])) if half.any() else 0.0
    valid, reason = validity(float(a["t"][half][-1] - a["t"][half][0]) if half.sum() > 1 else 0.0,
                             pk[0] if pk else None, amp, DISPLACEMENT_FLOOR,
                             firings=int(len(starts)) if controller_on else None,
                             predicted_hz=lin.frequency_hz, what="displacement along the mode [m]")
    if "periods" in reason:
        f_ref = min(f for f in (pk[0] if pk else None, lin.frequency_hz) if f)
        reason += f" (the second half of the run is analysed: run at least {2 * MIN_PERIODS / f_ref:.2g} s)"
    return {
        "valid": valid, "reason": reason,
        "mode": mode_index, "posture": posture, "profile": profile, "velocity_limit": velocity_limit,
        "controller": controller_on, "seconds": seconds,
        "frequency_hz": pk[0] if pk else None, "secondary_frequency_hz": pk[1] if len(pk) > 1 else None,
        "predicted_frequency_hz": lin.frequency_hz,
        "amplitude": amp, "amplitude_first_second": float(amplitude(disp[a["t"] < 1.0])),
        "eta": eta_v, "injection": injection, "projection": proj.projection,
        "projection_fallback": proj.fallback or None, "theta_hat": table["theta_hat"],
        "hysteresis": hyst["hysteresis"], "hysteresis_detail": hyst,
        "motor_work_per_second_j": (work / max(float(a["t"][half][-1] - a["t"][half][0]), 1e-9)
                                    if half.sum() > 1 else None),
        "amplification": {n: (float(q_amp[i] / th_amp[i]) if th_amp[i] > 1e-6 else None)
                          for i, n in enumerate(sim.robot.joint_names)},
        "tau_eq": ctl.params.tau_eq, "tau_offset": ctl.tau_offset, "kick_cycles": ctl.kick_cycles,
        "firings": int(len(starts)),
        "xd_b_at_firing_over_amplitude_median": float(np.median(at_fire)) if len(at_fire) else None,
        "realtime_factor": seconds / wall,
        "_log": a, "_displacement": disp,
    }


def step(robot: Robot, mode_index: int, excite_seconds: float = 3.0, step_seconds: float = 8.0, profile: str = "sim",
         params: dict | None = None, settle: float = 1.0, keep_log: bool = False, sim_options: dict | None = None,
         gait: bool = False, controller_cfg: dict | None = None) -> dict:
    """Stepping posture, free feet on a friction plane: excite the mode, then stepping on for
    step_seconds; forward velocity = trunk x displacement over the stepping time. The stepping
    part's log (t, x, xd_b, tau_z, state; q too with keep_log) is "_log". gait: also what the
    gait costs over the stepping time (record "gait": gait_metrics). sim_options: more
    Simulation keywords (a perturbed plant, friction, delay)."""
    table = table_values(controller_cfg or config.load("controller"), profile, mode_index, stepping=True)
    table.update(params or {})
    sim, proj, ctl = setup_run(robot, config.load("modes"), "stepping", mode_index, "free", profile, table,
                               table["velocity_limit"], settle, step=table["step"], sim_options=sim_options)
    wall = time.perf_counter()
    ctl.set(operating_mode="excite")
    sim.run(ctl, proj, excite_seconds, record=())
    x0 = sim.pose()
    ctl.set(operating_mode="step")
    fields = (("t", "x", "xd_b", "tau_z", "state") + (("q",) if keep_log or gait else ())
              + (("theta", "contact") if gait else ()))
    log = sim.run(ctl, proj, step_seconds, record=fields)
    wall = time.perf_counter() - wall
    a = log.arrays()
    x1 = sim.pose()
    f, p = spectrum(a["t"], a["xd_b"])
    pk = peaks(f, p, n=2, f_min=0.3)
    stood = upright(a["x"])
    fired = np.asarray(a["state"]) == 2
    firings = int(np.count_nonzero(fired[1:] & ~fired[:-1]))
    valid, reason = validity(float(a["t"][-1] - a["t"][0]) if len(a["t"]) > 1 else 0.0, pk[0] if pk else None,
                             float(amplitude(a["xd_b"])) if len(a["t"]) else 0.0, XD_B_FLOOR, firings=firings,
                             predicted_hz=proj_frequency(sim, mode_index), what="xd_b [m/s]")
    return {"valid": valid, "reason": reason, "firings": firings, "_log": a,
            "mode": mode_index, "profile": profile, "params": {k: (list(v) if isinstance(v, tuple) else v)
                                                         for k, v in table.items()},
            "forward_velocity_mps": float((x1[0] - x0[0]) / step_seconds),
            "lateral_drift_mps": float((x1[1] - x0[1]) / step_seconds),
            "gait_frequency_peaks_hz": pk, "upright": stood, "min_height_m": float(a["x"][:, 2].min()),
            "realtime_factor": (excite_seconds + step_seconds) / wall,
            **({"gait": gait_metrics(sim, a, float(x1[0] - x0[0]), step_seconds)} if gait else {})}


def gait_metrics(sim, a: dict, distance_m: float, seconds: float) -> dict:
    """Cost of transport (positive motor work at the motors, joint by joint, over m g
    distance; m the whole simulated robot), eta over the whole cycles of xd_b, duty factor
    per foot (normal force above analysis.gait.CONTACT_FORCE), stride frequency and length."""
    import mujoco

    from ..analysis import gait as g

    k_full = np.kron(np.eye(4), sim.k_leg)
    th, q, t = a["theta"], a["q"], a["t"]
    dth = np.diff(th, axis=0)
    joint_p = np.vstack([dth * ((0.5 * (th[:-1] + th[1:]) - q[:-1]) @ k_full.T) / sim.dt, np.zeros((1, N_JOINTS))])
    work = g.positive_work(t, joint_p)
    mass = float(mujoco.mj_getTotalmass(sim.model))
    motor_p, link_p = sea_work_rates(th, q, k_full, sim.dt)
    eta_v = eta(t, motor_p, link_p, whole_cycles(t, a["xd_b"]))
    c = g.contacts(a["contact"])
    return {"cost_of_transport": g.cost_of_transport(work, mass, sim.plant.gravity, distance_m),
            "positive_motor_work_j": work, "mass_kg": mass, "distance_m": distance_m,
            "mean_positive_power_w": work / seconds, "eta": eta_v,
            "duty_factor": dict(zip(("fr", "fl", "hr", "hl"), g.duty_factor(c), strict=True)),
            **g.stride(t, c, distance_m / seconds)}


def proj_frequency(sim, mode_index: int) -> float:
    """The mode's linear frequency at the simulation's posture."""
    return float(sim.analysis.modes[mode_index - 1].frequency_hz)


# ---- posture grid search (docs/method.md section 7) ------------------------------------------------

GRID = [(i, j, k, m) for i in (0, 1) for j in (0, 1) for k in (0, 1) for m in (0, 1)]


def grid_posture(robot: Robot, i: int, j: int, k: int, m: int) -> tuple[str, Robot]:
    """hip_F = 0.4 + 0.1 i, knee_F = -0.4 - 0.1 j, hip_H = 0.4 - 0.1 k, knee_H = -0.4 + 0.1 m, shoulders
    as standing; returns the posture's name and a Robot that knows it."""
    import dataclasses

    name = f"grid_{i}{j}{k}{m}"
    s = robot.theta0("standing")
    front = [s[0], 0.4 + 0.1 * i, -0.4 - 0.1 * j]
    hind = [s[6], 0.4 - 0.1 * k, -0.4 + 0.1 * m]
    theta0 = np.array(front + front + hind + hind, dtype=float)
    return name, dataclasses.replace(robot, postures={**robot.postures, name: theta0})


def roam(robot: Robot, ijkl: tuple, mode_index: int, seconds: float = 40.0, profile: str = "sim",
         settle: float = 1.0) -> dict:
    """One grid cell: bang-bang excitation only (no steps), free feet, `seconds` long; the trunk's
    displacement in the xy-plane scores the posture."""
    from ..modes.linear import analyse, modes_file_entry

    name, rob = grid_posture(robot, *ijkl)
    analysis = analyse(rob, name)
    # the cell's modes checked as a modes file's posture section, then filed under its own name
    checked = config.from_data("modes", {"source": "computed", "description": f"linear modes of {name}",
                                         "postures": {"standing": modes_file_entry(analysis)}},
                               f"the grid cell {name}'s modes")
    modes_cfg = dataclasses.replace(checked, postures=config.Entries({name: checked.postures["standing"]}))
    table = table_values(config.load("controller"), profile, mode_index, stepping=False)
    velocity_limit = FAST_MODE_VELOCITY.get(mode_index, table["velocity_limit"])
    sim, proj, ctl = setup_run(rob, modes_cfg, name, mode_index, "free", profile, table, velocity_limit, settle)
    ctl.set(operating_mode="excite")
    x0 = sim.pose()
    wall = time.perf_counter()
    log = sim.run(ctl, proj, seconds, record=("x",))
    wall = time.perf_counter() - wall
    x = np.array(log.x)
    x1 = sim.pose()
    dx, dy = float(x1[0] - x0[0]), float(x1[1] - x0[1])
    return {"posture": name, "ijkl": list(ijkl), "mode": mode_index, "seconds": seconds, "dx_m": dx, "dy_m": dy,
            "distance_m": float(np.hypot(dx, dy)), "path_m": float(np.sum(np.hypot(*np.diff(x[:, :2], axis=0).T))),
            "forward": dx >= FORWARD_MIN_SPEED * seconds,
            "upright": upright(x),
            "frequency_hz": analysis.modes[mode_index - 1].frequency_hz, "realtime_factor": seconds / wall}


def _roam_cell(args):
    from ..robot import default

    ijkl, mode_index, seconds, profile = args
    return roam(default(), ijkl, mode_index, seconds, profile)


def grid(modes=(1, 2, 3, 4, 5, 6), seconds: float = 40.0, workers: int = 2, profile: str = "sim",
         progress=None, done_cells=(), on_cell=None) -> dict:
    """Every grid posture x mode; cells run in `workers` processes. progress(done, total) is
    called and on_cell(cell) gets each finished cell; `done_cells` (from an interrupted run
    with the same seconds and profile) are kept and not run again. Ctrl-C stops after the
    cells in progress: the record then has complete False and the cells that finished."""
    from ..jobs import run_jobs

    kept = {(tuple(c["ijkl"]), c["mode"]): c for c in done_cells if c["mode"] in modes}
    cells = [(ijkl, m, seconds, profile) for ijkl in GRID for m in modes if (ijkl, m) not in kept]
    out = list(kept.values())
    total = len(cells) + len(out)
    wall = time.perf_counter()

    def got(_cell, r):
        out.append(r)
        if on_cell is not None:
            on_cell(r)
        if progress is not None:
            progress(len(out), total)

    complete = run_jobs(_roam_cell, cells, workers, got, label="cell") if cells else True
    wall = time.perf_counter() - wall
    out.sort(key=lambda r: (r["ijkl"], r["mode"]))
    return {"modes": list(modes), "seconds": seconds, "profile": profile, "workers": workers, "wall_s": wall,
            "complete": complete, "cells": out, **forward_postures(out, modes, seconds)}


def forward_postures(cells: list, modes, seconds: float) -> dict:
    """The postures that moved forward (at least FORWARD_MIN_SPEED on average, upright) in every
    mode run; `all_modes` says whether those were all six (otherwise the claim is only about
    the modes run)."""
    min_dx = FORWARD_MIN_SPEED * seconds
    by_posture: dict = {}
    for c in cells:
        by_posture.setdefault(c["posture"], {})[c["mode"]] = c
    winners = [name for name, got in sorted(by_posture.items())
               if set(got) >= set(modes) and all(got[m]["upright"] and got[m]["dx_m"] >= min_dx for m in modes)]
    return {"forward_in_all_modes": winners, "forward_min_dx_m": min_dx,
            "all_modes": sorted(modes) == [1, 2, 3, 4, 5, 6]}
