"""Recordings to and from the stack's bags (rosbag2, MCAP): motor_states (position theta,
velocity thetad, effort = the drives' torque feedback), link_states (position q, velocity qd)
and imu/data_raw (gyro, specific force), as the hardware bridge publishes them.

Reading aligns the streams on motor_states' header stamps (link and IMU samples
interpolated onto them), so a recording with its topics at slightly different instants is
one table. Writing uses the recorder's bag writer (recording/bag.py), stamps from the
recording's time; used to store the simulated identification runs as the robot's would be.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .springs import IdentificationError

TOPICS = {"motor_states": "sensor_msgs/msg/JointState", "link_states": "sensor_msgs/msg/JointState",
          "imu/data_raw": "sensor_msgs/msg/Imu"}
EPOCH = 1_700_000_000          # s: written recordings start here (a plausible wall-clock time)


@dataclass
class Recording:
    """What the robot's topics carry, one row per 1 kHz cycle, canonical joint order."""
    t: np.ndarray
    theta: np.ndarray          # motor positions (motor_states position)
    thetad: np.ndarray         # motor velocities (motor_states velocity)
    tau: np.ndarray            # drive torque feedback (motor_states effort)
    q: np.ndarray              # link positions (link_states position)
    qd: np.ndarray             # link velocities (link_states velocity)
    gyro: np.ndarray           # imu/data_raw angular velocity
    accel: np.ndarray          # imu/data_raw linear acceleration

    def __len__(self) -> int:
        return len(self.t)

    def cat(self, other: Recording) -> Recording:
        return Recording(*(np.concatenate([getattr(self, f.name), getattr(other, f.name)])
                           for f in dataclasses.fields(self)))


def _codecs(frame_id: str = "imu_link"):
    from ..nodes.wire import joint_state_codec, raw_imu_codec

    return joint_state_codec(), joint_state_codec(effort=False), raw_imu_codec(frame_id)


def write(path, rec: Recording, custom_data: dict | None = None, frame_id: str = "imu_link") -> Path:
    """Write `rec` as a bag at `path` (must not exist)."""
    from ..recording.bag import BagRecorder

    motor, link, imu = _codecs(frame_id)
    bag = BagRecorder(path, TOPICS, fsync=False, custom_data=custom_data)
    try:
        for i in range(len(rec)):
            t_ns = EPOCH * 1_000_000_000 + int(round(rec.t[i] * 1e9))
            sec, nsec = divmod(t_ns, 1_000_000_000)
            bag.write("motor_states", t_ns, motor.encode(sec, nsec, rec.theta[i], rec.thetad[i], rec.tau[i]))
            bag.write("link_states", t_ns, link.encode(sec, nsec, rec.q[i], rec.qd[i]))
            bag.write("imu/data_raw", t_ns, imu.encode(sec, nsec, *rec.gyro[i], *rec.accel[i]))
    finally:
        bag.close()
    if bag.failed:
        raise IdentificationError(f"writing {path} failed: {bag.failed}")
    return Path(path)


def read(paths) -> Recording:
    """The recording of one or more bags (the pieces of one run), aligned on motor_states."""
    from rosbags.rosbag2 import Reader

    from ..nodes.wire import WireError

    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    motor, link, imu = _codecs()
    raw = {"motor_states": [], "link_states": [], "imu/data_raw": []}
    for p in paths:
        with Reader(p) as reader:
            conns = [c for c in reader.connections if c.topic.lstrip("/") in raw]
            for conn, _t, data in reader.messages(connections=conns):
                raw[conn.topic.lstrip("/")].append(bytes(data))
    missing = [t for t in ("motor_states", "link_states") if len(raw[t]) < 2]
    if missing:
        raise IdentificationError(f"{', '.join(map(str, paths))}: no {' or '.join(missing)} messages "
                                  f"(the identification needs the motor and link streams)")
    try:
        m = motor.decode_many(raw["motor_states"])
        lk = link.decode_many(raw["link_states"])
        im = imu.decode_many(raw["imu/data_raw"]) if raw["imu/data_raw"] else None
    except WireError as exc:
        raise IdentificationError(f"{', '.join(map(str, paths))}: {exc}") from None

    sec0 = int(m[0].min())                       # stamps relative to it: a double keeps ns then

    def stamps(fields):
        return (fields[0].astype(np.int64) - sec0).astype(float) + fields[1].astype(float) * 1e-9

    t = stamps(m)
    order = np.argsort(t, kind="stable")
    t = t[order]
    theta, thetad, tau = (m[k][order] for k in (2, 3, 4))

    def onto(ts, vals):
        o = np.argsort(ts, kind="stable")
        vals = np.asarray(vals, float).reshape(len(ts), -1)[o]
        return np.column_stack([np.interp(t, ts[o], vals[:, j]) for j in range(vals.shape[1])])

    tl = stamps(lk)
    q, qd = onto(tl, lk[2]), onto(tl, lk[3])
    if im is not None:
        ti = stamps(im)
        gyro, accel = onto(ti, np.column_stack(im[2:5])), onto(ti, np.column_stack(im[5:8]))
    else:
        gyro, accel = np.zeros((len(t), 3)), np.full((len(t), 3), np.nan)
    return Recording(t - t[0], theta, thetad, tau, q, qd, gyro, accel)


def custom_data(path) -> dict:
    """The bag's metadata.yaml custom_data ({} when none)."""
    import yaml

    info = yaml.safe_load((Path(path) / "metadata.yaml").read_text()).get("rosbag2_bagfile_information") or {}
    return info.get("custom_data") or {}
