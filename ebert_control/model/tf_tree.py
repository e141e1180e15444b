"""The transforms a URDF's joints make, parent link -> child link, from joint values (Pinocchio).

ROS-free: what robot_state_publisher computes, for the state_publisher node and for the
tests and tools that rebuild frames from recorded transforms. A transform is
(parent, child, translation (3,), quaternion (x, y, z, w)).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

MOVABLE = ("revolute", "continuous", "prismatic")

Transform = tuple[str, str, np.ndarray, np.ndarray]      # parent, child, translation, quaternion (x, y, z, w)


def _required(element: ET.Element, name: str) -> str:
    value = element.get(name)
    if value is None:
        raise ValueError(f"URDF <{element.tag}> without a {name}")
    return value


def _link(joint: ET.Element, tag: str) -> str:
    sub = joint.find(tag)
    link = None if sub is None else sub.get("link")
    if link is None:
        raise ValueError(f"URDF joint {joint.get('name')}: no <{tag} link=...>")
    return link


class TransformTree:
    def __init__(self, urdf_text: str):
        import pinocchio as pin

        self.pin = pin
        root = ET.fromstring(urdf_text)
        self.joints = [(_required(j, "name"), j.get("type"), _link(j, "parent"), _link(j, "child"))
                       for j in root.findall("joint")]
        self.model = pin.buildModelFromXML(urdf_text)          # fixed base: base_link is the origin
        self.data = self.model.createData()
        self.movable = [(n, p, c) for n, t, p, c in self.joints if t in MOVABLE]
        self.fixed = [(n, p, c) for n, t, p, c in self.joints if t not in MOVABLE]
        self.names = tuple(n for n, _, _ in self.movable)
        self._idx = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in self.names], dtype=int)
        self._frame: dict[str, int] = {}
        for _, _, parent, child in self.joints:
            for link in (parent, child):
                if link not in self._frame:
                    self._frame[link] = self.model.getFrameId(link, pin.BODY)
        self._config = pin.neutral(self.model)
        # a movable joint's transform = (parent link in its joint)^-1 * liMi * (child link in its joint)
        self._moving_parts = []
        for name, parent, child in self.movable:
            jid = self.model.getJointId(name)
            self._moving_parts.append((jid, self.model.frames[self._frame[parent]].placement.inverse(),
                                       self.model.frames[self._frame[child]].placement))

    def _relative(self, pairs: list[tuple[str, str, str]]) -> list[Transform]:
        oMf = self.data.oMf
        out = []
        for _, parent, child in pairs:
            m = oMf[self._frame[parent]].actInv(oMf[self._frame[child]])
            out.append((parent, child, m.translation.copy(), self.pin.Quaternion(m.rotation).coeffs().copy()))
        return out

    def static(self) -> list[Transform]:
        """The fixed joints' transforms (constant)."""
        self.pin.framesForwardKinematics(self.model, self.data, self._config)
        return self._relative(self.fixed)

    def moving(self, values: ArrayLike) -> list[Transform]:
        """The movable joints' transforms for joint values in the order of `names` (URDF convention)."""
        config = self._config.copy()
        config[self._idx] = values
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, config)
        limi = self.data.liMi
        out = []
        for (_, parent, child), (jid, parent_inv, child_in_joint) in zip(self.movable, self._moving_parts, strict=True):
            m = parent_inv * limi[jid] * child_in_joint
            out.append((parent, child, m.translation.copy(), pin.Quaternion(m.rotation).coeffs().copy()))
        return out


def compose(transforms: dict, target: str, source: str = "base_link") -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation (3x3) of frame `target` in `source` from {child: (parent, t, q_xyzw)}."""
    chain = []
    frame = target
    while frame != source:
        if frame not in transforms:
            raise KeyError(f"no transform to {frame!r} on the way from {target!r} to {source!r}")
        parent, t, q = transforms[frame]
        chain.append((np.asarray(t, dtype=float), quaternion_matrix(q)))
        frame = parent
    p, r = np.zeros(3), np.eye(3)
    for t, rot in reversed(chain):
        p, r = p + r @ t, r @ rot
    return p, r


def quaternion_matrix(q: Iterable[float]) -> np.ndarray:
    """3x3 rotation of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
