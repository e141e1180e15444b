"""Spring rates from quasi-static sweeps: the drives' torque feedback against the deflection.

A sweep moves one motor at a time slowly (feet on the ground, or the leg held in a jig) while
the others hold; every joint's spring then deflects by d = theta - q (motor position minus
link position) and the drive reports the torque it delivers. Per leg the model is

    tau_shoulder = k_s d_shoulder            + c_s qd_shoulder            + b_s + f_s s(thetad_s)
    tau_hip      = k_hh d_hip + k_hk d_knee  + c_hh qd_hip + c_hk qd_knee + b_h + f_h s(thetad_h)
    tau_knee     = k_hk d_hip + k_kk d_knee  + c_hk qd_hip + c_kk qd_knee + b_k + f_k s(thetad_k)

with a symmetric hip-knee block (the coupling term k_hk is shared: a spring's stiffness matrix
is symmetric), the springs' viscous damping on the link velocities qd (a sweep moves the trunk
too, and a damper loads the drive as the spring does; same symmetric structure), a torque
offset b per drive and a friction torque f against the motor's direction of motion (s a
smoothed sign). Linear least squares; the uncertainties are the
parameter covariance from the residuals, with the sample count reduced to the effective
number of independent samples of an AR(1) residual (a slow sweep's residuals are strongly
correlated from one sample to the next: taken as independent they would understate the
uncertainty by an order of magnitude).

A leg whose sweep did not deflect a spring far enough is refused with the reason, as is a
fitted block that is not positive definite. ROS-free: arrays in, a result out.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import LEGS, Robot

MIN_DEFLECTION_RANGE = 0.02      # rad: a spring deflected less than this over the sweep is not identified
FRICTION_VELOCITY = 0.02         # rad/s: width of the smoothed sign of the motor velocity


class IdentificationError(ValueError):
    """The data cannot give the result asked for; the message says why."""


@dataclass(frozen=True)
class LegStiffness:
    leg: str
    k_shoulder: float
    k_hip_knee: np.ndarray          # (2, 2) in (thigh, shank) coordinates
    std: dict                       # k_shoulder, k_hh, k_hk, k_kk -> standard error (N m/rad)
    offset: np.ndarray              # (3,) drive torque offset (N m)
    friction: np.ndarray            # (3,) friction torque (N m)
    damping: np.ndarray             # (3, 3) viscous damping on the link velocities (N m s/rad)
    rms: np.ndarray                 # (3,) residual rms per joint (N m)
    deflection_range: np.ndarray    # (3,) max - min of the deflection (rad)
    samples: int


@dataclass(frozen=True)
class StiffnessResult:
    legs: tuple[LegStiffness, ...]
    k_shoulder: float               # the four legs' weighted mean
    k_shoulder_std: float
    k_hip_knee: np.ndarray
    k_hip_knee_std: np.ndarray      # (2, 2)

    def report(self, robot: Robot | None = None) -> dict:
        """The numbers as plain YAML-able values (model values beside them when `robot` given)."""
        def r(x, n=5):
            return np.round(np.asarray(x, dtype=float), n).tolist()
        out = {"k_shoulder": round(self.k_shoulder, 5), "k_shoulder_std": round(self.k_shoulder_std, 5),
               "k_hip_knee": r(self.k_hip_knee), "k_hip_knee_std": r(self.k_hip_knee_std),
               "legs": {leg.leg: {"k_shoulder": round(leg.k_shoulder, 5), "k_hip_knee": r(leg.k_hip_knee),
                                  "std": {k: round(v, 5) for k, v in leg.std.items()},
                                  "offset": r(leg.offset, 4), "friction": r(leg.friction, 4),
                                  "damping": r(leg.damping, 5),
                                  "rms": r(leg.rms, 5), "deflection_range": r(leg.deflection_range, 4),
                                  "samples": leg.samples} for leg in self.legs}}
        if robot is not None:
            out["model"] = {"k_shoulder": robot.k_shoulder, "k_hip_knee": r(robot.k_hip_knee)}
        return out


def ar1_factor(residual: np.ndarray) -> float:
    """n / n_eff for AR(1) residuals: (1 + r1) / (1 - r1), at least 1."""
    e = residual - residual.mean()
    den = float(e @ e)
    if den <= 0 or len(e) < 3:
        return 1.0
    r1 = float(e[1:] @ e[:-1]) / den
    r1 = min(max(r1, 0.0), 0.999)
    return (1 + r1) / (1 - r1)


def fit_leg(leg: str, theta: np.ndarray, q: np.ndarray, tau: np.ndarray, thetad: np.ndarray,
            qd: np.ndarray) -> LegStiffness:
    """One leg's fit from (n, 3) arrays: motor and link positions, drive torques, motor and
    link velocities."""
    d = np.asarray(theta, float) - np.asarray(q, float)
    qd = np.asarray(qd, float)
    tau = np.asarray(tau, float)
    n = len(d)
    rng = d.max(axis=0) - d.min(axis=0) if n else np.zeros(3)
    short = [f"{leg}_{j} ({r:.4f} rad)" for j, r in zip(("shoulder", "hip", "knee"), rng, strict=True)
             if r < MIN_DEFLECTION_RANGE]
    if short:
        raise IdentificationError(f"leg {leg}: the sweep deflected {', '.join(short)} less than "
                                  f"{MIN_DEFLECTION_RANGE} rad: sweep that joint (further)")
    s = np.tanh(np.asarray(thetad, float) / FRICTION_VELOCITY)
    one = np.ones(n)
    # unknowns: k_s, k_hh, k_hk, k_kk, b_s, b_h, b_k, f_s, f_h, f_k, c_s, c_hh, c_hk, c_kk
    a = np.zeros((3 * n, 14))
    a[0::3, 0], a[0::3, 4], a[0::3, 7], a[0::3, 10] = d[:, 0], one, s[:, 0], -qd[:, 0]
    a[1::3, 1], a[1::3, 2], a[1::3, 5], a[1::3, 8] = d[:, 1], d[:, 2], one, s[:, 1]
    a[2::3, 2], a[2::3, 3], a[2::3, 6], a[2::3, 9] = d[:, 1], d[:, 2], one, s[:, 2]
    a[1::3, 11], a[1::3, 12], a[2::3, 12], a[2::3, 13] = -qd[:, 1], -qd[:, 2], -qd[:, 1], -qd[:, 2]
    y = tau.reshape(-1)
    # a joint whose motor (or link) never moved has no friction (damping) to fit: drop that column
    keep = [c for c in range(14) if np.any(a[:, c] != 0) and not (c >= 7 and np.ptp(a[:, c]) < 1e-6)]
    p_k, *_ = np.linalg.lstsq(a[:, keep], y, rcond=None)
    p = np.zeros(14)
    p[keep] = p_k
    res = (y - a @ p).reshape(n, 3)
    # covariance with each joint's own residual variance and correlation
    w = np.zeros(3 * n)
    std = np.zeros(14)
    for j in range(3):
        w[j::3] = 1.0 / max(float(res[:, j].var()) * ar1_factor(res[:, j]), 1e-16)
    aw = a[:, keep] * w[:, None]
    cov = np.linalg.pinv(a[:, keep].T @ aw)
    std[keep] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    k_hk = np.array([[p[1], p[2]], [p[2], p[3]]])
    if np.any(np.linalg.eigvalsh(k_hk) <= 0) or p[0] <= 0:
        raise IdentificationError(f"leg {leg}: the fitted springs are not positive definite "
                                  f"(k_shoulder {p[0]:.3f}, hip-knee {np.round(k_hk, 3).tolist()} N m/rad): "
                                  f"torque feedback and deflection do not describe a spring")
    return LegStiffness(leg, float(p[0]), k_hk,
                        {"k_shoulder": float(std[0]), "k_hh": float(std[1]), "k_hk": float(std[2]),
                         "k_kk": float(std[3])},
                        p[4:7].copy(), p[7:10].copy(), np.array([[p[10], 0, 0], [0, p[11], p[12]], [0, p[12], p[13]]]),
                        np.sqrt((res ** 2).mean(axis=0)), rng, n)


def _weighted(values, stds) -> tuple[float, float]:
    v, s = np.asarray(values, float), np.maximum(np.asarray(stds, float), 1e-12)
    w = 1.0 / s ** 2
    mean = float((w * v).sum() / w.sum())
    # the larger of the propagated error and the spread between legs (legs may truly differ)
    spread = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0
    return mean, max(float(1.0 / np.sqrt(w.sum())), spread)


def fit(theta: np.ndarray, q: np.ndarray, tau: np.ndarray, thetad: np.ndarray, qd: np.ndarray,
        legs=LEGS) -> StiffnessResult:
    """All legs from (n, 12) arrays in the canonical joint order; the description's single
    shoulder rate and hip-knee block are the legs' weighted means."""
    fits = []
    for leg in legs:
        i = 3 * LEGS.index(leg)
        cols = slice(i, i + 3)
        fits.append(fit_leg(leg, theta[:, cols], q[:, cols], tau[:, cols], thetad[:, cols], qd[:, cols]))
    ks, ks_std = _weighted([f.k_shoulder for f in fits], [f.std["k_shoulder"] for f in fits])
    block, block_std = np.zeros((2, 2)), np.zeros((2, 2))
    for (r, c), name in (((0, 0), "k_hh"), ((0, 1), "k_hk"), ((1, 1), "k_kk")):
        m, s = _weighted([f.k_hip_knee[r, c] for f in fits], [f.std[name] for f in fits])
        block[r, c] = block[c, r] = m
        block_std[r, c] = block_std[c, r] = s
    return StiffnessResult(tuple(fits), ks, ks_std, block, block_std)


def quasi_static(thetad: np.ndarray, qd: np.ndarray, max_link_velocity: float = 0.5) -> np.ndarray:
    """Mask of the samples slow enough for a static fit (every link slower than the bound)."""
    return np.all(np.abs(np.asarray(qd, float)) < max_link_velocity, axis=1)
