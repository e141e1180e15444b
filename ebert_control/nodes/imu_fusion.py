"""imu_fusion: trunk orientation, twist and pose from the IMU and the leg kinematics.

Subscribes imu/data_raw and link_states. The Mahony filter (estimation/attitude.py) turns
gyro + accelerometer into orientation; the feet-in-contact leg odometry (Pinocchio leg
model) gives the linear velocity with the filter's bias-corrected angular rate. Publishes
imu/data (orientation filled, covariances from the stated error bounds), trunk/twist
(base_link) at 1 kHz and trunk/pose (odom, position integrated from the twist: it
drifts) at 100 Hz.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import Imu, JointState

from ..estimation.attitude import Mahony
from ..estimation.trunk_velocity import LegOdometry
from ..robot import from_dict as robot_from_dict
from .common import Latest, NowNs, StaleReporter, StreamNode, load_config, run, stream_publisher, stream_subscription
from .wire import WireError, imu_codec, joint_state_codec, raw_imu_codec, twist_codec


class ImuFusionNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("imu_fusion", **kwargs)
        self._now = NowNs(self)
        self.declare_parameter("robot_config", "", ParameterDescriptor(description="YAML path", read_only=True))
        self.declare_parameter("max_age", 0.005, ParameterDescriptor(description="s: older inputs are stale"))
        self.declare_parameter("kp", 2.0, ParameterDescriptor(description="Mahony proportional gain, 1/s"))
        self.declare_parameter("ki", 1.0, ParameterDescriptor(description="Mahony integral gain, 1/s^2"))
        # 1-sigma figures behind the published covariances
        self.declare_parameter("tilt_stddev", 0.01, ParameterDescriptor(description="rad, roll/pitch"))
        self.declare_parameter("yaw_stddev", 1.0, ParameterDescriptor(description="rad: yaw is not observed"))
        self.declare_parameter("gyro_stddev", 0.01, ParameterDescriptor(description="rad/s"))
        self.declare_parameter("accel_stddev", 0.1, ParameterDescriptor(description="m/s^2"))
        robot = robot_from_dict(load_config(self, "robot", "robot_config"))
        self.frames = robot.frames
        self.filter = Mahony(self.get_parameter("kp").value, self.get_parameter("ki").value)
        self.odometry = LegOdometry(robot)
        self._position = (0.0, 0.0, float(robot.standing_height))     # odom, floats (1 kHz path)
        self.imu = Latest()
        self._last_imu_t = None
        self._last_link_t = None
        self._omega = (0.0, 0.0, 0.0)
        self.pub_imu = stream_publisher(self, Imu, "imu/data")
        self.pub_twist = stream_publisher(self, TwistStamped, "trunk/twist")
        self.pub_pose = stream_publisher(self, PoseStamped, "trunk/pose")
        stream_subscription(self, Imu, "imu/data_raw", self._on_imu)
        stream_subscription(self, JointState, "link_states", self._on_link)
        g = self.get_parameter
        diag = lambda v: [v if i % 4 == 0 else 0.0 for i in range(9)]  # noqa: E731
        covariances = {"orientation_covariance": [g("tilt_stddev").value ** 2, 0.0, 0.0, 0.0,
                                                  g("tilt_stddev").value ** 2, 0.0, 0.0, 0.0, g("yaw_stddev").value ** 2],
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
        self._pose_count = 0
        self._pose_every = 10            # trunk/pose at 100 Hz: it drifts anyway, nobody closes a loop on it
        self._max_age_ns = int(self.get_parameter("max_age").value * 1e9)

    def _on_imu(self, data: bytes):
        try:
            sec, nanosec, gx, gy, gz, ax, ay, az = self._c_raw.decode(data)
        except WireError:
            return
        t = sec + nanosec * 1e-9
        dt = 0.001 if self._last_imu_t is None else min(max(t - self._last_imu_t, 0.0), 0.02)
        self._last_imu_t = t
        qw, qx, qy, qz = self.filter.update_scalar(gx, gy, gz, ax, ay, az, dt)
        bx, by, bz = self.filter.bias_tuple
        wx, wy, wz = self._omega = (gx - bx, gy - by, gz - bz)
        self.imu.set(sec * 1_000_000_000 + nanosec, True)
        self.pub_imu.publish(self._c_imu.encode(sec, nanosec, qx, qy, qz, qw, wx, wy, wz, ax, ay, az))

    def _on_link(self, data: bytes):
        now = self._now()
        imu = self.imu.get(now, self._max_age_ns)
        try:
            sec, nanosec, q, qd = self._c_link.decode(data)
            link_ok = True
        except WireError:
            link_ok = False
        stale = imu is None or not link_ok
        self.reporter.update(stale, "imu/data_raw" if imu is None else "link_states")
        if stale:
            return                                   # no twist from data we cannot trust
        vx, vy, vz = self.odometry.velocity(q.tolist(), qd.tolist(), self._omega)
        wx, wy, wz = self._omega
        self.pub_twist.publish(self._c_twist.encode(sec, nanosec, vx, vy, vz, wx, wy, wz))
        t = sec + nanosec * 1e-9
        if self._last_link_t is not None:
            h = min(max(t - self._last_link_t, 0.0), 0.02)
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
        o.w, o.x, o.y, o.z = self.filter.q_tuple
        self.pub_pose.publish(ps)


def main(args=None) -> int:
    return run(ImuFusionNode, args)


if __name__ == "__main__":
    sys.exit(main())
