"""MuJoCo model of eBert generated from the robot description (config/robot.yaml).

SEA joints as in the published simulation (docs/method.md section 7): a `general` actuator per joint with
gain k and bias (0, -k, -c k), i.e. torque k (theta - q) - c k qd on the link (c the
description's damping_ratio, 0.02 s unless calibrated), where
theta is the (velocity-limited) motor position set as the actuator's control. The coupled
hip-knee stiffness (docs/method.md section 8) is exactly a 6.55 N m/rad spring on the anatomical hip and
one on the anatomical knee, so the MJCF joints are anatomical (knee = shank - thigh, as in
the URDF) and `motor_controls` maps robot-coordinate motor positions onto them.

Leg segments get `segment_mass` kg each (MuJoCo needs mass on moving bodies; the legs are light enough
to allow at most 0.05 kg; the analysis model keeps the legs massless). Feet: pinned by `connect`
equality constraints between a shank-tip site and a world site, stiff (solref 0.002 1), with
no floor contact, or free with point contact on a plane (friction 1, MuJoCo's default; contact solref 0.004 1:
with the default 0.02 s a loaded foot sank 14 mm into the floor).
"""
from __future__ import annotations

import numpy as np

from ..model.conservative import standing_footprint
from ..robot import LEGS, N_JOINTS, Robot


def mjcf(robot: Robot, feet: str = "pinned", segment_mass: float = 0.02, timestep: float = 2e-4,
         damping: bool = True, damping_ratio: float | None = None, friction: float = 1.0) -> str:
    """damping_ratio: the D gain over the P gain in seconds (D = damping_ratio k on the link's
    velocity; default the description's); friction: the feet's and floor's sliding friction
    coefficient."""
    ratio = robot.damping_ratio if damping_ratio is None else damping_ratio
    if feet not in ("pinned", "free"):
        raise ValueError(f"feet must be 'pinned' or 'free', not {feet!r}")
    if not 0.0 < segment_mass <= 0.05:
        raise ValueError("segment_mass must be in (0, 0.05] kg (the legs' mass budget)")
    if not ratio >= 0.0:
        raise ValueError(f"damping_ratio must be >= 0 s, not {ratio!r}")
    if not friction > 0.0:
        raise ValueError(f"friction must be > 0, not {friction!r}")
    mu = f"{friction:g} 0.01 0.001"
    off = robot.zero_offset
    ic = np.diag(robot.trunk_inertia_com)
    c = robot.trunk_com
    m = segment_mass
    i_thigh = m * robot.thigh ** 2 / 12
    i_shank = m * robot.shank ** 2 / 12
    # anatomical hip and knee springs: K = [[k_hip + k_knee, -k_knee], [-k_knee, k_knee]] in robot coordinates
    k_s, k_knee = robot.k_shoulder, float(robot.k_hip_knee[1, 1])
    k_hip = float(robot.k_hip_knee[0, 0]) - k_knee
    # a pinned foot is held by its equality constraint; a floor contact on top of it is
    # redundant (4 contacts, 12 more constraint rows: about a fifth of the step's cost)
    foot_contact = 'contype="1" conaffinity="1"' if feet == "free" else 'contype="0" conaffinity="0"'
    out = [f'<mujoco model="{robot.name}">',
           '  <compiler angle="radian"/>',
           f'  <option timestep="{timestep:g}" gravity="0 0 {-robot.gravity:g}" integrator="implicitfast"/>',
           '  <default><geom contype="0" conaffinity="0"/></default>',
           '  <worldbody>',
           f'    <geom name="floor" type="plane" size="5 5 0.1" contype="1" conaffinity="1" friction="{mu}"/>']
    for leg, foot in zip(LEGS, standing_footprint(robot), strict=True):
        out.append(f'    <site name="{leg}_anchor" pos="{foot[0]:.9g} {foot[1]:.9g} {foot[2]:.9g}" size="0.005"/>')
    out.append(f'    <body name="{robot.frames["base"]}" pos="0 0 {robot.standing_height:g}">')
    out.append('      <freejoint name="trunk"/>')
    out.append(f'      <inertial pos="{c[0]:.9g} {c[1]:.9g} {c[2]:.9g}" mass="{robot.trunk_mass:.9g}" '
               f'diaginertia="{ic[0]:.9g} {ic[1]:.9g} {ic[2]:.9g}"/>')
    # the trunk collides with the floor only (a fall lands), never with its own legs
    out.append('      <geom type="box" size="0.2 0.1 0.03" mass="0" rgba="0.3 0.5 0.8 0.6" contype="2" '
               'conaffinity="1"/>')
    out.append(f'      <site name="{robot.frames["imu"]}" pos="0 0 0" size="0.005"/>')
    for leg, geo in zip(LEGS, robot.legs, strict=True):
        s = geo.shoulder
        out += [
            f'      <body name="{leg}_shoulder_link" pos="{s[0]:.9g} {s[1]:.9g} {s[2]:.9g}">',
            f'        <joint name="{leg}_shoulder" type="hinge" axis="{geo.side:g} 0 0"/>',
            f'        <inertial pos="0 0 0" mass="{m:g}" diaginertia="1e-6 1e-6 1e-6"/>',
            f'        <body name="{leg}_thigh" pos="0 0 {-robot.hip_offset:.9g}" euler="0 {off[1]:.12g} 0">',
            f'          <joint name="{leg}_hip" type="hinge" axis="0 1 0"/>',
            f'          <inertial pos="0 0 {-robot.thigh / 2:.9g}" mass="{m:g}" '
            f'diaginertia="{i_thigh:.6g} {i_thigh:.6g} 1e-7"/>',
            f'          <geom type="capsule" fromto="0 0 0 0 0 {-robot.thigh:.9g}" size="0.01" mass="0"/>',
            f'          <body name="{leg}_shank" pos="0 0 {-robot.thigh:.9g}" euler="0 {off[2] - off[1]:.12g} 0">',
            f'            <joint name="{leg}_knee" type="hinge" axis="0 1 0"/>',
            f'            <inertial pos="0 0 {-robot.shank / 2:.9g}" mass="{m:g}" '
            f'diaginertia="{i_shank:.6g} {i_shank:.6g} 1e-7"/>',
            f'            <geom type="capsule" fromto="0 0 0 0 0 {-robot.shank:.9g}" size="0.008" mass="0"/>',
            f'            <site name="{leg}_foot" pos="0 0 {-robot.shank:.9g}" size="0.005"/>',
            f'            <geom name="{leg}_foot" type="sphere" pos="0 0 {-robot.shank:.9g}" size="0.001" mass="0" '
            f'{foot_contact} condim="3" friction="{mu}" solref="0.004 1"/>',
            '          </body>',
            '        </body>',
            '      </body>']
    out.append('    </body>')
    out.append('  </worldbody>')
    if feet == "pinned":
        out.append('  <equality>')
        for leg in LEGS:
            out.append(f'    <connect site1="{leg}_foot" site2="{leg}_anchor" solref="0.002 1"/>')
        out.append('  </equality>')
    out.append('  <actuator>')
    for leg in LEGS:
        for joint, k in (("shoulder", k_s), ("hip", k_hip), ("knee", k_knee)):
            d = ratio * k if damping else 0.0
            out.append(f'    <general name="{leg}_{joint}_sea" joint="{leg}_{joint}" gainprm="{k:g}" '
                       f'biastype="affine" biasprm="0 {-k:g} {-d:g}" ctrllimited="false"/>')
    out.append('  </actuator>')
    imu = robot.frames["imu"]
    touch = "".join(f'<touch name="{leg}_touch" site="{leg}_foot"/>' for leg in LEGS) if feet == "free" else ""
    out.append(f'  <sensor><gyro name="gyro" site="{imu}"/><accelerometer name="accel" site="{imu}"/>{touch}</sensor>')
    out.append('</mujoco>')
    return "\n".join(out) + "\n"


# robot coordinates (thigh, shank angles) -> MJCF joint angles (anatomical knee = shank - thigh)
TO_ANATOMICAL = np.eye(N_JOINTS)
for _leg in range(4):
    TO_ANATOMICAL[3 * _leg + 2, 3 * _leg + 1] = -1.0
TO_ROBOT = np.linalg.inv(TO_ANATOMICAL)


def anatomical(q: np.ndarray) -> np.ndarray:
    """Robot coordinates (thigh, shank angles) -> MJCF joint angles (anatomical knee), 12 each."""
    return TO_ANATOMICAL @ np.asarray(q, dtype=float)


def robot_coords(a: np.ndarray) -> np.ndarray:
    return TO_ROBOT @ np.asarray(a, dtype=float)
