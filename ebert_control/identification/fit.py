"""The trunk's mass and COM from the statics at rest, and the small parameter set that makes
the model's linear modes match the measured ones.

Statics (legs massless, as in the model): a leg's spring torques and the ground force on its
foot balance, tau = -J(q)^T f, so f = -J^-T tau with J the foot Jacobian at the measured
link positions (trunk frame). The trunk is at rest: the feet's forces carry its weight and
their moment about the trunk origin is the weight's, sum f = m a and
sum p x f = m c x a, with a the accelerometer's specific force at rest (the gravity direction
in the trunk frame, whatever the trunk's tilt). This gives m and the COM's components across
gravity (x and y on a level trunk); its height is not observable at rest and keeps the
description's value.

Modal fit: parameters p = (spring scale of the shoulders, spring scale of the hip-knee
blocks, damping ratio c, COM x, COM y, trunk mass); the residuals are the measured minus the
model's natural frequencies and damping ratios (identification/modes.py, each over its
uncertainty with a floor for what the model leaves out) and the statics' mass and COM (over
their uncertainty). With the springs held (a sweep measured them), the spring scales are not
fitted. The trunk's inertia about the trunk origin is held.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..model.kinematics import leg_fk
from ..robot import N_JOINTS, Robot
from .modes import ModeEstimate, RestState, model_modes
from .springs import IdentificationError

FREQUENCY_FLOOR = 0.005      # relative: the massless-leg model's frequencies are not trusted closer
DAMPING_FLOOR = 0.05         # relative
PARAMETERS = ("spring_scale_shoulder", "spring_scale_hip_knee", "damping_ratio", "com_x", "com_y", "trunk_mass")


@dataclass(frozen=True)
class Statics:
    mass: float
    mass_std: float
    com_xy: np.ndarray        # (2,)
    com_std: np.ndarray       # (2,)
    foot_forces: np.ndarray   # (4, 3) ground on foot, trunk frame


def statics(robot: Robot, rest: RestState) -> Statics:
    """Trunk mass and COM (x, y) from the rest torques, link positions and accelerometer."""
    def solve(tau):
        r, jac = leg_fk(robot, rest.q)
        feet = r + np.array([leg.shoulder for leg in robot.legs])
        f = np.array([-np.linalg.solve(jac[i].T, tau[3 * i:3 * i + 3]) for i in range(4)])
        a = np.asarray(rest.accel, float)
        g = float(np.linalg.norm(a))
        if not 0.5 * robot.gravity < g < 1.5 * robot.gravity:
            raise IdentificationError(f"the accelerometer reads {g:.2f} m/s^2 at rest: not gravity "
                                      f"({robot.gravity} m/s^2); the IMU data are not usable for the statics")
        total = f.sum(axis=0)
        m = float(total @ a) / g ** 2
        moment = np.cross(feet, f).sum(axis=0) / m
        # moment = c x a with c = (cx, cy, cz0): linear in (cx, cy)
        cz = robot.trunk_com[2]
        ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
        amat = np.column_stack([np.cross(ex, a), np.cross(ey, a)])
        rhs = moment - np.cross(np.array([0, 0, cz]), a)
        cxy, *_ = np.linalg.lstsq(amat, rhs, rcond=None)
        return m, cxy, f

    m, cxy, f = solve(rest.tau)
    # uncertainty: the torques' standard errors propagated (numerically, one joint at a time)
    dm, dc = 0.0, np.zeros(2)
    for j in range(N_JOINTS):
        tau = rest.tau.copy()
        tau[j] += rest.tau_std[j]
        m_j, c_j, _ = solve(tau)
        dm += (m_j - m) ** 2
        dc += (c_j - cxy) ** 2
    return Statics(m, float(np.sqrt(dm)), cxy, np.sqrt(dc), f)


def with_parameters(robot: Robot, p) -> Robot:
    s_sh, s_hk, c, cx, cy, m = p
    return dataclasses.replace(robot, k_shoulder=robot.k_shoulder * s_sh, k_hip_knee=robot.k_hip_knee * s_hk,
                               damping_ratio=c, trunk_com=np.array([cx, cy, robot.trunk_com[2]]), trunk_mass=m)


@dataclass(frozen=True)
class ModalFit:
    parameters: dict           # name -> fitted value
    std: dict                  # name -> standard error
    nominal: dict              # name -> the description's value
    held: tuple                # parameters not fitted
    measured: dict             # mode -> (f, f_std, zeta, zeta_std)
    model: dict                # mode -> (f, zeta) of the description
    fitted: dict               # mode -> (f, zeta) of the fitted model
    statics: Statics
    cost: float                # sum of squared weighted residuals at the solution
    robot: Robot               # the fitted description

    def report(self) -> dict:
        def r(x, n=5):
            return round(float(x), n)
        return {
            "parameters": {k: {"nominal": r(self.nominal[k], 6), "fitted": r(v, 6), "std": r(self.std[k], 6),
                               **({"held": True} if k in self.held else {})} for k, v in self.parameters.items()},
            "modes": {m: {"measured_hz": r(f), "measured_hz_std": r(fs), "model_hz": r(self.model[m][0]),
                          "fitted_hz": r(self.fitted[m][0]), "measured_zeta": r(z), "measured_zeta_std": r(zs),
                          "model_zeta": r(self.model[m][1]), "fitted_zeta": r(self.fitted[m][1])}
                      for m, (f, fs, z, zs) in self.measured.items()},
            "statics": {"mass": r(self.statics.mass), "mass_std": r(self.statics.mass_std),
                        "com_xy": [r(v, 6) for v in self.statics.com_xy],
                        "com_xy_std": [r(v, 6) for v in self.statics.com_std]},
            "cost": r(self.cost, 4),
        }


def fit(robot: Robot, rest: RestState, estimates: dict[int, ModeEstimate], hold_springs: bool = False,
        posture: str = "standing") -> ModalFit:
    """Fit the parameters (module text) to the measured modes and the statics."""
    st = statics(robot, rest)
    p0 = np.array([1.0, 1.0, robot.damping_ratio, st.com_xy[0], st.com_xy[1], st.mass])
    free = [0, 1, 2, 3, 4, 5] if not hold_springs else [2, 3, 4, 5]
    modes = sorted(estimates)
    f_m = np.array([estimates[m].frequency_hz for m in modes])
    z_m = np.array([estimates[m].damping_ratio for m in modes])
    f_s = np.maximum([estimates[m].frequency_std for m in modes], FREQUENCY_FLOOR * f_m)
    z_s = np.maximum([estimates[m].damping_std for m in modes], DAMPING_FLOOR * z_m)
    com_s = np.maximum(st.com_std, 2e-4)
    mass_s = max(st.mass_std, 0.01 * st.mass)
    idx = np.array(modes) - 1

    def full(x):
        p = p0.copy()
        p[free] = x
        return p

    def resid(x):
        p = full(x)
        mm = model_modes(with_parameters(robot, p), posture)
        return np.concatenate([(mm.frequency_hz[idx] - f_m) / f_s, (mm.damping_ratio[idx] - z_m) / z_s,
                               (p[3:5] - st.com_xy) / com_s, [(p[5] - st.mass) / mass_s]])

    lo = np.array([0.3, 0.3, 0.0, -0.1, -0.1, 0.3 * robot.trunk_mass])[free]
    hi = np.array([3.0, 3.0, 0.5, 0.1, 0.1, 3.0 * robot.trunk_mass])[free]
    x0 = np.clip(p0[free], lo + 1e-9, hi - 1e-9)
    sol = least_squares(resid, x0, bounds=(lo, hi), x_scale=np.array([0.05, 0.05, 0.005, 0.001, 0.001, 0.1])[free],
                        diff_step=1e-4)
    p = full(sol.x)
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac)
        std_free = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std_free = np.full(len(free), np.nan)
    std = np.zeros(6)
    std[free] = std_free
    fitted_robot = with_parameters(robot, p)
    nominal = model_modes(robot, posture)
    fitted = model_modes(fitted_robot, posture)
    nominal_p = [1.0, 1.0, robot.damping_ratio, robot.trunk_com[0], robot.trunk_com[1], robot.trunk_mass]
    return ModalFit(
        dict(zip(PARAMETERS, map(float, p), strict=True)), dict(zip(PARAMETERS, map(float, std), strict=True)),
        dict(zip(PARAMETERS, map(float, nominal_p), strict=True)),
        tuple(PARAMETERS[i] for i in range(6) if i not in free),
        {m: (estimates[m].frequency_hz, estimates[m].frequency_std,
             estimates[m].damping_ratio, estimates[m].damping_std) for m in modes},
        {m: (float(nominal.frequency_hz[m - 1]), float(nominal.damping_ratio[m - 1])) for m in modes},
        {m: (float(fitted.frequency_hz[m - 1]), float(fitted.damping_ratio[m - 1])) for m in modes},
        st, float(2 * sol.cost), fitted_robot)
