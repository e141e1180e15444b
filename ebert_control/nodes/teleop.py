"""teleop: sensor_msgs/Joy -> the controller's parameters (validated there) and the e-stop.

Subscribes joy and controller_state; calls <controller>/set_parameters
(rcl_interfaces/SetParameters) and publishes e_stop (std_msgs/Bool). Without Joy for
joy_timeout while the deadman is required and the robot moves: operating_mode hold.
joy_layout (joy_node | game_controller_node) says which joy driver's layout the Joy messages
have (config/teleop/<layout>.yaml); a message of other lengths is ignored, with an error.
"""
from __future__ import annotations

import sys
import time

from ebert_msgs.msg import ControllerState
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Joy
from std_msgs.msg import Bool

from ..control import joy_layouts
from ..control.teleop import Current, TeleopMapper
from ..schema import ConfigError
from .common import LATCHED_QOS, StartupError, load_config, run

OP_NAMES = {0: "hold", 1: "excite", 2: "step", 3: "ramp", 4: "stop"}


class TeleopNode(Node):
    def __init__(self, **kwargs):
        super().__init__("teleop", **kwargs)
        self.declare_parameter("teleop_config", "", ParameterDescriptor(description="YAML path ('' = config/)"))
        self.declare_parameter("controller_node", "controller", ParameterDescriptor(description="controller name"))
        self.declare_parameter("joy_layout", "joy_node", ParameterDescriptor(
            description="layout of the Joy messages: joy_node | game_controller_node (config/teleop/)", read_only=True))
        self.mapping = load_config(self, "teleop", "teleop_config")
        try:
            self.layout = joy_layouts.load(self.get_parameter("joy_layout").value)
        except ConfigError as exc:
            raise StartupError(str(exc)) from None
        self._layout_warned = 0.0
        self.mapper = TeleopMapper(self.mapping)
        self.current = Current()
        target = self.get_parameter("controller_node").value
        self.client = self.create_client(SetParameters, f"{target}/set_parameters")
        self.pub_estop = self.create_publisher(Bool, "e_stop", 10)
        self.create_subscription(Joy, "joy", self._on_joy, 10)
        self.create_subscription(ControllerState, "controller_state", self._on_state, LATCHED_QOS)
        self._last_joy = time.monotonic()
        self._timed_out = False
        self.results: list[tuple[dict, bool, str]] = []       # (request, accepted, reason), newest last
        self.create_timer(0.05, self._check_timeout)

    def _on_state(self, msg: ControllerState):
        self.current = Current(OP_NAMES.get(msg.operating_mode, "hold"), msg.mode, msg.theta_hat_target,
                               msg.eps_tau, msg.velocity_limit)

    def _on_joy(self, msg: Joy):
        self._last_joy = time.monotonic()
        if self._timed_out:
            self.get_logger().info("joy back")
            self._timed_out = False
        wrong = self.layout.check(msg.axes, msg.buttons)
        if wrong:                        # another layout's buttons would mean other commands: none
            if time.monotonic() - self._layout_warned > 5.0:
                self._layout_warned = time.monotonic()
                self.get_logger().error(f"{wrong}: Joy ignored")
            return
        axes, buttons = self.layout.to_canonical(msg.axes, msg.buttons)
        for action in self.mapper.update(axes, buttons, self.current):
            if action.kind == "e_stop":
                self.pub_estop.publish(Bool(data=True))
                self.get_logger().warning("e-stop from the gamepad")
                self._request({"operating_mode": "hold"}, "e-stop")
            else:
                self._request(action.params, action.why)

    def _request(self, params: dict, why: str):
        if not self.client.service_is_ready():
            self.get_logger().warning(f"{why}: controller parameter service not available; {params} not sent")
            self.results.append((params, False, "controller not available"))
            return
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
        future = self.client.call_async(req)
        future.add_done_callback(lambda f, p=params, w=why: self._done(f, p, w))

    def _done(self, future, params, why):
        results = future.result().results
        ok = all(r.successful for r in results)
        reason = "; ".join(r.reason for r in results if not r.successful)
        self.results.append((params, ok, reason))
        if ok:
            self.get_logger().info(f"{why}: {params}")
        else:
            self.get_logger().warning(f"{why}: {params} refused by the controller: {reason}")

    def _check_timeout(self):
        if not self.mapping["require_deadman"] or self._timed_out:
            return
        if time.monotonic() - self._last_joy > self.mapping["joy_timeout"]:
            self._timed_out = True
            if self.current.operating_mode != "hold":
                self.get_logger().warning("no Joy while the deadman is required: controller to hold")
                self._request({"operating_mode": "hold"}, "joy timeout")


def main(args=None) -> int:
    return run(TeleopNode, args)


if __name__ == "__main__":
    sys.exit(main())
