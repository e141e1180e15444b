"""Driving at a commanded speed in simulation: the whole chain (gait selector, controller core,
the bridge's limiter, MuJoCo plant with free feet) in the stepping posture.

The selector runs every `SELECT_DT` seconds (10 Hz, as a gait node beside the 1 kHz controller
would); between its calls the controller runs on its own. Its command is applied with
Controller.set: the mode changes only when the selector says, and the selector changes it only
once the controller reports HOLD. The projector (tau_z and xd_b along the mode) follows the
controller's mode.

A run's achieved speed is the trunk's x displacement over the last `window_s` seconds of its
segment, divided by window_s; upright is experiments.upright over the whole run.
"""
from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

from .. import config
from ..control.controller import Controller, OperatingMode, Params
from ..control.gait_selector import Selector
from ..estimation.projection import projector_from_modes
from ..robot import Robot
from .experiments import upright
from .simulator import Simulation

SELECT_DT = 0.1           # s between two selector updates
WINDOW_S = 10.0           # s: the achieved speed is averaged over the last WINDOW_S of a segment


class Chain:
    """Selector + controller + simulation, advanced in SELECT_DT chunks."""

    def __init__(self, robot: Robot, selector: Selector, settle: float = 1.0):
        common = config.load("controller").common
        modes_cfg = config.load("modes")
        self.sim = Simulation(robot, "stepping", feet="free")
        self.sim.settle(settle)
        self.proj = {m: projector_from_modes(modes_cfg, "stepping", m, robot) for m in selector.maps}
        w = {p: {m: e.w for m, e in s.modes.items()} for p, s in modes_cfg.postures.items()}
        first = min(selector.maps)
        mm = selector.maps[first]
        params = Params(mode=first, posture="stepping", profile="sim", theta_hat=mm.front[0].theta_hat,
                        eps_tau=mm.eps_tau, velocity_limit=mm.velocity_limit, tau_eq=common.tau_eq,
                        tau_eq_settle=common.tau_eq_settle, ramp_time=common.ramp_time,
                        stop_rate=common.stop_rate)
        self.ctl = Controller(w, {p: robot.theta0(p) for p in modes_cfg.postures}, params, self.sim.dt)
        self.selector = selector
        self.limiter = self.sim.limiter()
        self.t = 0.0
        self.trace = {"t": [], "x": [], "y": [], "commanded": [], "mode": [], "phase": [], "expected": []}

    def _apply(self, cmd) -> None:
        p = self.ctl.params
        changes = {}
        if cmd.mode != p.mode:
            changes["mode"] = cmd.mode
        for name in ("theta_hat", "eps_tau", "velocity_limit"):
            if getattr(cmd, name) != getattr(p, name) and (name != "theta_hat" or cmd.theta_hat > 0):
                changes[name] = getattr(cmd, name)
        if tuple(cmd.step) != tuple(p.step):
            changes["step"] = tuple(cmd.step)
        # STOP ends in HOLD by itself: the selector's "hold" after a stop is that same state
        op = cmd.operating_mode
        if op != p.operating_mode and not (op == "hold" and p.operating_mode == "stop"):
            changes["operating_mode"] = op
        if changes:
            self.ctl.set(**changes)

    def run(self, commanded_mps: float, seconds: float) -> None:
        n = int(round(seconds / SELECT_DT))
        for _ in range(n):
            cmd = self.selector.update(commanded_mps, self.ctl.op is OperatingMode.HOLD, self.t)
            self._apply(cmd)
            self.sim.run(self.ctl, self.proj[self.ctl.params.mode], SELECT_DT, record=(), limiter=self.limiter)
            self.t += SELECT_DT
            pose = self.sim.pose()
            tr = self.trace
            tr["t"].append(self.t)
            tr["x"].append(pose.copy())
            tr["commanded"].append(commanded_mps)
            tr["mode"].append(cmd.mode)
            tr["phase"].append(cmd.phase)
            tr["expected"].append(cmd.expected_mps)


def segment_record(chain: Chain, start: int, commanded: float, window_s: float) -> dict:
    """The record of the trace rows from `start` on (one commanded speed)."""
    tr = chain.trace
    x = np.array(tr["x"][start:])
    t = np.array(tr["t"][start:])
    k = max(0, len(t) - int(round(window_s / SELECT_DT)) - 1)
    span = t[-1] - t[k]
    modes = tr["mode"][start:]
    phases = tr["phase"][start:]
    last = chain.selector._cmd
    achieved = float((x[-1, 0] - x[k, 0]) / span) if span > 0 else 0.0
    return {"commanded_mps": commanded, "achieved_mps": achieved,
            "error": (achieved - commanded) / commanded if commanded > 0 else None,
            "lateral_mps": float((x[-1, 1] - x[k, 1]) / span) if span > 0 else 0.0,
            "mode": int(modes[-1]), "modes_used": sorted(set(int(m) for m in modes)),
            "mode_changes": int(sum(1 for a, b in itertools.pairwise(modes) if a != b)),
            "phase_at_end": phases[-1], "expected_mps": float(last.expected_mps), "saturated": bool(last.saturated),
            "theta_hat": float(last.theta_hat), "upright": upright(x), "seconds": float(t[-1] - t[0] + SELECT_DT),
            "window_s": float(span)}


def drive(robot: Robot, gaitmap: Any, speeds, seconds: float = 20.0, continuous: bool = False,
          window_s: float = WINDOW_S, selector_kw: dict | None = None) -> dict:
    """Each commanded speed for `seconds`: from rest each (default), or one after another in one
    run (continuous: the speed steps, with the mode changes they need). The selector excites a
    mode from rest for the map's excite_seconds before stepping."""
    from ..control.gait_selector import maps_from_gaitmap

    maps = maps_from_gaitmap(gaitmap)
    # excited from rest for as long as the map's points were, so that a point runs as it was measured
    selector_kw = {"excite_s": gaitmap.source.excite_seconds, **(selector_kw or {})}
    wall = time.perf_counter()
    runs, traces = [], []
    chain = None
    for v in speeds:
        if chain is None or not continuous:
            chain = Chain(robot, Selector(maps, **selector_kw))
            traces.append(chain.trace)
        start = len(chain.trace["t"])
        chain.run(v, seconds)
        runs.append(segment_record(chain, start, v, min(window_s, seconds / 2)))
    fastest = max(maps.values(), key=lambda m: m.v_max)
    return {"runs": runs, "continuous": continuous, "seconds": seconds, "window_s": min(window_s, seconds / 2),
            "fastest_map_mps": fastest.v_max, "fastest_map_mode": fastest.mode,
            "wall_s": time.perf_counter() - wall, "_traces": traces}
