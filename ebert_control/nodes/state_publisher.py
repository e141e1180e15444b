"""state_publisher: the robot for RViz, Foxglove and bags: robot_description, joint_states, /tf
and /tf_static.

Subscribes link_states, joint_torques and trunk/pose (the 1 kHz and 100 Hz streams; their
callbacks only keep the newest bytes, so in a composed graph the 1 kHz path gains two
stores). A timer at `rate` (100 Hz) does the work off that path:
- joint_states (sensor_msgs/JointState) in the URDF's joint names and convention: the
  knee relative to the thigh (knee = q_knee - q_hip), velocities alike, efforts mapped so
  that the power is the same (hip = tau_hip + tau_knee); effort empty while joint_torques
  is older than `max_age` behind link_states. Stamp: the link_states sample's.
- /tf: odom -> base_link from imu_fusion's trunk/pose (a new pose only), and with
  publish_model the leg joints' transforms from the URDF by Pinocchio, as
  robot_state_publisher computes them from joint_states; published as serialized bytes
  (tf_codec), one TFMessage per tick.
- with publish_model: robot_description (std_msgs/String, reliable, transient local: the
  URDF generated from the robot description) and /tf_static once (trunk, imu_link, feet).

publish_model:=false leaves robot_description, the leg transforms and /tf_static to
robot_state_publisher (an apt-installed Jazzy: ebert_description's description.launch.py).
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped, TransformStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..model.tf_tree import TransformTree
from ..model.urdf import generate, to_urdf_efforts, to_urdf_joints
from ..robot import JOINT_NAMES
from ..robot import from_settings as robot_from_settings
from .configuration import StartupError, load_config
from .parameters import declare, guard
from .startup import run
from .streams import LATCHED_QOS, StreamNode, stream_subscription
from .wire import WireError, joint_state_codec


def tf_codec(pairs):
    """TFMessage of fixed (parent, child) frame pairs as serialized bytes (nodes/wire.py's Codec):
    encode(sec, nanosec, tx, ty, tz, qx, qy, qz, qw, ... per transform). Building and publishing
    13 typed TransformStamped took most of a tick (about 1.7 of 2.4 ms on this loaded machine)."""
    from tf2_msgs.msg import TFMessage

    from .wire import Codec

    proto = TFMessage()
    fields = {}
    for i, (parent, child) in enumerate(pairs):
        ts = TransformStamped()
        ts.header.frame_id, ts.child_frame_id = parent, child
        proto.transforms.append(ts)
        p = f"transforms[{i}]"
        fields[f"{p}.header.stamp.sec"] = ("i", 0)
        fields[f"{p}.header.stamp.nanosec"] = ("I", 0)
        for group, axes in (("translation", "xyz"), ("rotation", "xyzw")):
            for a in axes:
                fields[f"{p}.transform.{group}.{a}"] = ("d", 0)
    return Codec(TFMessage, proto, fields)


# as tf2_ros' TransformBroadcaster and StaticTransformBroadcaster
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = LATCHED_QOS


class StatePublisherNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("state_publisher", **kwargs)
        from tf2_msgs.msg import TFMessage

        self._TFMessage = TFMessage
        declare(self, "state_publisher")
        guard(self, "state_publisher")
        rate = float(self.get_parameter("rate").value)
        robot = robot_from_settings(load_config(self, "robot", "robot_config"))
        prefix = self.get_parameter("frame_prefix").value
        self._frame = lambda name: prefix + name
        self.frames = {k: self._frame(v) for k, v in robot.frames.items()}
        self.publish_model = bool(self.get_parameter("publish_model").value)
        self.urdf = generate(robot)
        self.tree = TransformTree(self.urdf)
        if self.tree.names != JOINT_NAMES:
            raise StartupError(f"URDF movable joints {self.tree.names} are not the robot's {JOINT_NAMES}")
        self._c_link = joint_state_codec(effort=False)
        self._c_tau = joint_state_codec(position=False, velocity=False)
        self._c_out = joint_state_codec()
        self._c_out_no_effort = joint_state_codec(effort=False)
        legs = [(self._frame(p), self._frame(c)) for _, p, c in self.tree.movable]
        odom = [(self.frames["odom"], self.frames["base"])]
        self._c_tf = {(True, False): tf_codec(legs), (False, True): tf_codec(odom), (True, True): tf_codec(legs + odom)}
        self._link = self._tau = self._pose = None
        self._done_link = self._done_pose = None
        self.published = 0
        self.pub_joints = self.create_publisher(JointState, "joint_states", 10)
        self.pub_tf = self.create_publisher(TFMessage, "/tf", TF_QOS)
        if self.publish_model:
            self.pub_description = self.create_publisher(String, "robot_description", LATCHED_QOS)
            self.pub_description.publish(String(data=self.urdf))
            self.pub_static = self.create_publisher(TFMessage, "/tf_static", TF_STATIC_QOS)
            self.pub_static.publish(TFMessage(transforms=self._transforms(self.tree.static(),
                                                                          self.get_clock().now().to_msg())))
        stream_subscription(self, JointState, "link_states", self._on_link)
        stream_subscription(self, JointState, "joint_torques", self._on_tau)
        stream_subscription(self, PoseStamped, "trunk/pose", self._on_pose)
        self.create_timer(1.0 / rate, self._tick)
        self._max_age_ns = int(float(self.get_parameter("max_age").value) * 1e9)

    # the stream callbacks keep the newest bytes: nothing else on the 1 kHz path
    def _on_link(self, data):
        self._link = data

    def _on_tau(self, data):
        self._tau = data

    def _on_pose(self, data):
        self._pose = data

    def _transforms(self, items, stamp):
        out = []
        for parent, child, t, q in items:
            ts = TransformStamped()
            ts.header.stamp = stamp
            ts.header.frame_id, ts.child_frame_id = self._frame(parent), self._frame(child)
            tr, rot = ts.transform.translation, ts.transform.rotation
            tr.x, tr.y, tr.z = float(t[0]), float(t[1]), float(t[2])
            rot.x, rot.y, rot.z, rot.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
            out.append(ts)
        return out

    def _tick(self):
        values: list = []
        legs = odom = False
        link, pose = self._link, self._pose
        if link is not None and link is not self._done_link:
            self._done_link = link
            try:
                sec, nanosec, q, qd = self._c_link.decode(link)
            except WireError:
                sec = None
            if sec is not None:
                position, velocity = to_urdf_joints(q), to_urdf_joints(qd)
                effort = None
                if self._tau is not None:
                    try:
                        tsec, tns, tau = self._c_tau.decode(self._tau)
                        if abs((sec - tsec) * 1_000_000_000 + nanosec - tns) <= self._max_age_ns:
                            effort = to_urdf_efforts(tau)
                    except WireError:
                        pass
                if effort is None:
                    self.pub_joints.publish(self._c_out_no_effort.encode(sec, nanosec, position, velocity))
                else:
                    self.pub_joints.publish(self._c_out.encode(sec, nanosec, position, velocity, effort))
                if self.publish_model:
                    legs = True
                    for _, _, t, r in self.tree.moving(position):
                        values += (sec, nanosec, t[0], t[1], t[2], r[0], r[1], r[2], r[3])
        if pose is not None and pose is not self._done_pose:
            self._done_pose = pose
            p = deserialize_message(pose, PoseStamped)
            o, x = p.pose.orientation, p.pose.position
            values += (p.header.stamp.sec, p.header.stamp.nanosec, x.x, x.y, x.z, o.x, o.y, o.z, o.w)
            odom = True
        if legs or odom:
            self.pub_tf.publish(self._c_tf[(legs, odom)].encode(*values))
            self.published += 1

    @staticmethod
    def _stamp(sec, nanosec):
        from builtin_interfaces.msg import Time

        return Time(sec=int(sec), nanosec=int(nanosec))


def main(args=None) -> int:
    return run(StatePublisherNode, args)


if __name__ == "__main__":
    sys.exit(main())
