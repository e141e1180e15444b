"""A 1 kHz publisher of four stack topics with a counter in each payload and its publish time
as the header stamp, for the recorder's tests and benchmark:

  python -m ebert_emulation.bench.synthetic_publisher SECONDS [TOPIC ...]
      publishes once the topics named (default: all four) have subscribers; prints
      `topic=count ...` when done
  ... --progress         also prints `published K T_NS` every 20 ms: every topic's messages
                         0..K-1 were published by T_NS (wall clock), so a test killing the
                         recorder knows what was published before any instant
  ... --record BAG       an in-process recorder (nodes/recorder.py, in-process delivery)
                         composed with the publisher in this process, writing BAG
  ... --intra            in-process delivery on without a recorder (the baseline of --record)
The result line also gives cpu_s (this process, over the publishing) and wall_s.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ebert_control.robot import N_JOINTS

TOPICS = ("motor_states", "link_states", "mode_projection", "control_signal")


def main(duration: float, wait_for=None, progress: bool = False, record: str = "", intra: bool = False) -> str:
    """Publish for `duration` s once the topics in `wait_for` (default: all four) have subscribers.
    The result ends with this process's CPU seconds and the wall seconds of the publishing."""
    import resource

    import rclpy
    from ebert_msgs.msg import ControlSignal, ModeProjection
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from ebert_control.nodes.spinning import ShutdownFlag, make_executor
    from ebert_control.nodes.streams import STREAM_QOS, StreamNode, stream_publisher

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    flag = ShutdownFlag()
    intra = bool(record) or intra
    intra = [Parameter("use_intra_process_comms", value=intra)]
    node = StreamNode("synthetic_publisher", parameter_overrides=intra)
    from ebert_control.nodes.wire import control_signal_codec, joint_state_codec, mode_projection_codec

    classes = dict(zip(TOPICS, (JointState, JointState, ModeProjection, ControlSignal), strict=True))
    # serialized as the stack's nodes serialize them (nodes/wire.py), and as large
    codecs = dict(zip(TOPICS, (joint_state_codec(), joint_state_codec(effort=False), mode_projection_codec(),
                               control_signal_codec()), strict=True))
    zeros = np.zeros(N_JOINTS)
    extra = {"motor_states": (zeros, zeros), "link_states": (zeros,), "mode_projection": (0.0, False),
             "control_signal": (0.0, False, False, 0.0, (False,) * 4)}
    if intra[0].value:
        pubs = {t: (stream_publisher(node, cls, t), cls) for t, cls in classes.items()}
    else:
        pubs = {t: (node.create_publisher(cls, t, STREAM_QOS), cls) for t, cls in classes.items()}
    counts = {k: 0 for k in pubs}
    ex = make_executor("events")
    ex.add_node(node)
    recorder = None
    if record:
        from ebert_control.nodes.recorder import RecorderNode

        recorder = RecorderNode(parameter_overrides=intra + [Parameter("output", value=record),
                                                             Parameter("topics", value=list(TOPICS))])
        ex.add_node(recorder)
    elif not intra[0].value:
        # Start only once every topic has its subscriber (discovery can take seconds on a
        # loaded host; a fixed sleep lost the first messages once). No subscriber: start anyway.
        end = time.monotonic() + 20.0
        waited = [pubs[t][0] for t in (wait_for or pubs)]
        while time.monotonic() < end and not all(p.get_subscription_count() > 0 for p in waited):
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)                       # let the subscriber's side finish matching too

    # Paced by the clock, not by timer callbacks: a late tick publishes what is due, so the
    # stream averages 1 kHz on a loaded host too (bursts included, as a bag replay sends).
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    start = time.monotonic()
    total = int(round(duration * 1000))
    next_progress = [0.0]

    def tick():
        due = min(total, int((time.monotonic() - start) * 1000) + 1)
        for k, (p, cls) in pubs.items():
            encode, rest = codecs[k].encode, extra[k]
            while counts[k] < due:
                sec, nanosec = divmod(time.time_ns(), 1_000_000_000)
                n = float(counts[k])
                if cls is JointState:
                    p.publish(encode(sec, nanosec, np.full(N_JOINTS, n), *rest))
                else:
                    p.publish(encode(sec, nanosec, 3, n, *rest))
                counts[k] += 1
        if progress and time.monotonic() >= next_progress[0]:
            next_progress[0] = time.monotonic() + 0.02
            print(f"published {min(counts.values())} {time.time_ns()}", flush=True)

    node.create_timer(0.001, tick)
    end = start + duration + 5.0          # a late last tick still completes the count
    while time.monotonic() < end and min(counts.values()) < total and not flag.set:
        ex.spin_once(timeout_sec=0.01)
    wall = time.monotonic() - start
    if recorder is not None:
        recorder.bag.close()                  # its last chunk and summary count in the window
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
    if recorder is not None:
        recorder.on_shutdown()
        recorder.destroy_node()
    node.destroy_node()
    rclpy.shutdown()
    return " ".join(f"{k}={v}" for k, v in counts.items()) + f" cpu_s={cpu:.3f} wall_s={wall:.3f}"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(prog="synthetic_publisher", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("seconds", type=float)
    ap.add_argument("wait_for", nargs="*")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--record", default="")
    ap.add_argument("--intra", action="store_true", help="stream publishers with in-process delivery on")
    a = ap.parse_args()
    print(main(a.seconds, a.wait_for or None, a.progress, a.record, a.intra), flush=True)
