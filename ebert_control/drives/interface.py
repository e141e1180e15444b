"""The drive interface every transport implements, and what one exchange returns.

A transport is one entry of the transport table (drives/transports.py): a DriveInterface
subclass registered by name under the entry-point group `ebert_control.transports` that
builds itself from bridge.yaml's settings (`from_settings`).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any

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


class DriveInterface(abc.ABC):
    """CiA 402 drives behind a transport. Canonical joint order everywhere."""

    n: int = N_JOINTS
    # where this transport's sensor board answers when not at bridge.yaml's sensor_board.port
    # (an emulated board on a pseudo-terminal); None: the configured port
    board_port: str | None = None

    @classmethod
    def from_settings(cls, settings: dict, robot: Any = None, **options: Any) -> DriveInterface:
        """The transport from bridge.yaml's settings (its buses opened, its drives not yet
        configured); `options` are the transport's own (a loopback's plant and clock)."""
        raise NotImplementedError(f"{cls.__name__} is not built from settings")

    @abc.abstractmethod
    def configure(self) -> None:
        """Find the drives, check their identity and PDO mapping, set CSP mode; drives stay disabled."""

    @abc.abstractmethod
    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        """One cyclic exchange: send targets (rad) and controlwords, return the feedback."""

    @abc.abstractmethod
    def states(self) -> list[State]:
        """Every drive's CiA 402 state as last reported."""

    @abc.abstractmethod
    def faults(self) -> list[str]:
        """Causes of drive or bus faults seen since the last call (emergencies, timeouts, bus errors)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Let the buses go (the drives are disabled first by the bridge)."""
