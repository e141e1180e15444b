"""A 1 kHz publisher of four stack topics with a counter in each payload, for the recorder's
lossless test and benchmark: `python -m ebert_control.recording.synthetic_publisher SECONDS`
prints `topic=count ...` when done. Further arguments: the topics whose subscribers it waits for."""
from __future__ import annotations

import sys
import time


def main(duration: float, wait_for=None) -> str:
    """Publish for `duration` s once the topics in `wait_for` (default: all four) have subscribers."""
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
    ex = make_executor("events")
    ex.add_node(node)
    # Start only once every topic has its subscriber (discovery can take seconds on a
    # loaded host; a fixed sleep lost the first messages once). No subscriber: start anyway.
    end = time.monotonic() + 20.0
    waited = [pubs[t][0] for t in (wait_for or pubs)]
    while time.monotonic() < end and not all(p.get_subscription_count() > 0 for p in waited):
        ex.spin_once(timeout_sec=0.05)
    time.sleep(0.5)                       # let the subscriber's side finish matching too

    # Paced by the clock, not by timer callbacks: a late tick publishes what is due, so the
    # stream averages 1 kHz on a loaded host too (bursts included, as a bag replay sends).
    start = time.monotonic()
    total = int(round(duration * 1000))

    def tick():
        due = min(total, int((time.monotonic() - start) * 1000) + 1)
        for k, (p, cls) in pubs.items():
            while counts[k] < due:
                m = cls()
                if cls is JointState:
                    m.position = [float(counts[k])] * 12
                else:
                    m.tau_z = float(counts[k])
                p.publish(m)
                counts[k] += 1

    node.create_timer(0.001, tick)
    end = start + duration + 5.0          # a late last tick still completes the count
    while time.monotonic() < end and min(counts.values()) < total:
        ex.spin_once(timeout_sec=0.01)
    node.destroy_node()
    rclpy.shutdown()
    return " ".join(f"{k}={v}" for k, v in counts.items())


if __name__ == "__main__":
    print(main(float(sys.argv[1]), sys.argv[2:] or None), flush=True)
