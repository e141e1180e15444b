"""Mode identification from free decays, and the model's damped linear modes.

The trunk's motion is read from the link positions (the hall sensors, measured on the robot
as in the simulation): with the feet on the ground the 12 link angles follow the trunk's 6
coordinates, q - q_rest = J_ik dx to first order, so dx is the least-squares solution, and
the modal coordinates are eta = V^T M_x dx with V the model's mass-normalised mode vectors
(the modal coordinates of the undamped model decouple the six modes; the identified plant's
modes differ a little, so a coordinate carries a little of the others).

A free decay is a span where every motor stands still at the rest position after a motion
(a pluck: the motors displaced along a mode and returned at the velocity limit). Its
dominant coordinate is fitted by a decaying sinusoid plus a constant,

    eta(t) = exp(-zeta w t) (a cos(w_d t) + b sin(w_d t)) + c,   w_d = w sqrt(1 - zeta^2),

by variable projection (least squares over w and zeta, the amplitudes solved linearly at each
step), started from the spectral peak and a grid of damping ratios. The standard errors come
from the fit's Jacobian and residual (AR(1)-corrected sample count, as the stiffness fit).

The model side: the conservative model's mass and stiffness matrices at equilibrium (modes/
linear.py) with the SEA damping D = c K_q on the link velocities (c the description's
damping_ratio, as the simulator and the drives' spring model have it) mapped to the trunk,
C_x = J_ik^T D J_ik; the damped eigenvalues lambda give the natural frequency |lambda| / 2 pi
and the damping ratio -Re(lambda) / |lambda|, matched to the undamped modes by the modal
assurance criterion of their shapes.

Well-kept libraries for operational modal analysis (pyoma-2, nfoursid's N4SID) fit the
stochastic (ambient) case; a pluck's free decay along a known mode coordinate needs neither.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import least_squares

from ..modes.linear import LinearAnalysis, analyse
from ..robot import N_JOINTS, Robot
from .springs import IdentificationError, ar1_factor

STILL_MOTOR = 1e-3          # rad: a motor within this of its rest position counts as at rest
MIN_DECAY = 0.8             # s: a shorter still span is not a free decay
SKIP_AFTER_RELEASE = 0.01   # s: the first samples after the motors stop are left out
MAX_FIT_SAMPLES = 1000      # samples per decay fit (a longer window is thinned)


@dataclass(frozen=True)
class DecayFit:
    mode: int                 # 1..6, the dominant coordinate
    frequency_hz: float       # natural (undamped) frequency
    damping_ratio: float
    frequency_std: float
    damping_std: float
    amplitude: float          # initial amplitude of the coordinate
    rms: float                # fit residual rms over the amplitude
    start: float              # s, decay start (recording time)
    duration: float
    share: float              # the dominant coordinate's share of the motion (0..1)


@dataclass(frozen=True)
class ModelModes:
    frequency_hz: np.ndarray  # (6,) natural frequencies of the damped model, undamped modes' order
    damping_ratio: np.ndarray  # (6,)
    undamped_hz: np.ndarray   # (6,)
    analysis: LinearAnalysis


def model_modes(robot: Robot, posture: str = "standing", analysis: LinearAnalysis | None = None) -> ModelModes:
    a = analysis or analyse(robot, posture)
    m, k = a.mass, a.stiffness
    c = a.j_ik.T @ (robot.damping_ratio * robot.stiffness()) @ a.j_ik
    n = len(m)
    minv = np.linalg.inv(m)
    state = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ k, -minv @ c]])
    lam, vec = scipy.linalg.eig(state)
    vec = vec[:n]
    v = np.array([mode.v_mass for mode in a.modes]).T
    norm = np.real(np.einsum("ij,ik,kj->j", vec.conj(), m, vec))
    f = np.zeros(n)
    z = np.zeros(n)
    for i in range(n):
        mac = np.abs(v[:, i] @ m @ vec) ** 2 / (v[:, i] @ m @ v[:, i] * norm)
        j = int(np.argmax(mac))
        f[i] = abs(lam[j]) / (2 * np.pi)
        z[i] = -lam[j].real / abs(lam[j])
    return ModelModes(f, z, np.array([mode.frequency_hz for mode in a.modes]), a)


def modal_coordinates(q: np.ndarray, q_ref: np.ndarray, analysis: LinearAnalysis) -> np.ndarray:
    """(n, 6) mass-normalised modal coordinates of the trunk from link positions (n, 12)."""
    dx, *_ = np.linalg.lstsq(analysis.j_ik, (np.asarray(q, float) - q_ref).T, rcond=None)
    v = np.array([mode.v_mass for mode in analysis.modes])       # (6 modes, 6)
    return (v @ analysis.mass @ dx).T


def still_spans(t: np.ndarray, theta: np.ndarray, theta_rest: np.ndarray, min_duration: float = MIN_DECAY):
    """(start, end) index pairs of the spans where every motor is at its rest position."""
    still = np.all(np.abs(theta - theta_rest) < STILL_MOTOR, axis=1)
    edges = np.diff(np.concatenate([[0], still.astype(int), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(s, e) for s, e in zip(starts, ends, strict=True) if t[e - 1] - t[s] >= min_duration]


def _decay_basis(t, w, zeta):
    wd = w * np.sqrt(max(1.0 - zeta * zeta, 1e-6))
    env = np.exp(-zeta * w * t)
    return np.stack([env * np.cos(wd * t), env * np.sin(wd * t), np.ones_like(t)], axis=1)


def fit_decay(t: np.ndarray, y: np.ndarray, f_guess: float) -> tuple[float, float, float, float, float, float]:
    """(frequency Hz, damping ratio, their standard errors, initial amplitude, relative rms) of
    one decaying sinusoid in y(t), t from 0 at the decay's start."""
    t = np.asarray(t, float) - t[0]
    y = np.asarray(y, float)

    def resid(p):
        b = _decay_basis(t, 2 * np.pi * p[0], p[1])
        coef, *_ = np.linalg.lstsq(b, y, rcond=None)
        return b @ coef - y

    best = None
    for f0 in (f_guess,):
        for z0 in (0.05, 0.25, 0.6):
            r = least_squares(resid, [f0, z0], bounds=([0.05, 0.0], [100.0, 0.95]), x_scale=[f_guess, 0.1])
            if best is None or r.cost < best.cost:
                best = r
    f, zeta = best.x
    b = _decay_basis(t, 2 * np.pi * f, zeta)
    coef, *_ = np.linalg.lstsq(b, y, rcond=None)
    res = b @ coef - y
    amp = float(np.hypot(coef[0], coef[1]))
    # full problem's Jacobian (f, zeta, a, b, c) for the standard errors
    eps = np.array([1e-6 * f, 1e-6])
    cols = []
    for k in range(2):
        p = np.array([f, zeta])
        p[k] += eps[k]
        cols.append((_decay_basis(t, 2 * np.pi * p[0], p[1]) @ coef - b @ coef) / eps[k])
    jac = np.column_stack(cols + [b])
    s2 = float(res @ res) / max(len(t) - 5, 1) * ar1_factor(res)
    cov = np.linalg.pinv(jac.T @ jac) * s2
    return (float(f), float(zeta), float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1])), amp,
            float(np.sqrt(np.mean(res ** 2)) / max(amp, 1e-12)))


@dataclass(frozen=True)
class RestState:
    """Means over the rest span: what the statics need."""
    theta: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    tau_std: np.ndarray        # per joint, standard error of the mean
    samples: int


def rest_state(rec, span) -> RestState:
    s, e = span
    n = e - s
    tau = rec.tau[s:e]
    f = np.array([ar1_factor(tau[:, j]) for j in range(tau.shape[1])])
    return RestState(rec.theta[s:e].mean(0), rec.q[s:e].mean(0), tau.mean(0), rec.accel[s:e].mean(0),
                     rec.gyro[s:e].mean(0), tau.std(0) * np.sqrt(f / n) + 1e-4, n)


@dataclass(frozen=True)
class ModeEstimate:
    """One mode's frequency and damping ratio, the decays' fits combined by inverse variance."""
    mode: int
    frequency_hz: float
    frequency_std: float
    damping_ratio: float
    damping_std: float
    decays: tuple[DecayFit, ...]


def _combine(mode_index: int, fits: list[DecayFit]) -> ModeEstimate:
    wf = np.array([1 / max(f.frequency_std, 1e-9) ** 2 for f in fits])
    wz = np.array([1 / max(f.damping_std, 1e-9) ** 2 for f in fits])
    f = float(np.sum(wf * [x.frequency_hz for x in fits]) / wf.sum())
    z = float(np.sum(wz * [x.damping_ratio for x in fits]) / wz.sum())
    return ModeEstimate(mode_index, f, float(1 / np.sqrt(wf.sum())), z, float(1 / np.sqrt(wz.sum())), tuple(fits))


def identify(rec, robot: Robot, posture: str = "standing", min_share: float = 0.3, max_rms: float = 0.1):
    """(rest state, per-mode estimates) of a recording with a rest span and free decays; the
    rest span is the first still span before any motion, the decays the still spans after
    one. In each decay, the coordinate the preceding displacement was along and any
    coordinate holding at least `min_share` of the motion in its window are fitted; a fit
    whose residual exceeds `max_rms` of its amplitude is dropped."""
    theta_rest = rec.theta[0]
    spans = still_spans(rec.t, rec.theta, theta_rest)
    if not spans or spans[0][0] != 0:
        raise IdentificationError("the recording does not start at rest (every motor still for "
                                  f"{MIN_DECAY} s): the statics need a rest period first")
    rest = rest_state(rec, spans[0])
    mm = model_modes(robot, posture)
    a = mm.analysis
    w = np.array([m.w / np.linalg.norm(m.w) for m in a.modes])
    dt = max(float(np.median(np.diff(rec.t))), 1e-6)
    skip = int(round(SKIP_AFTER_RELEASE / dt))
    per_mode: dict[int, list[DecayFit]] = {}
    for s, e in spans[1:]:
        # the displacement before the release: the motors' largest offset in the preceding second
        before = rec.theta[max(0, s - int(1.0 / dt)):s] - theta_rest
        offset = before[np.argmax(np.abs(before).max(axis=1))] if len(before) else np.zeros(N_JOINTS)
        intended = int(np.argmax(np.abs(w @ offset))) if np.any(offset) else -1
        s = s + skip
        t = rec.t[s:e] - rec.t[s]
        eta = modal_coordinates(rec.q[s:e], rest.q, a)
        eta = eta - eta[-max(len(eta) // 4, 1):].mean(axis=0)
        for i in range(6):
            f_g, z_g = mm.frequency_hz[i], max(mm.damping_ratio[i], 0.02)
            window = t <= min(t[-1], max(4.0 / (z_g * 2 * np.pi * f_g), 3.0 / f_g))
            energy = (eta[window] ** 2).sum(axis=0)
            share = float(energy[i] / energy.sum()) if energy.sum() > 0 else 0.0
            if i != intended and share < min_share:
                continue
            if window.sum() < 20:
                continue
            step = max(1, int(window.sum() // MAX_FIT_SAMPLES))       # a long slow decay: every k-th sample
            f, z, fs, zs, amp, rms = fit_decay(t[window][::step], eta[window, i][::step], f_g)
            if rms > max_rms or not np.isfinite(fs) or not np.isfinite(zs):
                continue
            per_mode.setdefault(i + 1, []).append(
                DecayFit(i + 1, f, z, fs, zs, amp, rms, float(rec.t[s]), float(t[window][-1]), share))
    if not per_mode:
        raise IdentificationError("no free decay found: after the rest period, no span with every motor "
                                  f"still at rest for {MIN_DECAY} s whose motion fits a decaying sinusoid")
    return rest, {m: _combine(m, fits) for m, fits in sorted(per_mode.items())}
