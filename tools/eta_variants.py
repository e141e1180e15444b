#!/usr/bin/env python3
"""Regenerate docs/results/eta_variants.md: eta of every mode's pinned-feet excitation for each
modelling and measuring variant (damping placement and ratio, segment mass, how thetad and the
motor's work are obtained, velocity limit, integration window, physics step).

    python tools/eta_variants.py [--seconds 12] [--modes 1,2,3,4,5,6] [--out docs/results/eta_variants.md]

Every row is a full excitation from rest (ebert-sim excite, standing posture); eta is
1 - (positive motor work) / (positive link work) over the whole cycles of the second half
unless the row says otherwise. About one minute on one core.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from provenance import commit

from ebert_control.analysis.run import eta, whole_cycles
from ebert_control.robot import default
from ebert_control.sim import experiments as ex

ROOT = Path(__file__).resolve().parent.parent

ENCODER_STEP = 2 * np.pi / 2 ** 14        # rad: the 14-bit motor encoders and link hall sensors


def _quantise(x):
    return np.round(x / ENCODER_STEP) * ENCODER_STEP


def eta_of(rec: dict, sim_k, dt: float, power: str = "zoh", window: str = "cycles") -> float | None:
    """eta from an excite record's log with one of the accountings:
    zoh       motor work of each command jump at the spring torque halfway through it (default);
    sample    backward difference of the command times the torque after the jump;
    measured  zoh on positions quantised to the 14-bit sensors (what the robot would measure);
    window: cycles (whole cycles of the second half), half (all of the second half), all
    (whole cycles of the whole run)."""
    a = rec["_log"]
    t = a["t"]
    k_full = np.kron(np.eye(4), sim_k)
    theta, q = a["theta"], a["q"]
    if power == "sample":
        motor = np.einsum("ij,ij->i", a["thetad"], a["tau"])
        link = np.einsum("ij,ij->i", a["qd"], a["tau"])
    else:
        if power == "measured":
            theta, q = _quantise(theta), _quantise(q)
        motor, link = ex.sea_work_rates(theta, q, k_full, dt)
    half = t >= t[-1] / 2
    if window == "cycles":
        w = whole_cycles(t[half], a["xd_b"][half])
    elif window == "half":
        w = (float(t[half][0]), float(t[-1]))
    else:
        w = whole_cycles(t, a["xd_b"])
    return eta(t, motor, link, w)


# name -> (description, excite keywords, sim options, accounting, window)
VARIANTS = [
    ("default", "D = 0.02 k on the link velocity, 0.02 kg segments, zero-order-hold motor work, whole cycles",
     {}, {}, "zoh", "cycles"),
    ("sample power", "as default, motor power = backward difference of the command x torque after the jump",
     {}, {}, "sample", "cycles"),
    ("measured positions", "as default, theta and q quantised to the 14-bit sensors before differencing",
     {}, {}, "measured", "cycles"),
    ("D on deflection rate", "D = 0.02 k on thetad - qd (a damper in parallel with the spring)",
     {}, {"damping_on": "deflection"}, "zoh", "cycles"),
    ("D = 0.015 k", "damping ratio lowered", {}, {"damping_ratio": 0.015}, "zoh", "cycles"),
    ("D = 0.01 k", "damping ratio lowered", {}, {"damping_ratio": 0.01}, "zoh", "cycles"),
    ("D = 0.005 k", "damping ratio lowered", {}, {"damping_ratio": 0.005}, "zoh", "cycles"),
    ("no damping", "D = 0", {}, {"damping": False}, "zoh", "cycles"),
    ("segments 0.05 kg", "every leg segment 0.05 kg (the most the legs' mass budget allows)", {},
     {"segment_mass": 0.05}, "zoh", "cycles"),
    ("limit 5 rad/s", "every mode at the 5 rad/s velocity limit (ramps 5x shorter for M1-M4)",
     {"velocity_limit": 5.0}, {}, "zoh", "cycles"),
    ("limit 2.5 rad/s", "every mode at 2.5 rad/s (ramps 2x longer for M5, M6)", {"velocity_limit": 2.5}, {},
     "zoh", "cycles"),
    ("window: second half", "all of the second half, not whole cycles", {}, {}, "zoh", "half"),
    ("window: whole run", "whole cycles from the kick on", {}, {}, "zoh", "all"),
    ("physics 0.5 ms", "physics step 0.5 ms (two per control cycle)", {"physics_dt": 5e-4}, {}, "zoh", "cycles"),
]


def run(seconds: float, modes) -> tuple[list, dict]:
    robot = default()
    k = robot.leg_stiffness()
    rows, extra = [], {}
    for name, desc, kw, opts, power, window in VARIANTS:
        vals = []
        for m in modes:
            r = ex.excite(robot, m, seconds=seconds, sim_options=opts or None, **kw)
            v = eta_of(r, k, 1e-3, power, window) if r["valid"] else None
            vals.append((v, r["frequency_hz"], r["amplitude"], r["valid"]))
            if name == "default":
                extra[m] = r
        rows.append((name, desc, vals))
        print(f"{name:22s} " + " ".join("   n/a" if v is None else f"{v:+.3f}" for v, *_ in vals), file=sys.stderr)
    return rows, extra


def markdown(rows, modes, seconds, extra) -> str:
    load = os.getloadavg()
    out = ["# Spring exploitation eta per mode and modelling variant", "",
           f"Generated by `python tools/eta_variants.py --seconds {seconds:g}` on "
           f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, commit {commit()}, "
           f"{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs, load {load[0]:.1f}).", "",
           f"Pinned feet, standing posture, bang-bang excitation from rest for {seconds:g} s with the published "
           "excitation rows (5 rad/s for M5 and M6). eta = 1 - (positive motor work) / (positive link work); "
           "n/a: the excitation did not produce a valid oscillation (no sustained mode, see ebert-sim excite).", "",
           "| variant | " + " | ".join(f"M{m}" for m in modes) + " | what differs |",
           "|---|" + "---|" * len(modes) + "---|"]
    for name, desc, vals in rows:
        cells = ["n/a" if v is None else f"{v:.3f}" for v, *_ in vals]
        out.append(f"| {name} | " + " | ".join(cells) + f" | {desc} |")
    out += ["", "Default model, per mode: frequency, amplitude along the mode, and the effective damping ratio "
            "of a stiffness-proportional damper (D/k) omega / 2 at that frequency.", "",
            "| mode | frequency (Hz) | amplitude (mm) | (D/k) omega / 2 |", "|---|---|---|---|"]
    for m in modes:
        r = extra[m]
        f = r["frequency_hz"]
        out.append(f"| M{m} | {f:.2f} | {1e3 * r['amplitude']:.2f} | {0.02 * 2 * np.pi * f / 2:.2f} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--modes", default="1,2,3,4,5,6")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "eta_variants.md"))
    args = ap.parse_args(argv)
    modes = [int(m) for m in args.modes.split(",")]
    rows, extra = run(args.seconds, modes)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(markdown(rows, modes, args.seconds, extra))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
