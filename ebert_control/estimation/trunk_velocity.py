"""Trunk twist from leg kinematics with the feet assumed in contact (Pinocchio leg model).

A pinned foot i has zero velocity: v + omega x r_i + J_i qd_i = 0 in base_link, with r_i
the foot position and J_i the foot Jacobian of the leg joints. Stacked over the four legs
that is 12 equations in the 6 unknowns (v, omega); with the gyro's omega given, v is the
least-squares solution of the remaining 12 x 3 system.

Two kinematics backends give the same feet and Jacobians (tested to 1e-12): `pinocchio`
(the generated URDF) and `analytic` (closed form, model/kinematics.py). The nodes use the
analytic one at 1 kHz: from Python, Pinocchio's per-call overhead makes one twist several
times dearer than the closed form.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..model.kinematics import leg_fk, skew
from ..model.urdf import pinocchio_model
from ..robot import JOINT_NAMES, LEGS, N_JOINTS, Robot


class LegOdometry:
    def __init__(self, robot: Robot, backend: str = "analytic"):
        if backend not in ("analytic", "pinocchio"):
            raise ValueError(f"unknown kinematics backend {backend!r} (analytic, pinocchio)")
        self.robot = robot
        self.backend = backend
        self.shoulders = np.array([leg.shoulder for leg in robot.legs])
        import pinocchio as pin

        self.pin = pin
        self.model, self.data = pinocchio_model(robot, floating=False)
        self.frames = [self.model.getFrameId(f"{leg}_foot") for leg in LEGS]
        self.idx = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in JOINT_NAMES])
        # robot coordinates -> URDF (anatomical knee = shank - thigh)
        t = np.eye(N_JOINTS)
        for leg in range(4):
            t[3 * leg + 2, 3 * leg + 1] = -1.0
        self.to_urdf = t
        # the 1 kHz path's constants as Python floats (numpy scalars cost more in scalar code)
        self._legs = tuple((float(leg.side), float(leg.shoulder[0]), float(leg.shoulder[1]), float(leg.shoulder[2]))
                           for leg in robot.legs)
        self._lengths = (float(robot.thigh), float(robot.shank), float(robot.hip_offset),
                         *(float(o) for o in robot.zero_offset))

    def feet_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.backend == "analytic":
            r, jac = leg_fk(self.robot, q)
            return self.shoulders + r, jac
        pin = self.pin
        qu = np.zeros(self.model.nq)
        qu[self.idx] = self.to_urdf @ q
        pin.computeJointJacobians(self.model, self.data, qu)
        pin.updateFramePlacements(self.model, self.data)
        feet, jacs = [], []
        for leg, fid in enumerate(self.frames):
            feet.append(self.data.oMf[fid].translation.copy())
            j = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            # columns in robot coordinates, only this leg's three joints
            jr = j[:, self.idx] @ self.to_urdf
            jacs.append(jr[:, 3 * leg:3 * leg + 3])
        return np.array(feet), np.array(jacs)

    def velocity(self, q: Sequence[float], qd: Sequence[float], omega: Sequence[float],
                 stance: Sequence[bool] | None = None) -> tuple[float, float, float]:
        """v (base_link) from the analytic kinematics with the gyro's omega; sequences of
        floats in and a tuple out, in scalar arithmetic (the 1 kHz path). stance: four bools
        [FR, FL, HR, HL], the feet in contact (None or none in contact: all four)."""
        l1, l2, h0, o0, o1, o2 = self._lengths
        wx, wy, wz = omega
        sx = sy = sz = 0.0
        legs = 4
        if stance is not None and any(stance):
            legs = sum(1 for s in stance if s)
        else:
            stance = (True, True, True, True)
        sin, cos = math.sin, math.cos
        for i, (side, shx, shy, shz) in enumerate(self._legs):
            if not stance[i]:
                continue
            qs, qh, qk = q[3 * i], q[3 * i + 1], q[3 * i + 2]
            ds, dh, dk = qd[3 * i], qd[3 * i + 1], qd[3 * i + 2]
            phi, a, b = side * (qs + o0), qh + o1, qk + o2
            sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
            sp, cp = sin(phi), cos(phi)
            ux = -l1 * sa - l2 * sb
            uz = -h0 - l1 * ca - l2 * cb
            # foot velocity relative to the trunk: J qd (columns as in kinematics.leg_fk)
            fvx = -l1 * ca * dh - l2 * cb * dk
            fvy = side * (-cp * uz) * ds - sp * (l1 * sa * dh + l2 * sb * dk)
            fvz = side * (-sp * uz) * ds + cp * (l1 * sa * dh + l2 * sb * dk)
            px, py, pz = shx + ux, shy - sp * uz, shz + cp * uz
            # v = -(J qd + omega x r)
            sx -= fvx + (wy * pz - wz * py)
            sy -= fvy + (wz * px - wx * pz)
            sz -= fvz + (wx * py - wy * px)
        return sx / legs, sy / legs, sz / legs

    def twist(self, q: np.ndarray, qd: np.ndarray, omega: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(v, omega) of the trunk in base_link. omega from the gyro if given, else from the legs."""
        if omega is not None and self.backend == "analytic":
            w = np.asarray(omega, dtype=float).tolist()
            q_list, qd_list = np.asarray(q, dtype=float).tolist(), np.asarray(qd, dtype=float).tolist()
            return np.array(self.velocity(q_list, qd_list, w)), np.array(w)
        feet, jacs = self.feet_and_jacobians(q)
        rhs = -np.einsum("lij,lj->li", jacs, np.asarray(qd).reshape(4, 3)).reshape(N_JOINTS)
        if omega is None:
            a = np.zeros((N_JOINTS, 6))
            for i in range(4):
                a[3 * i:3 * i + 3, :3] = np.eye(3)
                a[3 * i:3 * i + 3, 3:] = -skew(feet[i])
            sol = np.linalg.lstsq(a, rhs, rcond=None)[0]
            return sol[:3], sol[3:]
        omega = np.asarray(omega, dtype=float)
        corr = np.cross(omega, feet)                     # (4, 3)
        v = (rhs.reshape(4, 3) - corr).mean(axis=0)
        return v, omega
