"""The drive interface both transports implement, and what one exchange returns."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..robot import N_JOINTS
from .cia402 import State


class DriveError(RuntimeError):
    """A drive or bus problem that forces the safe state; `cause` says what and where."""

    def __init__(self, cause: str):
        super().__init__(cause)
        self.cause = cause


@dataclass
class Feedback:
    """Drive feedback of one cycle, canonical joint order."""

    theta: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    thetad: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    statusword: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS, dtype=np.int64))
    error_code: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS, dtype=np.int64))
    fresh: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS, dtype=bool))
    lost_frames: int = 0          # cyclic feedback frames that did not arrive this cycle


class DriveInterface:
    """CiA 402 drives behind a transport. Canonical joint order everywhere."""

    n: int = N_JOINTS

    def configure(self) -> None:
        """Find the drives, check their identity and PDO mapping, set CSP mode; drives stay disabled."""
        raise NotImplementedError

    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        """One cyclic exchange: send targets (rad) and controlwords, return the feedback."""
        raise NotImplementedError

    def states(self) -> list[State]:
        raise NotImplementedError

    def faults(self) -> list[str]:
        """Causes of drive or bus faults seen since the last call (emergencies, timeouts, bus errors)."""
        return []

    def close(self) -> None:
        pass
