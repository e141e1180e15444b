"""The controller's state machine and parameters (no ROS): operating modes HOLD, EXCITE,
STEP, RAMP, STOP on top of the switching and stepping laws, with validated parameters.

Parameters come from config/controller.yaml: the excitation table for EXCITE and RAMP, the
locomotion table for STEP, per profile (sim / hardware) and mode. Every change goes
through `set()`, which refuses an unknown name, a wrong type, an unsafe value or a posture
and mode the modes file has no w for, with the reason, and never leaves the controller
half-updated.

Time: every rate (velocity_limit, stop_rate) and clock (ramp, kick, tau_eq settling) is in
seconds of the clock given to update(now=...), whatever the call rate; without `now` each
call advances `dt`. A gap between calls counts for at most MAX_STEP seconds.

Invariants (tested): the output moves at most rate x elapsed seconds per call; STOP ends in
HOLD once the output is at theta0; entering EXCITE / STEP / RAMP from rest, or changing the
mode or posture while moving, starts with a kick along +w (after the settle period when
tau_eq is measured) that lasts at least until the push has reached theta_hat at the
velocity limit, also when eps_tau is 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Any

import numpy as np

from .. import params
from ..schema import ConfigError
from .injection import TurningPointDirection
from .laws import SteppingLaw, SwitchingLaw, SwitchState, rate_limit, step_matrix


class OperatingMode(IntEnum):  # values equal ebert_msgs/ControllerState constants
    HOLD = 0
    EXCITE = 1
    STEP = 2
    RAMP = 3
    STOP = 4


OP_NAMES = {m.name.lower(): m for m in OperatingMode}
MOVING = (OperatingMode.EXCITE, OperatingMode.STEP, OperatingMode.RAMP)
MAX_STEP = 0.1          # s: the longest time one update() call is allowed to count


@dataclass(frozen=True)
class Params:
    operating_mode: str = "hold"
    mode: int = 3
    posture: str = "standing"
    profile: str = "sim"
    theta_hat: float = 0.05          # rad
    eps_tau: float = 0.05            # N m
    velocity_limit: float = 1.0      # rad/s
    step: tuple[float, ...] = (0.0,) * 8  # [FR, FL, HR, HL] x [hip, knee], rad
    ramp_time: float = 4.0           # s
    stop_rate: float = 0.5           # rad/s
    input_timeout: float = 0.02      # s
    tau_eq: str = "model"            # model | measured: tau_z's offset averaged at rest before the kick
    tau_eq_settle: float = 0.5       # s averaged (tau_eq measured)
    injection: str = "linear"        # linear: push along w; nnm: along the mode's direction at its energy


_KINDS = {"double": float, "integer": int, "string": str, "bool": bool, "double array": tuple}


def validate(name: str, value: Any) -> Any:
    """Normalised value, or raise ValueError naming the parameter and the reason; the range
    or choices are the controller node's parameter spec (params.py)."""
    if name not in Params.__dataclass_fields__:
        raise ValueError(f"unknown parameter {name!r}")
    p = params.NODES["controller"][name]
    kind = _KINDS[p.type]
    try:
        if kind is float and not isinstance(value, bool):
            value = float(value)
        elif kind is int and not isinstance(value, bool) and float(value) == int(value):
            value = int(value)
        elif kind is tuple:
            value = tuple(float(v) for v in value)
        elif not isinstance(value, kind) or isinstance(value, bool):
            raise TypeError
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {kind.__name__}, got {value!r}") from None
    try:
        checked = p.check(list(value) if kind is tuple else value, "controller", strict=False)
    except ConfigError as exc:
        raise ValueError(f"{exc.key or name}: {exc.reason}") from None
    return tuple(checked) if kind is tuple else checked


def deadman_refusal(changes: dict, current: Params, at_rest: bool) -> str | None:
    """Why a change (validated values) needs the deadman, naming the first parameter of it that
    moves a joint (the spec's `moves`, params.py), or None when none does. at_rest: the
    controller holds with the output at theta0 (`Controller.at_rest`)."""
    for name, value in changes.items():
        p = params.NODES["controller"].get(name)
        m = p.moves if p is not None else None
        if m is None or not m.applies(value, getattr(current, name, None), at_rest):
            continue
        if m.to:
            return f"{name}: {value} moves the joints"
        if m.at_rest:
            return f"{name}: a change to {value!r} moves the joints ({m.what})"
        return f"{name}: a change while the controller is not at rest moves the joints ({m.what})"
    return None


def table_values(controller_cfg: Any, profile: str, mode_index: int, stepping: bool) -> dict:
    """The published parameter set for a profile, mode and excitation/locomotion."""
    prof = controller_cfg.profiles[profile]
    if stepping:
        row = prof.locomotion.get(mode_index)
        if row is None:
            raise ValueError(f"profile {profile} has no locomotion parameters for mode {mode_index}")
        return {"theta_hat": row.theta_hat, "eps_tau": row.eps_tau, "velocity_limit": row.velocity_limit,
                "step": tuple(v for pair in row.step for v in pair)}
    row = prof.excitation[mode_index]
    return {"theta_hat": row.theta_hat, "eps_tau": row.eps_tau, "velocity_limit": row.velocity_limit}


@dataclass(slots=True)
class Output:
    """One cycle's result. theta and s_feet are the controller's own arrays: read, never modify."""
    theta: np.ndarray
    theta_z: float
    s_feet: np.ndarray
    switch_state: SwitchState
    theta_hat_now: float
    hold_reason: str = ""
    settling: bool = False        # measuring tau_eq at theta0 before the kick


@dataclass
class Controller:
    """One instance per robot; call update() once per control cycle."""

    modes: dict                   # posture -> {mode: w (12,)}
    theta0: dict                  # posture -> (12,)
    params: Params = field(default_factory=Params)
    dt: float = 0.001             # s a call counts when update() is given no clock
    injection_tables: dict = field(default_factory=dict)   # posture -> {mode: InjectionTable} (injection nnm)

    def __post_init__(self) -> None:
        self._check_modes(self.params)
        self._out = self.theta0[self.params.posture].copy()
        self._held: np.ndarray | None = None       # the target the output has reached,
        self._held_rate: float | None = None       # and at which rate
        self._ramp_t = 0.0
        self._kick_t = 0.0
        self._now: float | None = None            # the clock of the last update(now=...)
        self.tau_offset = 0.0                     # subtracted from tau_z (tau_eq measured)
        self._offsets: dict = {}                  # (posture, mode) -> measured offset
        self._settle_t = self._settle_sum = 0.0
        self._settle_n = 0
        self.settling = False
        self.kick_cycles = 0                      # update() calls spent in the kick, all kicks
        self._rebuild_laws(kick=False)

    def _check_modes(self, p: Params) -> None:
        w = self.modes.get(p.posture, {}).get(p.mode)
        if w is None:
            raise ValueError(f"posture: the modes file has no w for mode {p.mode} at posture {p.posture!r}")
        if p.injection == "nnm" and p.mode not in self.injection_tables.get(p.posture, {}):
            raise ValueError(f"injection: the modes file has no nnm table for mode {p.mode} at posture "
                             f"{p.posture!r} (run ebert-modes nnm)")

    # ---- parameters ---------------------------------------------------------------------
    def set(self, **changes: Any) -> Params:
        """Validate and apply parameter changes atomically; raises ValueError with the reason."""
        clean = {k: validate(k, v) for k, v in changes.items()}
        new = replace(self.params, **clean)
        if OP_NAMES[new.operating_mode] is OperatingMode.STEP and new.posture != "stepping":
            raise ValueError("operating_mode: step needs posture 'stepping'")
        self._check_modes(new)                     # before anything is replaced
        old = self.params
        self.params = new
        was, now = OP_NAMES[old.operating_mode] in MOVING, OP_NAMES[new.operating_mode] in MOVING
        retarget = new.mode != old.mode or new.posture != old.posture
        if new.operating_mode != old.operating_mode or retarget:
            if new.operating_mode != old.operating_mode:
                self._ramp_t = 0.0
            # from rest, or onto another mode / posture while moving: a fresh start with a kick
            self._rebuild_laws(kick=now and (not was or retarget))
        else:
            self.switching.eps_tau = new.eps_tau
            self.stepping.eps_tau = new.eps_tau
            self.stepping.matrix = step_matrix(new.step)
            self._targets.clear()                # the step vectors changed
            if new.tau_eq != old.tau_eq and new.tau_eq == "model":
                self.tau_offset = 0.0
            if new.injection != old.injection:
                self._set_injection()
        return new

    @property
    def op(self) -> OperatingMode:
        return OP_NAMES[self.params.operating_mode]

    @property
    def at_rest(self) -> bool:
        """HOLD with the output at theta0: nothing moves until a parameter change asks for it."""
        return self.op is OperatingMode.HOLD and self._out.tolist() == self.theta0[self.params.posture].tolist()

    def _rebuild_laws(self, kick: bool) -> None:
        p = self.params
        self.w = np.asarray(self.modes[p.posture][p.mode], dtype=float)
        self.w_unit = self.w / np.linalg.norm(self.w)
        # (theta_z, step, push) -> theta0 + push theta_z + step, this mode and posture
        self._targets: dict[tuple[float, int | None, int], np.ndarray] = {}
        self.switching = SwitchingLaw(p.eps_tau, p.theta_hat)
        self.stepping = SteppingLaw(p.mode, p.eps_tau, p.step)
        self._set_injection()
        self._kick_t = 0.0
        self.settling = False
        if p.tau_eq == "model":
            self.tau_offset = 0.0
        else:
            self.tau_offset = self._offsets.get((p.posture, p.mode), 0.0)
        if kick:
            if p.tau_eq == "measured":
                self.settling = True             # the kick follows the settle period
                self._settle_t = self._settle_sum = 0.0
                self._settle_n = 0
            else:
                self.switching.kick()

    def _set_injection(self) -> None:
        p = self.params
        self._table = self.injection_tables[p.posture][p.mode] if p.injection == "nnm" else None
        # the half-cycle's energy and the push's direction at it (injection nnm)
        self._turning = TurningPointDirection(self._table) if self._table is not None else None
        self._push = self.w_unit      # the push's direction in force
        self._push_id = 0
        self.injection_amplitude = 0.0    # |tau_z| the last nnm push was looked up at

    # ---- the cycle ----------------------------------------------------------------------------
    def _elapsed(self, now: float | None) -> float:
        if now is None:
            return self.dt
        last, self._now = self._now, now
        if last is None:
            return 0.0
        return min(max(now - last, 0.0), MAX_STEP)

    def _moving(self, op: OperatingMode, p: Params, theta0: np.ndarray, theta_hat: float, tau_z: float, xd_b: float,
                dt: float) -> tuple[np.ndarray, float, float]:
        """EXCITE / RAMP / STEP: (target, rate, theta_z)."""
        kick_done = True
        if self.switching.state is SwitchState.KICK:
            # the kick lasts until the push has had time to reach theta_hat at the velocity limit
            kick_done = self._kick_t * p.velocity_limit >= theta_hat * (1 - 1e-9)
            self._kick_t += dt
        before = self.switching.state
        theta_z = self.switching.update(tau_z, xd_b, kick_done)
        state = self.switching.state
        if state is SwitchState.KICK:
            self.kick_cycles += 1
        elif self._turning is not None:
            # the energy of this half-cycle: its extreme tau_z on the armed side, up to the turning point
            turning = self._turning
            if turning.update(before, state, self.switching.side, tau_z):
                self.injection_amplitude = turning.amplitude
                self._push = turning.direction
                self._push_id += 1
            elif state is SwitchState.DISARMED:
                self._push = self.w_unit
        step = None
        if op is OperatingMode.STEP:
            self.stepping.update(tau_z)
            step = self.stepping.theta_step()
        # compose(), with ||w|| taken once; theta_z takes three values while exciting
        # (0, +-theta_hat) and the step three (none yet, b, !b), so their targets are
        # kept (a ramp's are made anew); the step arrays live as long as the law
        push = self._push if theta_z != 0.0 and self._table is not None else self.w_unit
        key = (theta_z, None if step is None else id(step), self._push_id if push is not self.w_unit else 0)
        target = self._targets.get(key)
        if target is None:
            if len(self._targets) > 16:
                self._targets.clear()
            target = theta0 + push * theta_z
            if step is not None:
                target = target + step
            self._targets[key] = target
        return target, p.velocity_limit, theta_z

    def update(self, tau_z: float, xd_b: float, stale: bool = False, now: float | None = None) -> Output:
        """One control cycle. now: the clock in seconds (None: `dt` after the last call)."""
        dt = self._elapsed(now)
        p = self.params
        theta0 = self.theta0[p.posture]
        op = self.op
        reason = ""
        theta_hat = p.theta_hat
        if op is OperatingMode.RAMP:
            self._ramp_t += dt
            theta_hat = p.theta_hat * min(1.0, self._ramp_t / p.ramp_time) if p.ramp_time > 0 else p.theta_hat
        self.switching.theta_hat = theta_hat
        theta_z = 0.0
        tau_z = tau_z - self.tau_offset
        if stale or not (math.isfinite(tau_z) and math.isfinite(xd_b)):
            reason = "input stale" if stale else "input not finite"
            target, rate = theta0, p.stop_rate
            if self.switching.state is not SwitchState.KICK:   # a pending kick waits for fresh input
                self.switching.reset()
        else:
            if op in MOVING and self.settling:
                # tau_eq measured: hold theta0 and average tau_z (once standing there), then kick
                if self._settle_n and self._settle_t >= p.tau_eq_settle - 1e-9:
                    self.tau_offset += self._settle_sum / self._settle_n
                    tau_z -= self._settle_sum / self._settle_n
                    self._offsets[(p.posture, p.mode)] = self.tau_offset
                    self.settling = False
                    self.switching.kick()
                elif self._out.tolist() == theta0.tolist():
                    self._settle_t += dt
                    self._settle_sum += tau_z
                    self._settle_n += 1
            if op not in MOVING:
                target, rate = theta0, p.stop_rate
            elif self.settling:
                target, rate = theta0, p.velocity_limit
            else:
                target, rate, theta_z = self._moving(op, p, theta0, theta_hat, tau_z, xd_b, dt)
        # once the output has reached a target it stays there while the target is the same
        # array (kept above): most excitation cycles, no numpy call
        if not (target is self._held and rate == self._held_rate):
            out = rate_limit(target, self._out, rate, dt)
            self._held, self._held_rate = (target, rate) if out.tolist() == target.tolist() else (None, None)
            self._out = out
        if op is OperatingMode.STOP and self._held is target and target is theta0:
            self.params = replace(p, operating_mode="hold")       # STOP ends in HOLD at theta0
        # no copies: rate_limit returns a new array each cycle and s_feet is replaced, not modified
        return Output(self._out, theta_z, self.stepping.s_feet, self.switching.state, theta_hat, reason,
                      self.settling and op in MOVING)
