"""A 1 kHz publisher of four stack topics with a counter in each payload, for the recorder's
lossless test and benchmark: `python -m ebert_control.recording.synthetic_publisher SECONDS`
prints `topic=count ...` when done."""
from __future__ import annotations

import sys
import time


def main(duration: float) -> str:
    import rclpy
    from ebert_msgs.msg import ControlSignal, ModeProjection
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from ..nodes.common import STREAM_QOS, make_executor

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("synthetic_publisher")
    pubs = {t: (node.create_publisher(cls, t, STREAM_QOS), cls) for t, cls in
            (("motor_states", JointState), ("link_states", JointState), ("mode_projection", ModeProjection),
             ("control_signal", ControlSignal))}
    counts = {k: 0 for k in pubs}
    time.sleep(2.0)                       # discovery before the first message

    def tick():
        for k, (p, cls) in pubs.items():
            m = cls()
            if cls is JointState:
                m.position = [float(counts[k])] * 12
            else:
                m.tau_z = float(counts[k])
            p.publish(m)
            counts[k] += 1

    node.create_timer(0.001, tick)
    ex = make_executor("events")
    ex.add_node(node)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    node.destroy_node()
    rclpy.shutdown()
    return " ".join(f"{k}={v}" for k, v in counts.items())


if __name__ == "__main__":
    print(main(float(sys.argv[1])), flush=True)
