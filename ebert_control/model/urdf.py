"""URDF generated from the robot description (config/robot.yaml is the source of truth).

Frames: base_link is the trunk frame (REP 103). Each leg is
base_link -> <leg>_shoulder (revolute, axis +-x: positive is adduction on both sides)
-> <leg>_hip (revolute y, after the radial hip offset) -> <leg>_knee (revolute y) ->
<leg>_foot (fixed). URDF joints are anatomical: the URDF knee angle is the shank angle
relative to the thigh, i.e. q_knee - q_hip in the robot's coordinates, and the derived
joint-zero offsets are folded into the joint origins. `to_urdf_joints` maps robot
coordinates (12,) to URDF joint values in the same canonical order.
"""
from __future__ import annotations

import numpy as np

from ..robot import LEGS, Robot


def to_urdf_joints(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float).reshape(4, 3).copy()
    q[:, 2] = q[:, 2] - q[:, 1]
    return q.reshape(12)


def _inertial(mass: float, com, inertia) -> str:
    ixx, iyy, izz = inertia
    return (f'<inertial><origin xyz="{com[0]:.9g} {com[1]:.9g} {com[2]:.9g}" rpy="0 0 0"/>'
            f'<mass value="{mass:.9g}"/><inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" '
            f'iyz="0" izz="{izz:.9g}"/></inertial>')


def _segment_inertial(mass: float, length: float) -> str:
    if mass <= 0.0:
        return ""
    i = mass * length * length / 12.0          # thin rod about its centre
    return _inertial(mass, (0.0, 0.0, -length / 2), (i, i, 1e-6 * mass))


def generate(robot: Robot, segment_mass: float | None = None) -> str:
    """URDF text. segment_mass defaults to the description's sim_segment_mass (0: massless legs)."""
    seg = robot.sim_segment_mass if segment_mass is None else segment_mass
    off = robot.zero_offset
    lim = f'<limit lower="-3.14" upper="3.14" effort="{robot.joint_max_torque}" velocity="{robot.motor_max_velocity}"/>'
    parts = [f'<?xml version="1.0"?>\n<robot name="{robot.name}">',
             f'<link name="{robot.frames["base"]}">'
             f'{_inertial(robot.trunk_mass, robot.trunk_com, np.diag(robot.trunk_inertia_com))}</link>']
    for leg, geo in zip(LEGS, robot.legs):
        s = geo.shoulder
        base = robot.frames["base"]
        parts += [
            f'<link name="{leg}_shoulder_link"/>',
            f'<joint name="{leg}_shoulder" type="revolute"><parent link="{base}"/><child link="{leg}_shoulder_link"/>'
            f'<origin xyz="{s[0]:.9g} {s[1]:.9g} {s[2]:.9g}" rpy="{geo.side * off[0]:.12g} 0 0"/>'
            f'<axis xyz="{geo.side:g} 0 0"/>{lim}</joint>',
            f'<link name="{leg}_thigh">{_segment_inertial(seg, robot.thigh)}</link>',
            f'<joint name="{leg}_hip" type="revolute"><parent link="{leg}_shoulder_link"/><child link="{leg}_thigh"/>'
            f'<origin xyz="0 0 {-robot.hip_offset:.9g}" rpy="0 {off[1]:.12g} 0"/><axis xyz="0 1 0"/>{lim}</joint>',
            f'<link name="{leg}_shank">{_segment_inertial(seg, robot.shank)}</link>',
            f'<joint name="{leg}_knee" type="revolute"><parent link="{leg}_thigh"/><child link="{leg}_shank"/>'
            f'<origin xyz="0 0 {-robot.thigh:.9g}" rpy="0 {off[2] - off[1]:.12g} 0"/><axis xyz="0 1 0"/>{lim}</joint>',
            f'<link name="{leg}_foot"/>',
            f'<joint name="{leg}_foot_fixed" type="fixed"><parent link="{leg}_shank"/><child link="{leg}_foot"/>'
            f'<origin xyz="0 0 {-robot.shank:.9g}" rpy="0 0 0"/></joint>',
        ]
    parts.append("</robot>\n")
    return "\n".join(parts)


def pinocchio_model(robot: Robot, floating: bool = True):
    """(model, data) of Pinocchio built from the generated URDF; free-flyer base if floating."""
    import pinocchio as pin

    text = generate(robot)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer()) if floating else pin.buildModelFromXML(text)
    return model, model.createData()


def pinocchio_configuration(model, position, rotation, q: np.ndarray) -> np.ndarray:
    """Pinocchio configuration vector from a trunk pose (position, 3x3 rotation) and robot q (12,)."""
    import pinocchio as pin

    from ..robot import JOINT_NAMES

    config = np.zeros(model.nq)
    config[:3] = position
    config[3:7] = pin.Quaternion(np.asarray(rotation)).coeffs()
    for name, value in zip(JOINT_NAMES, to_urdf_joints(q)):
        config[model.joints[model.getJointId(name)].idx_q] = value
    return config
