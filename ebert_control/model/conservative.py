"""The conservative model (docs/method.md section 1): motors frozen at theta0, feet pinned,
massless legs, the trunk's 6 DoF in the potential V = V_gravity + V_spring(q(x)).

Minimal trunk coordinates x = (p, rpy): p the trunk frame origin in the world, rpy the
ZYX roll-pitch-yaw angles of the trunk (R = Rz Ry Rx). The gradient of V is analytic
(leg IK Jacobians), the Hessian is a central difference of that gradient. Integration
uses the Newton-Euler form (COM velocity and body rate as velocity states), which needs no
Christoffel symbols and keeps the energy check honest.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from ..robot import N_JOINTS, Robot
from .kinematics import body_rate_matrix, leg_fk, leg_ik, rot_rpy, rot_rpy_derivatives, skew

if TYPE_CHECKING:
    from scipy.optimize import OptimizeResult


def standing_footprint(robot: Robot) -> np.ndarray:
    """World foot positions (4, 3): under each hip axis of the relaxed standing pose, z = 0."""
    return np.array([[leg.shoulder[0], leg.shoulder[1], 0.0] for leg in robot.legs])


@dataclass
class PinnedTrunkModel:
    robot: Robot
    theta0: np.ndarray          # (12,) frozen motor positions
    feet: np.ndarray            # (4, 3) pinned foot points, world frame

    @classmethod
    def for_posture(cls, robot: Robot, posture: str, feet: np.ndarray | None = None) -> PinnedTrunkModel:
        return cls(robot, robot.theta0(posture), standing_footprint(robot) if feet is None else feet)

    def __post_init__(self) -> None:
        self.theta0 = np.asarray(self.theta0, dtype=float)
        self.k_leg = self.robot.leg_stiffness()
        self.mass = self.robot.trunk_mass
        self.com = self.robot.trunk_com
        self.inertia = self.robot.trunk_inertia_com
        self.inertia_inv = np.linalg.inv(self.inertia)
        self.weight = self.mass * self.robot.gravity
        self.shoulders = np.array([leg.shoulder for leg in self.robot.legs])

    # ---- kinematics -------------------------------------------------------------------
    def leg_vectors(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Foot positions relative to the shoulders in the trunk frame, (4, 3)."""
        rot = rot_rpy(x[3:])
        return (self.feet - x[:3]) @ rot - self.shoulders, rot

    def joints(self, x: np.ndarray) -> np.ndarray:
        """q(x), the 12 link coordinates that keep the feet pinned."""
        r, _ = self.leg_vectors(x)
        return leg_ik(self.robot, r).reshape(N_JOINTS)

    def ik_jacobian(self, x: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """J_ik = dq/dx (12, 6) at trunk pose x."""
        return self._jacobian(x, rot_rpy(x[3:]), rot_rpy_derivatives(x[3:]),
                              self.joints(x) if q is None else q)

    def _jacobian(self, x: np.ndarray, rot: np.ndarray, drot: np.ndarray, q: np.ndarray) -> np.ndarray:
        _, jleg = leg_fk(self.robot, q)
        d = self.feet - x[:3]                                   # (4, 3) world
        dr_dx = np.empty((4, 3, 6))
        dr_dx[:, :, :3] = -rot.T
        dr_dx[:, :, 3:] = np.einsum("kji,lj->lik", drot, d)     # (dR_k^T d_l)_i
        return np.linalg.solve(jleg, dr_dx).reshape(N_JOINTS, 6)

    # ---- energy -----------------------------------------------------------------------
    def spring_torque(self, q: np.ndarray) -> np.ndarray:
        """Joint torques K (theta0 - q), (12,)."""
        dq = (self.theta0 - q).reshape(4, 3)
        return (dq @ self.k_leg.T).reshape(N_JOINTS)

    def potential(self, x: np.ndarray) -> float:
        q = self.joints(x)
        dq = (q - self.theta0).reshape(4, 3)
        v_spring = 0.5 * np.einsum("li,ij,lj->", dq, self.k_leg, dq)
        com_z = x[2] + rot_rpy(x[3:])[2] @ self.com
        return self.weight * com_z + v_spring

    def gradient(self, x: np.ndarray) -> np.ndarray:
        rot = rot_rpy(x[3:])
        drot = rot_rpy_derivatives(x[3:])
        q = leg_ik(self.robot, (self.feet - x[:3]) @ rot - self.shoulders).reshape(N_JOINTS)
        grad = -self._jacobian(x, rot, drot, q).T @ self.spring_torque(q)
        grad[2] += self.weight
        grad[3:] += self.weight * drot[:, 2, :] @ self.com
        return grad

    def hessian(self, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
        hess = np.empty((6, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            hess[:, k] = (self.gradient(x + e) - self.gradient(x - e)) / (2 * h)
        return 0.5 * (hess + hess.T)

    # ---- inertia ----------------------------------------------------------------------
    def velocity_map(self, x: np.ndarray) -> np.ndarray:
        """J_b (6, 6): xd -> (COM velocity in the world, body angular velocity)."""
        rot = rot_rpy(x[3:])
        e = body_rate_matrix(x[3:])
        jb = np.zeros((6, 6))
        jb[:3, :3] = np.eye(3)
        jb[:3, 3:] = -rot @ skew(self.com) @ e
        jb[3:, 3:] = e
        return jb

    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """M_x(x) = J_b^T diag(m I, I_com) J_b."""
        jb = self.velocity_map(x)
        mb = np.zeros((6, 6))
        mb[:3, :3] = self.mass * np.eye(3)
        mb[3:, 3:] = self.inertia
        return jb.T @ mb @ jb

    # ---- equilibrium --------------------------------------------------------------------
    def equilibrium(self, x_start: ArrayLike | None = None, tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """Static equilibrium under gravity by Newton's method on grad V = 0."""
        if x_start is None:
            x = np.array([0.0, 0.0, self.robot.standing_height, 0.0, 0.0, 0.0])
        else:
            x = np.array(x_start, float)
        for _ in range(max_iter):
            g = self.gradient(x)
            if np.linalg.norm(g) < tol:
                break
            step = np.linalg.solve(self.hessian(x), g)
            # Damp large steps: far from the optimum the potential is strongly nonlinear.
            scale = min(1.0, 0.02 / max(np.max(np.abs(step)), 1e-300))
            x = x - scale * step
        else:
            raise RuntimeError(f"equilibrium did not converge: |grad V| = {np.linalg.norm(g):.3e}")
        if np.any(np.linalg.eigvalsh(self.hessian(x)) <= 0):
            from ..schema import ConfigError

            raise ConfigError("robot.yaml", "springs", "the equilibrium is not stable (Hessian of the "
                              "potential not positive definite): the springs cannot hold the trunk's weight")
        return x

    # ---- dynamics -----------------------------------------------------------------------
    # State s = (x (6), v_com (3, world), omega (3, body)).
    def state_from(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        return np.concatenate([x, self.velocity_map(x) @ xd])

    def xdot(self, s: np.ndarray) -> np.ndarray:
        """Coordinate rates xd from a state."""
        return np.linalg.solve(self.velocity_map(s[:6]), s[6:])

    def rhs(self, _t: float, s: np.ndarray) -> np.ndarray:
        x, omega = s[:6], s[9:12]
        # J_b = [[I, B], [0, E]] with B = -R [c]x E, so J_b^-1 = [[I, -B E^-1], [0, E^-1]]
        # and J_b^-T = [[I, 0], [-E^-T B^T, E^-T]]: both in closed form, no 6x6 solves.
        rot = rot_rpy(x[3:])
        e_inv = np.linalg.inv(body_rate_matrix(x[3:]))
        rc = rot @ skew(self.com)                       # B E^-1 = -R [c]x
        g = -self.gradient(x)
        force = g[:3]
        torque = e_inv.T @ g[3:] + rc.T @ force       # -E^-T B^T f = (R [c]x)^T f
        xd = np.empty(6)
        xd[:3] = s[6:9] + rc @ omega
        xd[3:] = e_inv @ omega
        domega = self.inertia_inv @ (torque - np.cross(omega, self.inertia @ omega))
        return np.concatenate([xd, force / self.mass, domega])

    def energy(self, s: np.ndarray) -> float:
        v, w = s[6:9], s[9:12]
        return 0.5 * self.mass * v @ v + 0.5 * w @ self.inertia @ w + self.potential(s[:6])

    def integrate(self, s0: np.ndarray, t_end: float, rtol: float = 1e-11, atol: float = 1e-13,
                  t_eval: ArrayLike | None = None,
                  events: Callable[..., float] | Sequence[Callable[..., float]] | None = None) -> OptimizeResult:
        """solve_ivp's result (DOP853) from state s0 over [0, t_end]."""
        return solve_ivp(self.rhs, (0.0, t_end), s0, method="DOP853", rtol=rtol, atol=atol,
                         t_eval=t_eval, events=events, dense_output=False)
