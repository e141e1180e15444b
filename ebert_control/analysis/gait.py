"""What a gait costs: cost of transport, duty factor, stride frequency and length.

Pure functions on sampled trajectories (numpy only), used by ebert-sim step and testable on
constructed signals with known answers.
"""
from __future__ import annotations

import numpy as np

CONTACT_FORCE = 1.0      # N: a foot carrying more than this normal force is on the ground


def positive_work(t: np.ndarray, joint_power: np.ndarray) -> float:
    """Positive mechanical work of the motors (J): each joint's power clipped at zero (a motor
    cannot take back what another gives), summed over joints, integrated over t (rectangle
    rule: power[i] holds over [t[i], t[i + 1]])."""
    p = np.maximum(np.asarray(joint_power, dtype=float), 0.0)
    if p.ndim == 1:
        p = p[:, None]
    dt = np.diff(np.asarray(t, dtype=float))
    return float(np.sum(p[:-1].sum(axis=1) * dt))


def cost_of_transport(work_j: float, mass_kg: float, gravity: float, distance_m: float) -> float | None:
    """Positive motor work / (m g distance); None when the robot did not move forward."""
    if distance_m <= 0.0:
        return None
    return float(work_j / (mass_kg * gravity * distance_m))


def contacts(force: np.ndarray, threshold: float = CONTACT_FORCE) -> np.ndarray:
    """(n, feet) normal forces -> (n, feet) bool, on the ground."""
    return np.asarray(force, dtype=float) > threshold


def duty_factor(contact: np.ndarray) -> list[float]:
    """Per foot, the share of samples on the ground."""
    c = np.asarray(contact, dtype=bool)
    return [float(v) for v in c.mean(axis=0)]


MIN_FLIGHT = 0.02        # s: an air phase shorter than this is a bounce of the stance, not a step


def touchdowns(t: np.ndarray, contact_one_foot: np.ndarray, min_flight: float = MIN_FLIGHT) -> np.ndarray:
    """Times at which one foot comes down after at least min_flight seconds in the air."""
    t = np.asarray(t, dtype=float)
    c = np.asarray(contact_one_foot, dtype=bool)
    lift = np.nonzero(c[:-1] & ~c[1:])[0] + 1          # first sample in the air
    down = np.nonzero(~c[:-1] & c[1:])[0] + 1          # first sample on the ground
    out = []
    for d in down:
        before = lift[lift < d]
        start = t[before[-1]] if len(before) else (t[0] if not c[0] else None)
        if start is not None and t[d] - start >= min_flight:
            out.append(t[d])
    return np.array(out)


def stride(t: np.ndarray, contact: np.ndarray, forward_velocity: float) -> dict:
    """Stride frequency (Hz: the inverse of the median time between a foot's touchdowns, the
    median over the feet that stepped at least twice) and stride length (m: forward velocity
    over the stride frequency; negative when walking backwards). None where no foot touched
    down twice."""
    periods = []
    per_foot = []
    for k in range(np.asarray(contact).shape[1]):
        td = touchdowns(t, np.asarray(contact)[:, k])
        per_foot.append(int(len(td)))
        if len(td) >= 2:
            periods.append(float(np.median(np.diff(td))))
    if not periods:
        return {"stride_frequency_hz": None, "stride_length_m": None, "touchdowns": per_foot}
    f = 1.0 / float(np.median(periods))
    return {"stride_frequency_hz": f, "stride_length_m": float(forward_velocity / f), "touchdowns": per_foot}
