"""joy_evdev: a sensor_msgs/Joy publisher reading a Linux gamepad with python-evdev, for
machines without the `joy` driver. Axes and buttons exactly in the layout of one of the joy
package's drivers for the F710 at X (XInput): `layout` joy_node (8 axes, 11 buttons) or
game_controller_node (6 axes, 21 buttons), config/teleop/<layout>.yaml.

Parameters: device ('' = the first gamepad found), rate (Hz, Joy republished at least this
often while the pad is connected), deadzone, layout.
"""
from __future__ import annotations

import sys

from sensor_msgs.msg import Joy

from ..control.joystick import JoyState, find_gamepad
from .configuration import StartupError
from .parameters import declare, guard
from .startup import run
from .streams import StreamNode


class JoyEvdevNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("joy_evdev", **kwargs)
        declare(self, "joy_evdev")
        guard(self, "joy_evdev")
        from ..control import joy_layouts
        from ..schema import ConfigError

        try:
            self.layout = joy_layouts.load(self.get_parameter("layout").value)
        except ConfigError as exc:
            raise StartupError(str(exc)) from None
        import evdev

        path = self.get_parameter("device").value or find_gamepad()
        if not path:
            raise StartupError("no gamepad found under /dev/input (set the device parameter)")
        try:
            self.device = evdev.InputDevice(path)
        except OSError as exc:
            raise StartupError(f"cannot open {path}: {exc}") from None
        absinfo = {code: (info.min, info.max) for code, info in self.device.capabilities().get(evdev.ecodes.EV_ABS, [])}
        self.state = JoyState(absinfo, self.get_parameter("deadzone").value)
        self.pub = self.create_publisher(Joy, "joy", 10)
        self.create_timer(0.002, self._poll)
        self.create_timer(1.0 / self.get_parameter("rate").value, self._publish)
        self.get_logger().info(f"reading {path} ({self.device.name})")

    def _poll(self):
        try:
            changed = False
            while True:
                event = self.device.read_one()
                if event is None:
                    break
                changed |= self.state.apply(event.type, event.code, event.value)
        except OSError as exc:
            self.get_logger().error(f"gamepad lost: {exc}")
            raise SystemExit(1) from None
        if changed:
            self._publish()

    def _publish(self):
        axes, buttons = self.layout.from_canonical(self.state.axes(), self.state.buttons())
        msg = Joy(axes=axes, buttons=buttons)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(msg)


def main(args=None) -> int:
    return run(JoyEvdevNode, args)


if __name__ == "__main__":
    sys.exit(main())
