"""The state-switching (bang-bang) excitation law and the stepping law, sample by sample.

Switching (docs/method.md section 3), as an explicit state machine equal to the law
    theta_z = -theta_hat if tau_z < -eps and xd_b < 0;  +theta_hat if tau_z > +eps and xd_b > 0;  else 0
DISARMED: |tau_z| <= eps (near equilibrium). Leaving the band arms the trigger on the side
          sign(tau_z) (the trunk is displaced to the opposite side of the mode).
ARMED:    waits for the direction change of xd_b: once xd_b has the sign of tau_z the trunk
          is at its turning point and coming back -> FIRED.
FIRED:    theta_z = side * theta_hat, pushing in the direction of motion (positive work);
          released when tau_z re-enters the band (-> DISARMED), or back to ARMED if the
          motion reverses again first.
KICK:     entering excitation from rest, one push +theta_hat along w, held until |tau_z|
          leaves the band (from perfect rest the law itself never fires) and the caller says
          the push is done (kick_done: the command has had time to reach theta_hat), so that
          a kick also happens where |tau_z| is outside the band at rest or eps_tau is 0.
"""
from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

import numpy as np

from ..robot import B_STEP_ORDER, LEGS, N_JOINTS, reorder


class SwitchState(IntEnum):
    DISARMED = 0
    ARMED = 1
    FIRED = 2
    KICK = 3


class SwitchingLaw:
    def __init__(self, eps_tau: float, theta_hat: float):
        self.eps_tau = eps_tau
        self.theta_hat = theta_hat
        self.state = SwitchState.DISARMED
        self.side = 0            # +1 / -1: the sign of tau_z when armed
        self.fired_count = 0

    def kick(self) -> None:
        self.state = SwitchState.KICK
        self.side = 1

    def reset(self) -> None:
        self.state, self.side = SwitchState.DISARMED, 0

    def update(self, tau_z: float, xd_b: float, kick_done: bool = True) -> float:
        """theta_z for this sample."""
        eps = self.eps_tau
        outside = abs(tau_z) > eps
        sign = 1 if tau_z > 0 else -1
        s = self.state
        if s is SwitchState.KICK:
            if outside and kick_done:
                self.state = SwitchState.ARMED
                self.side = sign
                s = self.state
            else:
                return self.theta_hat
        if not outside:
            self.state, self.side = SwitchState.DISARMED, 0
            return 0.0
        if s is SwitchState.DISARMED or sign != self.side:
            self.state, self.side = SwitchState.ARMED, sign
        if self.state is SwitchState.ARMED and xd_b * self.side > 0:
            self.state = SwitchState.FIRED
            self.fired_count += 1
        elif self.state is SwitchState.FIRED and xd_b * self.side <= 0:
            self.state = SwitchState.ARMED
        return self.side * self.theta_hat if self.state is SwitchState.FIRED else 0.0


# Foot pairing per mode, written as the published table does: [HL, FL, FR, HR].
B_STEP_METHOD = {1: (0, 0, 1, 1), 6: (0, 0, 1, 1), 2: (0, 1, 1, 0), 5: (0, 1, 1, 0), 3: (1, 0, 1, 0), 4: (1, 1, 1, 1)}


def b_step(mode_index: int) -> np.ndarray:
    """The stepping pattern of a mode in canonical leg order [FR, FL, HR, HL]."""
    if mode_index not in B_STEP_METHOD:
        raise ValueError(f"unknown mode {mode_index} (1..6)")
    return np.array(reorder(B_STEP_METHOD[mode_index], B_STEP_ORDER, LEGS), dtype=bool)


def step_matrix(step: Sequence[float]) -> np.ndarray:
    """4x3 step matrix, rows [FR, FL, HR, HL], columns [shoulder, hip, knee]; shoulders take no step."""
    m = np.zeros((4, 3))
    m[:, 1:] = np.asarray(step, dtype=float).reshape(4, 2)
    return m


class SteppingLaw:
    """s_feet = b_step if tau_z > eps; !b_step if tau_z < -eps; latched otherwise."""

    def __init__(self, mode_index: int, eps_tau: float, step: Sequence[float]):
        self.b = b_step(mode_index)
        self._patterns = (self.b, ~self.b)
        self.eps_tau = eps_tau
        self.s_feet = np.zeros(4, dtype=bool)     # no leg stepped before the first crossing
        self.matrix = step_matrix(step)

    @property
    def matrix(self) -> np.ndarray:
        return self._matrix

    @matrix.setter
    def matrix(self, m: np.ndarray) -> None:
        # s_feet takes three values (none yet, b, !b): their step vectors are made once here
        self._matrix = np.asarray(m, dtype=float)
        self._steps = [(self._matrix * p[:, None]).reshape(N_JOINTS) for p in self._patterns]
        self._step = (self.s_feet[:, None] * self._matrix).reshape(N_JOINTS)

    def update(self, tau_z: float) -> np.ndarray:
        """s_feet (a shared array: never modify it in place)."""
        if tau_z > self.eps_tau:
            self.s_feet, self._step = self._patterns[0], self._steps[0]
        elif tau_z < -self.eps_tau:
            self.s_feet, self._step = self._patterns[1], self._steps[1]
        return self.s_feet

    def theta_step(self) -> np.ndarray:
        return self._step


def compose(theta0: np.ndarray, w: np.ndarray, theta_z: float, theta_step: np.ndarray | None = None) -> np.ndarray:
    """theta = theta0 + (w / ||w||) theta_z + theta_step."""
    out = theta0 + (w / np.linalg.norm(w)) * theta_z
    return out if theta_step is None else out + theta_step


def rate_limit(target: np.ndarray, previous: np.ndarray, v_max: float, dt: float) -> np.ndarray:
    step = v_max * dt
    return np.minimum(np.maximum(target, previous - step), previous + step)   # np.clip is 3x slower on 12 values
