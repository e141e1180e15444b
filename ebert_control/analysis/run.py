"""Analysis of one recorded run (robot or simulation alike), docs/method.md section 6.

- frequencies: dominant and secondary spectral peaks of the trunk motion along the mode
  (xd_b of mode_projection; a velocity has the motion's frequencies);
- eta = 1 - Int max(thetad^T tau, 0) / Int max(qd^T tau, 0), over whole cycles (between the
  first and the last upward zero crossing of xd_b), from sea_power;
- amplification per joint: amplitude of q over amplitude of theta (half the 2-98 %
  percentile range, so single spikes do not count);
- forward velocity: trunk/pose x displacement over the time;
- bang-bang firing times and step bits from control_signal;
- validity: whether the numbers describe an oscillation at all (`validity`): the analysed
  span holds at least MIN_PERIODS periods, the controller fired, the amplitude is above
  the noise floor. An invalid result says why and its tools exit non-zero.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import signal as sps

from ..robot import JOINT_NAMES


@dataclass
class Series:
    t: np.ndarray
    v: np.ndarray


@dataclass
class RunData:
    streams: dict = field(default_factory=dict)     # name -> Series
    mode: int = 0
    posture: str = ""                               # from controller_state, '' when not recorded


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def read_bag(paths) -> RunData:
    from rosbags.highlevel import AnyReader

    from ..recording.bag import typestore

    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    rows: dict[str, list] = {}
    mode_index = 0
    posture = ""
    with AnyReader(paths, default_typestore=typestore()) as reader:
        for conn, _t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            topic = conn.topic.lstrip("/")          # rosbag2 stores names fully qualified
            if topic in ("motor_states", "link_states"):
                rows.setdefault(f"{topic}.position", []).append((_stamp(msg), np.array(msg.position)))
                if len(msg.velocity):
                    rows.setdefault(f"{topic}.velocity", []).append((_stamp(msg), np.array(msg.velocity)))
            elif topic == "joint_torques":
                rows.setdefault("tau", []).append((_stamp(msg), np.array(msg.effort)))
            elif topic == "sea_power":
                if not msg.stale:
                    rows.setdefault("power", []).append((_stamp(msg), np.array([msg.motor_power, msg.link_power])))
            elif topic == "mode_projection":
                if not msg.stale:
                    rows.setdefault("projection", []).append((_stamp(msg), np.array([msg.tau_z, msg.xd_b])))
                    mode_index = msg.mode
            elif topic == "control_signal":
                rows.setdefault("signal", []).append((_stamp(msg), np.array(
                    [msg.tau_z, msg.xd_b, float(msg.armed), float(msg.fired), msg.theta_z]
                    + [float(b) for b in msg.step_bits])))
            elif topic == "controller_state":
                posture = msg.posture
            elif topic == "trunk/pose":
                p = msg.pose.position
                rows.setdefault("pose", []).append((_stamp(msg), np.array([p.x, p.y, p.z])))
    data = RunData(mode=mode_index, posture=posture)
    for k, r in rows.items():
        r.sort(key=lambda x: x[0])
        data.streams[k] = Series(np.array([a for a, _ in r]), np.array([b for _, b in r]))
    return data


def bag_spans(paths) -> list[tuple[str, int, int, int]]:
    """(path, start ns, end ns, message count) of each bag, from its metadata."""
    from rosbags.rosbag2 import Reader

    out = []
    for p in paths:
        with Reader(Path(p)) as r:
            n = r.message_count
            out.append((str(p), r.start_time if n else 0, r.end_time if n else 0, n))
    return out


def same_run(spans, max_gap_s: float = 2.0) -> str:
    """'' when the bags are consecutive pieces of one recording (a split run: none overlaps
    another, each starts within max_gap_s of the previous one's end), else why not."""
    timed = sorted((s for s in spans if s[3]), key=lambda s: s[1])
    for (pa, _, ea, _), (pb, sb, _, _) in itertools.pairwise(timed):
        if sb < ea:
            return f"{pa} and {pb} overlap in time (two recordings, not the pieces of one)"
        if (sb - ea) * 1e-9 > max_gap_s:
            return f"{pb} starts {(sb - ea) * 1e-9:.1f} s after {pa} ends"
    return ""


def predicted_frequency(mode_index: int, posture: str) -> float | None:
    """The mode's linear frequency from the modes file, None when unknown."""
    from .. import config
    from ..schema import ConfigError

    try:
        return float(config.load("modes").postures[posture or "standing"].modes[mode_index].frequency_hz)
    except (ConfigError, KeyError, TypeError):
        return None


def spectrum(t: np.ndarray, x: np.ndarray):
    """(frequencies, power) of a uniformly resampled signal (Welch, 4 s segments or shorter)."""
    if len(t) < 16:
        return np.zeros(0), np.zeros(0)
    dt = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1], dt)
    xu = np.interp(tu, t, x)
    nper = min(len(xu), int(4.0 / dt))
    f, p = sps.welch(xu - xu.mean(), fs=1.0 / dt, nperseg=nper)
    return f, p


def peaks(f: np.ndarray, p: np.ndarray, n: int = 2, f_min: float = 0.2) -> list[float]:
    """The n strongest spectral peaks above f_min, strongest first (parabolic refinement)."""
    keep = f >= f_min
    f, p = f[keep], p[keep]
    idx, _ = sps.find_peaks(p)
    idx = sorted(idx, key=lambda i: -p[i])[:n]
    out = []
    for i in idx:
        if 0 < i < len(p) - 1:
            a, b, c = np.log(p[i - 1] + 1e-300), np.log(p[i] + 1e-300), np.log(p[i + 1] + 1e-300)
            shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
            out.append(float(f[i] + shift * (f[1] - f[0])))
        else:
            out.append(float(f[i]))
    return out


def whole_cycles(t: np.ndarray, x: np.ndarray) -> tuple[float, float] | None:
    """(start, end) between the first and the last upward zero crossing of x."""
    s = np.signbit(x)
    up = np.nonzero(s[:-1] & ~s[1:])[0]
    if len(up) < 2:
        return None
    return float(t[up[0]]), float(t[up[-1]])


def eta(t: np.ndarray, motor_power: np.ndarray, link_power: np.ndarray, window=None) -> float | None:
    if window is not None:
        keep = (t >= window[0]) & (t <= window[1])
        t, motor_power, link_power = t[keep], motor_power[keep], link_power[keep]
    if len(t) < 2:
        return None
    passive = np.trapezoid(np.maximum(link_power, 0.0), t)
    if passive <= 0:
        return None
    return float(1.0 - np.trapezoid(np.maximum(motor_power, 0.0), t) / passive)


MIN_PERIODS = 3.0            # periods the analysed span must hold for a frequency to mean something
XD_B_FLOOR = 1e-4            # m/s: an xd_b amplitude below this is noise, not an oscillation
DISPLACEMENT_FLOOR = 1e-4    # m: the same for a displacement along the mode


def validity(span_s: float, frequency_hz, amplitude_value, floor: float, firings=None, predicted_hz=None,
             what: str = "xd_b") -> tuple[bool, str]:
    """(valid, reason) of an oscillation's analysis: a frequency was found; the span holds
    MIN_PERIODS periods of the slower of the measured and the predicted frequency; the
    amplitude is above `floor`; the controller fired (when firings is given). The reason
    lists every failed check, plainly, or is '' when valid."""
    reasons = []
    if frequency_hz is None:
        reasons.append(f"no spectral peak in the {span_s:.3g} s analysed")
    refs = [f for f in (frequency_hz, predicted_hz) if f is not None and f > 0]
    if refs:
        f_ref = min(refs)
        if span_s * f_ref < MIN_PERIODS:
            reasons.append(f"the {span_s:.3g} s analysed hold {span_s * f_ref:.2g} periods at {f_ref:.3g} Hz, "
                           f"at least {MIN_PERIODS:g} are needed ({MIN_PERIODS / f_ref:.3g} s)")
    if amplitude_value is None or not amplitude_value > floor:
        shown = 0.0 if amplitude_value is None else amplitude_value
        reasons.append(f"nothing oscillated: {what} amplitude {shown:.3g} "
                       f"is below the noise floor {floor:g}")
    if firings is not None and firings == 0:
        reasons.append("the controller never fired")
    return not reasons, "; ".join(reasons)


def amplitude(x: np.ndarray) -> np.ndarray:
    lo, hi = np.percentile(x, [2, 98], axis=0)
    return 0.5 * (hi - lo)


def analyse(data: RunData, predicted_hz: float | None = None) -> dict:
    """The run's numbers and their validity ("valid", "reason"); predicted_hz (the mode's
    linear frequency, when known) also sets how long the run must be."""
    out: dict = {"mode": data.mode, "topics": {k: len(s.t) for k, s in data.streams.items()}}
    proj = data.streams.get("projection")
    window = None
    if proj is not None and len(proj.t) > 16:
        f, p = spectrum(proj.t, proj.v[:, 1])
        pk = peaks(f, p)
        out["dominant_frequency_hz"] = pk[0] if pk else None
        out["secondary_frequency_hz"] = pk[1] if len(pk) > 1 else None
        window = whole_cycles(proj.t, proj.v[:, 1])
        out["xd_b_amplitude"] = float(amplitude(proj.v[:, 1]))
    pw = data.streams.get("power")
    if pw is not None:
        out["eta"] = eta(pw.t, pw.v[:, 0], pw.v[:, 1], window)
        out["eta_window_s"] = None if window is None else [window[0] - pw.t[0], window[1] - pw.t[0]]
    th, q = data.streams.get("motor_states.position"), data.streams.get("link_states.position")
    if th is not None and q is not None:
        a_th, a_q = amplitude(th.v), amplitude(q.v)
        out["amplification"] = {n: (float(a_q[i] / a_th[i]) if a_th[i] > 1e-6 else None)
                                for i, n in enumerate(JOINT_NAMES)}
    pose = data.streams.get("pose")
    if pose is not None and len(pose.t) > 1:
        out["forward_velocity_mps"] = float((pose.v[-1, 0] - pose.v[0, 0]) / (pose.t[-1] - pose.t[0]))
    sig = data.streams.get("signal")
    if sig is not None and len(sig.t):
        fired = sig.v[:, 3] > 0.5
        starts = np.nonzero(fired[1:] & ~fired[:-1])[0] + 1
        out["firing_times_s"] = [float(sig.t[i] - sig.t[0]) for i in starts]
        bits = sig.v[:, 5:9] > 0.5
        changes = np.nonzero(np.any(bits[1:] != bits[:-1], axis=1))[0] + 1
        out["step_bit_changes"] = [{"t": float(sig.t[i] - sig.t[0]), "bits": bits[i].astype(int).tolist()}
                                   for i in changes[:200]]
    if proj is None or len(proj.t) <= 16:
        out["valid"] = False
        out["reason"] = (f"{0 if proj is None else len(proj.t)} fresh mode_projection samples: "
                         "nothing to analyse (was the stack running and recorded?)")
    else:
        out["valid"], out["reason"] = validity(
            float(proj.t[-1] - proj.t[0]), out.get("dominant_frequency_hz"), out.get("xd_b_amplitude"), XD_B_FLOOR,
            firings=len(out["firing_times_s"]) if "firing_times_s" in out else None, predicted_hz=predicted_hz)
    return out
