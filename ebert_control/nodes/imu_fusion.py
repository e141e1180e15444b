"""imu_fusion: trunk orientation, twist and pose from the IMU and the leg kinematics.

Subscribes imu/data_raw, link_states and control_signal. The Mahony filter
(estimation/attitude.py) turns gyro + accelerometer into the orientation of imu_link; the
leg odometry of the feet in contact gives the linear velocity with the filter's
bias-corrected angular rate, both in base_link through the IMU mounting rotation of
robot.yaml (imu_mount.rpy). Publishes imu/data (imu_link; orientation filled, covariances
from the stated error bounds), trunk/twist (base_link) at 1 kHz and trunk/pose (odom,
base_link's position integrated from the twist: it drifts) at 100 Hz.

Bad input: an IMU sample with a NaN or inf or out of range is skipped and counted, and so
is a link_states sample with a non-finite value; the next good sample goes on from there.
Every input's age is checked against max_age by its stamp (imu/data_raw and link_states):
no twist from an old one (the bridge does not publish the samples the sensor board flags
as not valid: they age). A stamp ahead of the node's clock (beyond
staleness.AHEAD_TOLERANCE_NS) or older than max_age is rejected and counted
(`stamps_rejected`, in the diagnostics): a rejected IMU sample is not taken (no filter update),
a rejected link sample gives no twist. An estimate that is not finite (twist, orientation) is
not published (trunk/twist and imu/data have no validity flag), counted
(`outputs_not_finite`), and reported stale; the pose is not integrated from it. Feet in
contact: in STEP the legs whose step bit is set (control_signal's step_bits) swing, the
odometry uses the others; all four otherwise.
"""
from __future__ import annotations

import math
import sys

import numpy as np
from ebert_msgs.msg import ControlSignal
from geometry_msgs.msg import PoseStamped, TwistStamped
from sensor_msgs.msg import Imu, JointState

from ..estimation.attitude import NOT_FINITE, SKIPPED, ImuAttitude, quat_multiply
from ..estimation.trunk_velocity import LegOdometry
from ..model.kinematics import rot_rpy
from ..pipeline import stance
from ..robot import from_settings as robot_from_settings
from .configuration import load_config
from .parameters import declare, guard
from .staleness import Latest, NowNs, StaleReporter, StampCheck
from .startup import run
from .streams import StreamNode, stream_publisher, stream_subscription
from .wire import WireError, control_signal_codec, imu_codec, joint_state_codec, raw_imu_codec, twist_codec


class ImuFusionNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("imu_fusion", **kwargs)
        self._now = NowNs(self)
        declare(self, "imu_fusion")          # the *_stddev: 1-sigma figures behind the published covariances
        guard(self, "imu_fusion")
        robot = robot_from_settings(load_config(self, "robot", "robot_config"))
        self.frames = robot.frames
        mount = rot_rpy(robot.imu_rpy)          # imu_link -> base_link: v_base = R v_imu
        # the estimate stages (ebert_control/pipeline.py): attitude, trunk velocity
        self.attitude = ImuAttitude(self.get_parameter("kp").value, self.get_parameter("ki").value, mount)
        self.filter = self.attitude.filter
        self.odometry = LegOdometry(robot)
        self._position = (0.0, 0.0, float(robot.standing_height))     # odom, floats (1 kHz path)
        self.imu = Latest()
        self._last_link_t = None
        self._mount = self.attitude.mount        # None: the identity, no rotation on the 1 kHz path
        self._base_in_imu = _quat_from_matrix(mount.T)
        self.imu_skipped = 0
        self.link_skipped = 0
        self._stance = None                      # None: all four feet in contact
        self._c_signal = control_signal_codec()
        self.pub_imu = stream_publisher(self, Imu, "imu/data")
        self.pub_twist = stream_publisher(self, TwistStamped, "trunk/twist")
        self.pub_pose = stream_publisher(self, PoseStamped, "trunk/pose")
        stream_subscription(self, Imu, "imu/data_raw", self._on_imu)
        stream_subscription(self, JointState, "link_states", self._on_link)
        stream_subscription(self, ControlSignal, "control_signal", self._on_signal)
        g = self.get_parameter
        def diag(v):
            return [v if i % 4 == 0 else 0.0 for i in range(9)]
        tilt, yaw = g("tilt_stddev").value ** 2, g("yaw_stddev").value ** 2
        covariances = {"orientation_covariance": [tilt, 0.0, 0.0, 0.0, tilt, 0.0, 0.0, 0.0, yaw],
                       "angular_velocity_covariance": diag(g("gyro_stddev").value ** 2),
                       "linear_acceleration_covariance": diag(g("accel_stddev").value ** 2)}
        # 1 kHz topics as serialized bytes (nodes/wire.py says why)
        self._c_raw = raw_imu_codec(robot.frames["imu"])
        self._c_link = joint_state_codec(effort=False)
        self._c_imu = imu_codec(robot.frames["imu"], covariances)
        self._c_twist = twist_codec(robot.frames["base"])
        self._pose = PoseStamped()
        self._pose.header.frame_id = robot.frames["odom"]
        self.reporter = StaleReporter(self, "imu_fusion", ("imu/data_raw", "link_states"))
        self._link_check = StampCheck()
        self.outputs_not_finite = 0
        self.reporter.extra = {"imu_samples_skipped": 0, "link_samples_skipped": 0, "stamps_rejected": 0,
                               "outputs_not_finite": 0}
        self._pose_count = 0
        self._pose_every = 10            # trunk/pose at 100 Hz: it drifts anyway, nobody closes a loop on it
        self._max_age_ns = int(self.get_parameter("max_age").value * 1e9)

    @property
    def stamps_rejected(self) -> int:
        """Input samples whose stamp was ahead of the node's clock or older than max_age."""
        return self.imu.check.rejected + self._link_check.rejected

    def _count(self) -> None:
        self.reporter.extra["stamps_rejected"] = self.stamps_rejected
        self.reporter.extra["outputs_not_finite"] = self.outputs_not_finite

    def _on_imu(self, data: bytes):
        try:
            sec, nanosec, gx, gy, gz, ax, ay, az = self._c_raw.decode(data)
        except WireError:
            return
        stamp = sec * 1_000_000_000 + nanosec
        if not self.imu.check.accept(self._now(), stamp, self._max_age_ns):
            self._count()                            # not taken: the IMU input ages
            return
        taken = self.attitude.update(stamp, gx, gy, gz, ax, ay, az)        # the attitude stage
        if taken == SKIPPED:
            # not finite, out of range or flagged by the board: no update, no output; the
            # IMU input ages, and after max_age the twist is not computed
            self.imu_skipped += 1
            self.reporter.extra["imu_samples_skipped"] = self.imu_skipped
            return
        if taken == NOT_FINITE:
            self.outputs_not_finite += 1             # not taken, not published: the IMU input ages
            self._count()
            return
        qw, qx, qy, qz = self.filter.q_tuple
        wx, wy, wz = self.attitude.rate
        self.imu.set(stamp, True)
        self.pub_imu.send(self._c_imu, sec, nanosec, qx, qy, qz, qw, wx, wy, wz, ax, ay, az)

    def _on_signal(self, data: bytes):
        try:
            *_, bits = self._c_signal.decode(data)
        except WireError:
            return
        # step bit set: that leg takes the step (swings); none set: all four in contact
        self._stance = stance(bits)

    def _on_link(self, data: bytes):
        now = self._now()
        imu = self.imu.get(now, self._max_age_ns)
        try:
            sec, nanosec, q, qd = self._c_link.decode(data)
            ql, qdl = q, qd                                 # tuples of floats (nodes/wire.py)
            total = sum(ql) + sum(qdl)
            link_ok = total - total == 0.0                  # NaN or inf: x - x is NaN
            if not link_ok:
                self.link_skipped += 1
                self.reporter.extra["link_samples_skipped"] = self.link_skipped
                cause = "link_states not finite"
            elif not self._link_check.accept(now, sec * 1_000_000_000 + nanosec, self._max_age_ns):
                self._count()
                link_ok = False
                cause = ("link_states stamped ahead of the clock" if "ahead" in self._link_check.last_reason
                         else "link_states too old")
        except WireError:
            link_ok, cause = False, "link_states undecodable"
        stale = imu is None or not link_ok
        if not stale:
            omega = self.attitude.omega
            vx, vy, vz = self.odometry.velocity(ql, qdl, omega, self._stance)       # the trunk velocity stage
            wx, wy, wz = omega
            if not math.isfinite(vx + vy + vz + wx + wy + wz):
                self.outputs_not_finite += 1         # never published as a valid twist
                self._count()
                stale, cause = True, "trunk twist not finite"
        self.reporter.update(stale, "imu/data_raw" if imu is None else cause if stale else "")
        if stale:
            return                                   # no twist from data we cannot trust
        self.pub_twist.send(self._c_twist, sec, nanosec, vx, vy, vz, wx, wy, wz)
        t = sec + nanosec * 1e-9
        if self._last_link_t is not None:
            h = min(max(t - self._last_link_t, 0.0), 0.02)
            m = self._mount                      # base_link -> imu_link (R^T), then the filter's imu_link -> odom
            if m is not None:
                vx, vy, vz = (m[0][0] * vx + m[1][0] * vy + m[2][0] * vz, m[0][1] * vx + m[1][1] * vy + m[2][1] * vz,
                              m[0][2] * vx + m[1][2] * vy + m[2][2] * vz)
            dx, dy, dz = self.filter.rotate(vx, vy, vz)
            px, py, pz = self._position
            self._position = (px + dx * h, py + dy * h, pz + dz * h)
        self._last_link_t = t
        self._pose_count += 1
        if self._pose_count % self._pose_every:
            return
        ps = self._pose
        ps.header.stamp.sec, ps.header.stamp.nanosec = sec, nanosec
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = self._position
        o = ps.pose.orientation
        o.w, o.x, o.y, o.z = self._base_orientation()
        self.pub_pose.publish(ps)


    def _base_orientation(self) -> tuple:
        """odom -> base_link: the filter's odom -> imu_link times imu_link -> base_link."""
        if self._mount is None:
            return self.filter.q_tuple
        return tuple(quat_multiply(self.filter.q_tuple, self._base_in_imu).tolist())


def _quat_from_matrix(r) -> tuple:
    """[w, x, y, z] of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        return (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2
    q = [0.0, 0.0, 0.0, 0.0]
    q[0] = (r[k, j] - r[j, k]) / s
    q[1 + i] = 0.25 * s
    q[1 + j] = (r[j, i] + r[i, j]) / s
    q[1 + k] = (r[k, i] + r[i, k]) / s
    return tuple(q)


def main(args=None) -> int:
    return run(ImuFusionNode, args)


if __name__ == "__main__":
    sys.exit(main())
