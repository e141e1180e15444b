"""Animated GIF of the robot's stick figure, side view (x-z) and top view (x-y), from recorded
or simulated states (matplotlib + Pillow; no ROS).

The legs come from the link positions q (robot coordinates: the closed-form kinematics of
model/kinematics.py), the trunk from its pose in the world (odom) when there is one. The
speed is stated on every frame: "real time", or "slowed Nx" (N s of GIF per second of
motion), with the time in the run.

From a bag (`from_bag`): legs from link_states, else from /joint_states (URDF convention,
converted back); trunk from /tf odom -> base_link, else from trunk/pose, else drawn level
at the standing height. What was missing is returned in `notes` and written on the image.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.kinematics import rot_rpy
from ..robot import N_JOINTS, Robot

FPS = 20                    # GIF frames per second
MAX_GIF_SECONDS = 12.0      # longer runs: their last part


@dataclass
class Motion:
    t: np.ndarray                           # (N,) s
    q: np.ndarray                           # (N, 12) robot coordinates, rad
    position: np.ndarray | None = None      # (N, 3) trunk origin in the world, m
    rotation: np.ndarray | None = None      # (N, 3, 3) trunk to world
    notes: list = field(default_factory=list)


def leg_points(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(4 legs, 4 points, 3): shoulder axis point, hip axis, knee, foot, in the trunk frame."""
    q = np.asarray(q, dtype=float).reshape(4, 3)
    side = np.array([leg.side for leg in robot.legs])
    phi = side * (q[:, 0] + robot.zero_offset[0])
    a = q[:, 1] + robot.zero_offset[1]
    b = q[:, 2] + robot.zero_offset[2]
    l1, l2, h0 = robot.thigh, robot.shank, robot.hip_offset
    sp, cp = np.sin(phi), np.cos(phi)
    ux = np.stack([np.zeros(4), np.zeros(4), -l1 * np.sin(a), -l1 * np.sin(a) - l2 * np.sin(b)], axis=1)
    uz = np.stack([np.zeros(4), -h0 * np.ones(4), -h0 - l1 * np.cos(a), -h0 - l1 * np.cos(a) - l2 * np.cos(b)], axis=1)
    local = np.stack([ux, -sp[:, None] * uz, cp[:, None] * uz], axis=2)
    return local + np.array([leg.shoulder for leg in robot.legs])[:, None, :]


def world_points(robot: Robot, motion: Motion, i: int) -> np.ndarray:
    pts = leg_points(robot, motion.q[i])
    r = motion.rotation[i] if motion.rotation is not None else np.eye(3)
    p = motion.position[i] if motion.position is not None else np.array([0.0, 0.0, robot.standing_height])
    return pts @ r.T + p


def from_sim_log(log: dict) -> Motion:
    """A simulator log (t, q, x = position + roll, pitch, yaw in the world)."""
    x = np.asarray(log["x"])
    return Motion(np.asarray(log["t"]), np.asarray(log["q"]), x[:, :3], np.array([rot_rpy(v) for v in x[:, 3:6]]))


def from_bag(paths) -> Motion:
    """The motion recorded in a bag (topic names with or without the leading slash)."""
    from rosbags.highlevel import AnyReader

    from ..model.tf_tree import quaternion_matrix
    from ..model.urdf import from_urdf_joints
    from ..recording.bag import typestore

    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    wanted = {"link_states", "joint_states", "tf", "trunk/pose"}
    rows: dict = {k: [] for k in wanted}
    with AnyReader(paths, default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic.lstrip("/") in wanted]
        present = {c.topic.lstrip("/") for c in conns}
        for conn, _t, raw in reader.messages(connections=conns):
            topic = conn.topic.lstrip("/")
            msg = reader.deserialize(raw, conn.msgtype)
            if topic == "tf":
                for ts in msg.transforms:
                    if ts.child_frame_id.endswith("base_link") and ts.header.frame_id.endswith("odom"):
                        tr, ro = ts.transform.translation, ts.transform.rotation
                        rows["tf"].append((_stamp(ts), [tr.x, tr.y, tr.z], [ro.x, ro.y, ro.z, ro.w]))
            elif topic == "trunk/pose":
                p, o = msg.pose.position, msg.pose.orientation
                rows["trunk/pose"].append((_stamp(msg), [p.x, p.y, p.z], [o.x, o.y, o.z, o.w]))
            elif len(msg.position) == N_JOINTS:
                rows[topic].append((_stamp(msg), list(msg.position)))
    notes = []
    if rows["link_states"]:
        legs = rows["link_states"]
        q = np.array([v for _, v in legs])
    elif rows["joint_states"]:
        legs = rows["joint_states"]
        q = np.array([from_urdf_joints(v) for _, v in legs])
        notes.append("no link_states in the bag: legs from /joint_states")
    else:
        raise ValueError(f"no link_states or /joint_states in {', '.join(map(str, paths))}: no legs to draw")
    legs.sort(key=lambda r: r[0])
    t = np.array([s for s, _ in legs])
    q = q[np.argsort([s for s, _ in legs], kind="stable")] if len(q) else q
    if "tf" not in present:
        notes.append("no /tf in the bag")
    source = "tf" if rows["tf"] else ("trunk/pose" if rows["trunk/pose"] else "")
    position = rotation = None
    if source:
        pose = sorted(rows[source], key=lambda r: r[0])
        ts = np.array([s for s, _, _ in pose])
        k = np.clip(np.searchsorted(ts, t), 0, len(ts) - 1)           # the newest pose at or after
        position = np.array([pose[i][1] for i in k])
        rotation = np.array([quaternion_matrix(pose[i][2]) for i in k])
        if source == "trunk/pose":
            notes.append("trunk from trunk/pose")
    else:
        notes.append("no trunk pose (/tf or trunk/pose): trunk drawn level at the standing height")
    return Motion(t, q, position, rotation, notes)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def write_gif(path, robot: Robot, motion: Motion, slow: float = 1.0, title: str = "", fps: int = FPS,
              max_seconds: float = MAX_GIF_SECONDS, labels: list | None = None) -> Path:
    """Write the animation; `slow` >= 1 (1: real time). Returns the path; `labels` (a list)
    receives each frame's caption."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    if not slow >= 1.0:
        raise ValueError(f"slow {slow}: 1 (real time) or more (slowed)")
    if len(motion.t) < 2:
        raise ValueError(f"{len(motion.t)} samples: nothing to animate")
    t = motion.t - motion.t[0]
    span = min(t[-1], max_seconds / slow)
    frame_t = np.arange(t[-1] - span, t[-1] + 1e-9, 1.0 / (fps * slow))
    idx = np.clip(np.searchsorted(t, frame_t), 0, len(t) - 1)
    pts = np.array([world_points(robot, motion, i) for i in idx])       # (F, 4, 4, 3)
    lo, hi = pts.reshape(-1, 3).min(axis=0), pts.reshape(-1, 3).max(axis=0)
    margin = 0.05
    fig, (side, top) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=80)
    speed = "real time" if slow == 1.0 else f"slowed {slow:g}x"
    for ax, (i, j), name in ((side, (0, 2), "side (x-z)"), (top, (0, 1), "top (x-y)")):
        ax.set_xlim(lo[i] - margin, hi[i] + margin)
        ax.set_ylim((min(lo[j], 0.0) - 0.02, hi[j] + margin) if j == 2 else (lo[j] - margin, hi[j] + margin))
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("z [m]" if j == 2 else "y [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    side.axhline(0.0, color="0.5", lw=1)
    colours = ("tab:red", "tab:blue", "tab:orange", "tab:cyan")          # fr, fl, hr, hl
    artists = []
    for ax, (i, j) in ((side, (0, 2)), (top, (0, 1))):
        legs = [ax.plot([], [], "-o", color=c, lw=2, ms=3)[0] for c in colours]
        trunk = ax.plot([], [], "-", color="0.2", lw=3)[0]
        artists.append((i, j, legs, trunk))
    label = fig.text(0.01, 0.97, "", fontsize=9, va="top")
    fig.text(0.99, 0.97, "FR red, FL blue, HR orange, HL cyan", fontsize=8, va="top", ha="right")
    if motion.notes:
        fig.text(0.01, 0.02, "; ".join(motion.notes), fontsize=8, color="tab:red")
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))

    def draw(k):
        p = pts[k]
        for i, j, legs, trunk in artists:
            for leg, line in enumerate(legs):
                line.set_data(p[leg, :, i], p[leg, :, j])
            corners = p[[0, 1, 3, 2, 0], 0]                              # shoulders fr, fl, hl, hr
            trunk.set_data(corners[:, i], corners[:, j])
        label.set_text(f"{title}  t = {t[idx[k]]:.2f} s  ({speed})".strip())
        if labels is not None:
            labels.append(label.get_text())

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = []
    palette = None
    moving = [a for _, _, legs, trunk in artists for a in (*legs, trunk)] + [label]
    for a in moving:
        a.set_animated(True)                  # drawn per frame over the static background
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for k in range(len(pts)):
        draw(k)
        canvas.restore_region(background)
        for a in moving:
            fig.draw_artist(a)
        image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
        if palette is None:            # one palette for every frame: a plot has few colours
            palette = image.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        frames.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    plt.close(fig)
    tmp = path.with_name(path.name + ".tmp")
    frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)
    tmp.replace(path)
    return path


ROBOT_TOPICS = ("tf", "tf_static", "robot_description", "joint_states")


def robot_topics_missing(paths) -> list[str]:
    """Which of /tf, /tf_static, /robot_description, /joint_states a bag lacks (Foxglove's 3D
    panel needs them)."""
    from rosbags.highlevel import AnyReader

    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    with AnyReader(paths) as reader:
        present = {c.topic.lstrip("/") for c in reader.connections if c.msgcount}
    return ["/" + t for t in ROBOT_TOPICS if t not in present]


def for_analysis(args, out: Path) -> dict:
    """ebert-analyze's part: the robot topics a bag lacks (said on stderr), and with --animate
    the GIF (or why there is none: the analysis goes on either way)."""
    import sys

    from ..robot import default

    found: dict = {}
    missing = robot_topics_missing(args.bags)
    if missing:
        found["robot_topics_missing"] = missing
        print(f"ebert-analyze: the bag has no {', '.join(missing)}: Foxglove's 3D panel cannot draw the robot "
              f"from it", file=sys.stderr)
    if getattr(args, "animate", False):
        try:
            motion = from_bag(args.bags)
            found["animation"] = str(write_gif(out / "stick_figure.gif", default(), motion, args.slow,
                                               Path(str(args.bags[0]).rstrip("/")).name))
            found["animation_notes"] = motion.notes
        except ValueError as exc:
            found["animation"] = None
            print(f"ebert-analyze: no animation: {exc}", file=sys.stderr)
    return found


def _slow(text: str) -> float:
    import argparse
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--slow {text!r}: not a number") from None
    if not (math.isfinite(value) and 1.0 <= value <= 100.0):
        raise argparse.ArgumentTypeError(f"--slow {text}: 1 (real time) to 100 (slowed 100x)")
    return value


def add_arguments(parser) -> None:
    """The --animate and --slow options, the same on every command that animates."""
    parser.add_argument("--animate", action="store_true",
                        help="also write an animated GIF of the stick figure (side and top view)")
    parser.add_argument("--slow", type=_slow, default=1.0,
                        help="with --animate: 1 = real time, N = slowed N times (stated on the image)")
