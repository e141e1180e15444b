"""URDF generated from the robot description (config/robot.yaml is the source of truth).

ROS-free: numpy and the standard library. `python -m ebert_control.model.urdf` writes or
checks the URDF that ebert_description installs (`--output FILE`, `--check FILE`).

Frames (REP 103: x forward, y left, z up; REP 105: odom -> base_link comes from the state
estimate, not from this file):

- `base_link`, the root: the trunk frame, centre between the four shoulder axes and 0.02 m
  above them. It carries no inertia (KDL, hence robot_state_publisher, refuses a root link
  with one); the trunk's mass sits on `trunk`, fixed to it with the identity.
- `trunk`: trunk mass, COM and inertia about the COM, the trunk box (visual and collision).
- `imu_link`: fixed, at the description's imu_mount.
- per leg `<leg>` in fr, fl, hr, hl: base_link -> joint `<leg>_shoulder` (revolute, axis
  +x on the right legs and -x on the left, so a positive angle is adduction on both sides)
  -> link `<leg>_shoulder_link` (the radial hip offset, a cylinder) -> joint `<leg>_hip`
  (revolute about +y) -> link `<leg>_thigh` (cylinder) -> joint `<leg>_knee` (revolute
  about +y) -> link `<leg>_shank` (cylinder) -> fixed joint `<leg>_foot_fixed` -> link
  `<leg>_foot` (a sphere centred on the foot point).

Angle conventions. The URDF joints are anatomical: `<leg>_hip` is the thigh angle relative
to the trunk and `<leg>_knee` the shank angle relative to the thigh. The robot's
coordinates (motor_states, link_states, every node) measure the shank relative to the
trunk, so a URDF knee angle is q_knee - q_hip (`to_urdf_joints`); the derived joint-zero
offsets are folded into the joint origins, so URDF angle 0 is robot coordinate 0 (at the
standing posture the feet are under the hip axes). Velocities map the same way; torques
map by the transpose inverse (the anatomical hip torque is tau_hip + tau_knee).
"""
from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..robot import JOINT_NAMES, LEGS, N_JOINTS, Robot

if TYPE_CHECKING:
    import pinocchio as pin


# ---- robot coordinates <-> URDF joint values ------------------------------------------------
def to_urdf_joints(q: np.ndarray) -> np.ndarray:
    """Robot coordinates (12,) -> URDF joint values in the same order (knee relative to thigh).
    Positions and velocities alike (the map is linear)."""
    q = np.asarray(q, dtype=float).reshape(4, 3).copy()
    q[:, 2] = q[:, 2] - q[:, 1]
    return q.reshape(N_JOINTS)


def from_urdf_joints(qu: np.ndarray) -> np.ndarray:
    """URDF joint values (12,) -> robot coordinates (knee relative to the trunk)."""
    q = np.asarray(qu, dtype=float).reshape(4, 3).copy()
    q[:, 2] = q[:, 2] + q[:, 1]
    return q.reshape(N_JOINTS)


def to_urdf_efforts(tau: np.ndarray) -> np.ndarray:
    """Robot-coordinate torques (12,) -> URDF joint torques: the same power at every
    velocity (tau_u = A^-T tau with q_u = A q), so the anatomical hip torque is tau_hip + tau_knee."""
    t = np.asarray(tau, dtype=float).reshape(4, 3).copy()
    t[:, 1] = t[:, 1] + t[:, 2]
    return t.reshape(N_JOINTS)


# ---- generation -----------------------------------------------------------------------------
def _f(x: float) -> str:
    x = float(x)
    return "0" if x == 0.0 else repr(x)          # shortest text that reads back exactly


def _xyz(v: Iterable[float]) -> str:
    return " ".join(_f(x) for x in v)


def _inertial(mass: float, com: Iterable[float], inertia: Iterable[float]) -> str:
    ixx, iyy, izz = inertia
    return (f'    <inertial>\n      <origin xyz="{_xyz(com)}" rpy="0 0 0"/>\n      <mass value="{_f(mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
            f'    </inertial>\n')


def _geometry(tag: str, origin_xyz: Iterable[float], shape: str, material: str) -> str:
    mat = f'\n      <material name="{material}"/>' if tag == "visual" else ""
    return (f'    <{tag}>\n      <origin xyz="{_xyz(origin_xyz)}" rpy="0 0 0"/>\n'
            f'      <geometry>{shape}</geometry>{mat}\n    </{tag}>\n')


def _link(name: str, inertial: str = "", shape: str = "", at: Iterable[float] = (0.0, 0.0, 0.0),
          material: str = "") -> str:
    if not inertial and not shape:
        return f'  <link name="{name}"/>\n'
    body = inertial
    if shape:
        body += _geometry("visual", at, shape, material) + _geometry("collision", at, shape, material)
    return f'  <link name="{name}">\n{body}  </link>\n'


# kg per leg segment (shoulder link, thigh, shank) when the description's sim_segment_mass is
# 0: the simulator's (sim/model.py mjcf), so that the URDF in MuJoCo or Pinocchio weighs
# what the project's MuJoCo model weighs (MuJoCo refuses massless moving bodies)
SEGMENT_MASS = 0.02


def _segment_inertial(mass: float, length: float) -> str:
    """A leg segment's inertial as the simulator's MJCF has it: a thin rod along -z (its COM
    at the middle), or, length 0, a point mass with a token inertia at the link origin."""
    if mass <= 0.0:
        return ""                                  # massless leg (the analysis model)
    if length == 0.0:
        return _inertial(mass, (0.0, 0.0, 0.0), (1e-6, 1e-6, 1e-6))
    i = mass * length * length / 12.0              # thin rod about its centre
    return _inertial(mass, (0.0, 0.0, -length / 2), (i, i, 1e-7))


def urdf_limits(robot: Robot, position_limits: Any = None) -> dict[str, tuple[float, float, float, float]]:
    """{shoulder, hip, knee}: (lower, upper, effort, velocity) of the URDF's anatomical joints.

    Positions: the bridge's position limits (config/bridge.yaml safety.position_limits, robot
    coordinates, whose 0 is the URDF's 0); the URDF knee (q_knee - q_hip) spans what the
    two boxes allow, [knee_lo - hip_hi, knee_hi - hip_lo]. Effort: the joint torque limit
    (joint_max_torque, the spring-deflection limit on commands); the anatomical hip torque is
    tau_hip + tau_knee, so twice that. Velocity: the motors' max_velocity; the anatomical knee
    velocity is qd_knee - qd_hip, so twice that."""
    if position_limits is None:
        from .. import config

        position_limits = config.load("bridge").safety.position_limits
    sh, hip, knee = position_limits.shoulder, position_limits.hip, position_limits.knee
    t, v = robot.joint_max_torque, robot.motor_max_velocity
    return {"shoulder": (sh[0], sh[1], t, v), "hip": (hip[0], hip[1], 2 * t, v),
            "knee": (knee[0] - hip[1], knee[1] - hip[0], t, 2 * v)}


def _joint(name: str, kind: str, parent: str, child: str, xyz: Iterable[float], rpy: Iterable[float],
           axis: Iterable[float] | None = None, limit: str = "") -> str:
    extra = f'\n    <axis xyz="{_xyz(axis)}"/>' if axis is not None else ""
    extra += f"\n    {limit}" if limit else ""
    return (f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{_xyz(xyz)}" rpy="{_xyz(rpy)}"/>{extra}\n  </joint>\n')


def segment_mass_of(robot: Robot, segment_mass: float | None = None) -> float:
    """The URDF's mass per leg segment: given, else the description's sim_segment_mass, else
    (that is 0) the simulator's SEGMENT_MASS."""
    if segment_mass is not None:
        return segment_mass
    return robot.sim_segment_mass if robot.sim_segment_mass > 0.0 else SEGMENT_MASS


def generate(robot: Robot, segment_mass: float | None = None, source: str = "config/robot.yaml and config/bridge.yaml",
             position_limits: Any = None) -> str:
    """URDF text. segment_mass: kg on each shoulder link, thigh and shank (segment_mass_of:
    default the simulator's; 0 gives the analysis model's massless legs, which MuJoCo cannot
    load). position_limits: default config/bridge.yaml's (urdf_limits)."""
    seg = segment_mass_of(robot, segment_mass)
    off = robot.zero_offset
    vis = robot.visual
    r_seg, r_foot = vis["segment_radius"], vis["foot_radius"]
    base = robot.frames["base"]
    lim = {j: f'<limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" velocity="{_f(vel)}"/>'
           for j, (lo, hi, effort, vel) in urdf_limits(robot, position_limits).items()}
    out = ['<?xml version="1.0"?>\n',
           f"<!-- Generated from {source} by `python -m ebert_control.model.urdf`: do not edit.\n"
           "     Joint angles are anatomical (the knee is the shank relative to the thigh); the robot's\n"
           "     coordinates measure the shank relative to the trunk: knee_urdf = q_knee - q_hip.\n"
           "     Limits: the bridge's position limits, the joint torque and motor velocity limits, in those\n"
           f"     coordinates. Leg segments: {_f(seg)} kg each, as the simulator's MuJoCo model. -->\n",
           f'<robot name="{robot.name}">\n',
           # MuJoCo's URDF import: take the inertials as written (a massless link, a foot, would
           # otherwise get a mass from its geometry's volume) and draw the collision geometry only
           '  <mujoco><compiler inertiafromgeom="false" discardvisual="true" angle="radian"/></mujoco>\n',
           '  <material name="trunk"><color rgba="0.25 0.35 0.55 1"/></material>\n',
           '  <material name="leg"><color rgba="0.75 0.75 0.75 1"/></material>\n',
           '  <material name="foot"><color rgba="0.1 0.1 0.1 1"/></material>\n',
           _link(base),
           _link("trunk", _inertial(robot.trunk_mass, robot.trunk_com, np.diag(robot.trunk_inertia_com)),
                 f'<box size="{_xyz(vis["trunk_box"])}"/>', (0.0, 0.0, robot.legs[0].shoulder[2]), "trunk"),
           _joint("trunk_fixed", "fixed", base, "trunk", (0, 0, 0), (0, 0, 0)),
           _link(robot.frames["imu"]),
           _joint("imu_fixed", "fixed", base, robot.frames["imu"], robot.imu_xyz, robot.imu_rpy)]

    def cylinder(length: float) -> str:
        return f'<cylinder radius="{_f(r_seg)}" length="{_f(length)}"/>'

    for leg, geo in zip(LEGS, robot.legs, strict=True):
        out += [
            _joint(f"{leg}_shoulder", "revolute", base, f"{leg}_shoulder_link", geo.shoulder,
                   (geo.side * off[0], 0, 0), (geo.side, 0, 0), lim["shoulder"]),
            _link(f"{leg}_shoulder_link", _segment_inertial(seg, 0.0), cylinder(robot.hip_offset),
                  (0, 0, -robot.hip_offset / 2), "leg"),
            _joint(f"{leg}_hip", "revolute", f"{leg}_shoulder_link", f"{leg}_thigh", (0, 0, -robot.hip_offset),
                   (0, off[1], 0), (0, 1, 0), lim["hip"]),
            _link(f"{leg}_thigh", _segment_inertial(seg, robot.thigh), cylinder(robot.thigh),
                  (0, 0, -robot.thigh / 2), "leg"),
            _joint(f"{leg}_knee", "revolute", f"{leg}_thigh", f"{leg}_shank", (0, 0, -robot.thigh),
                   (0, off[2] - off[1], 0), (0, 1, 0), lim["knee"]),
            _link(f"{leg}_shank", _segment_inertial(seg, robot.shank), cylinder(robot.shank),
                  (0, 0, -robot.shank / 2), "leg"),
            _joint(f"{leg}_foot_fixed", "fixed", f"{leg}_shank", f"{leg}_foot", (0, 0, -robot.shank), (0, 0, 0)),
            _link(f"{leg}_foot", "", f'<sphere radius="{_f(r_foot)}"/>', (0, 0, 0), "foot"),
        ]
    out.append("</robot>\n")
    return "".join(out)


# ---- checking a URDF against the description ---------------------------------------------
def verify(text: str, robot: Robot, samples: int = 20, seed: int = 0, segment_mass: float | None = None) -> list[str]:
    """What in URDF `text` disagrees with the description (empty: nothing). Checked: the
    tree (root base_link without inertia, imu_link, the 12 joints by name, type and axis),
    the feet by forward kinematics against the closed form at `samples` random joint
    configurations (to 1e-9 m), the total mass (trunk and 12 segments of segment_mass_of),
    the COM of massless legs, imu_link's pose, and the segment and foot sizes."""
    import pinocchio as pin

    from .kinematics import leg_fk

    problems: list[str] = []
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        return [f"not XML: {exc}"]
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    children = set()
    for name, joint in joints.items():
        child = _attribute(joint, "child", "link")
        if child is None:
            problems.append(f"joint {name}: no <child link=...>")
        children.add(child)
    roots = [n for n in links if n not in children]
    base = robot.frames["base"]
    if roots != [base]:
        problems.append(f"root links {roots}, expected [{base!r}]")
    elif links[base].find("inertial") is not None:
        problems.append(f"root link {base} has an inertia (robot_state_publisher's KDL refuses it)")
    for name in (robot.frames["imu"], *(f"{leg}_foot" for leg in LEGS)):
        if name not in links:
            problems.append(f"link {name} missing")
    for name in JOINT_NAMES:
        j = joints.get(name)
        if j is None:
            problems.append(f"joint {name} missing")
            continue
        if j.get("type") not in ("revolute", "continuous"):
            problems.append(f"joint {name} is {j.get('type')}, not revolute")
        xyz = _attribute(j, "axis", "xyz")
        axis = np.array([float(x) for x in xyz.split()]) if xyz is not None else None
        side = robot.legs[LEGS.index(name[:2])].side
        want = np.array([side, 0, 0]) if name.endswith("shoulder") else np.array([0.0, 1.0, 0.0])
        if axis is None or not np.allclose(axis, want):
            problems.append(f"joint {name} axis {axis}, expected {want}")
    if problems:
        return problems
    for leg in LEGS:
        for seg, length in (("shoulder_link", robot.hip_offset), ("thigh", robot.thigh), ("shank", robot.shank)):
            have = _attribute(links[f"{leg}_{seg}"], "visual/geometry/cylinder", "length")
            if have is None or abs(float(have) - length) > 1e-9:
                problems.append(f"link {leg}_{seg}: cylinder length {have}, the description says {length}")
    try:
        model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    except Exception as exc:  # noqa: BLE001 - Pinocchio raises plain RuntimeError/ValueError
        return problems + [f"Pinocchio cannot build it: {exc}"]
    data = model.createData()
    idx = [model.joints[model.getJointId(n)].idx_q for n in JOINT_NAMES]
    feet = [model.getFrameId(f"{leg}_foot") for leg in LEGS]
    shoulders = np.array([leg.shoulder for leg in robot.legs])
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(samples):
        q = np.zeros(N_JOINTS) if k == 0 else rng.uniform(-0.8, 0.8, N_JOINTS)
        config = pin.neutral(model)                # trunk at the origin, level
        config[idx] = to_urdf_joints(q)
        pin.framesForwardKinematics(model, data, config)
        got = np.array([data.oMf[f].translation for f in feet])
        worst = max(worst, float(np.abs(got - (shoulders + leg_fk(robot, q)[0])).max()))
    if worst > 1e-9:
        problems.append(f"feet by forward kinematics differ from the description's kinematics by up to {worst:.3g} m")
    mass = pin.computeTotalMass(model)
    seg_mass = segment_mass_of(robot, segment_mass)
    want_mass = robot.trunk_mass + 3 * len(LEGS) * seg_mass
    if abs(mass - want_mass) > 1e-9:
        problems.append(f"total mass {mass:.6g} kg, the description with {seg_mass:g} kg segments says "
                        f"{want_mass:.6g} kg")
    if seg_mass == 0.0:
        pin.centerOfMass(model, data, pin.neutral(model))
        if np.abs(data.com[0] - robot.trunk_com).max() > 1e-9:
            problems.append(f"COM {data.com[0]}, the description says {robot.trunk_com}")
    imu = model.frames[model.getFrameId(robot.frames["imu"])].placement
    want_imu = pin.SE3(pin.rpy.rpyToMatrix(*robot.imu_rpy), np.array(robot.imu_xyz))
    if not imu.isApprox(want_imu, 1e-9):
        problems.append(f"{robot.frames['imu']} at {imu.translation}, the description says {robot.imu_xyz}")
    return problems


def _attribute(element: ET.Element, path: str, name: str) -> str | None:
    """Attribute `name` of the sub-element at `path`, None when either is missing."""
    sub = element.find(path)
    return None if sub is None else sub.get(name)


# ---- Pinocchio ------------------------------------------------------------------------------
def pinocchio_model(robot: Robot, floating: bool = True, segment_mass: float = 0.0) -> tuple[pin.Model, pin.Data]:
    """(model, data) of Pinocchio built from the generated URDF; free-flyer base if floating.
    segment_mass 0 (default): the analysis model's massless legs (model/conservative.py);
    None: the published URDF's (segment_mass_of)."""
    import pinocchio as pin

    text = generate(robot, segment_mass)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer()) if floating else pin.buildModelFromXML(text)
    return model, model.createData()


def pinocchio_configuration(model: pin.Model, position: ArrayLike, rotation: ArrayLike, q: np.ndarray) -> np.ndarray:
    """Pinocchio configuration vector from a trunk pose (position, 3x3 rotation) and robot q (12,)."""
    import pinocchio as pin

    config = np.zeros(model.nq)
    config[:3] = position
    config[3:7] = pin.Quaternion(np.asarray(rotation)).coeffs()
    for name, value in zip(JOINT_NAMES, to_urdf_joints(q), strict=True):
        config[model.joints[model.getJointId(name)].idx_q] = value
    return config


# ---- command line ---------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    from ..robot import load
    from ..schema import ConfigError

    p = argparse.ArgumentParser(prog="python -m ebert_control.model.urdf",
                                description="Write or check the URDF generated from the robot description.")
    p.add_argument("--robot", default=None, help="robot description YAML (default: config/robot.yaml)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--output", default="", help="write the URDF here (default: stdout)")
    g.add_argument("--check", default="", help="exit 2 unless this file equals the generated URDF "
                                               "and agrees with the description")
    args = p.parse_args(argv)
    try:
        robot = load(args.robot)
    except ConfigError as exc:
        print(f"urdf: {exc}", file=sys.stderr)
        return 2
    text = generate(robot)
    if args.check:
        path = Path(args.check)
        try:
            have = path.read_text()
        except OSError as exc:
            print(f"urdf: {path}: cannot read: {exc.strerror}", file=sys.stderr)
            return 2
        problems = verify(have, robot)
        if problems:
            print(f"urdf: {path}: does not match the robot description: {problems[0]}"
                  + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""), file=sys.stderr)
            return 2
        if have != text:
            # strict=False: the shorter text's "" sentinel differs from the longer one's line there
            lines = zip(have.splitlines() + [""], text.splitlines() + [""], strict=False)
            line = next(i for i, (a, b) in enumerate(lines, 1) if a != b)
            print(f"urdf: {path}: line {line} differs from the URDF generated from the robot description; "
                  f"regenerate it with `python -m ebert_control.model.urdf --output {path}`", file=sys.stderr)
            return 2
        return 0
    if args.output:
        out = Path(args.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(out.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(out)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
