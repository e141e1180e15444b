#!/usr/bin/env python3
"""Per-call cost of the tau_z projections (estimation/projection.py), linear against nnm, in
one process: both project the same precomputed 1 kHz samples of a mode oscillating at a
given |tau_z| amplitude (tau - tau_eq along the mode's nnm direction there, so that the nnm
projection meets its turning points and looks up its table twice a cycle). Repeats
alternate the two; the figure per projection is the fastest repeat's time per call.

    python tools/projection_cost.py [--mode 3] [--amplitude 2.0] [--samples 20000] [--repeats 7]

Prints JSON: us per call for each, their ratio, and the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from ebert_control import config
from ebert_control.estimation.projection import projector_from_modes
from ebert_control.robot import default


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", type=int, default=3)
    ap.add_argument("--amplitude", type=float, default=2.0, help="N m: |tau_z| at the turning points")
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    modes, robot = config.load("modes"), default()
    lin = projector_from_modes(modes, "standing", args.mode, robot)
    f = modes.postures["standing"].modes[args.mode].frequency_hz
    table = projector_from_modes(modes, "standing", args.mode, robot, "nnm").table
    u = {s: table.direction(s, args.amplitude) for s in (1, -1)}
    t = np.arange(args.samples) * 0.001
    c = args.amplitude * np.cos(2 * np.pi * f * t)
    xd = (args.amplitude * np.sin(2 * np.pi * f * t)).tolist()
    taus = [np.asarray(lin.tau_eq) + ci * u[1 if ci > 0 else -1] / (lin.w_unit @ u[1 if ci > 0 else -1]) for ci in c]
    best = {"linear": np.inf, "nnm": np.inf}
    for _ in range(args.repeats):
        for name in best:
            p = lin if name == "linear" else projector_from_modes(modes, "standing", args.mode, robot, "nnm")
            tau_z = p.tau_z
            t0 = time.perf_counter()
            for tau, x in zip(taus, xd, strict=True):
                tau_z(tau, x)
            best[name] = min(best[name], (time.perf_counter() - t0) / args.samples)
    print(json.dumps({"mode": args.mode, "amplitude_nm": args.amplitude, "samples": args.samples,
                      "repeats": args.repeats, "linear_us": best["linear"] * 1e6, "nnm_us": best["nnm"] * 1e6,
                      "ratio": best["nnm"] / best["linear"], "load_average": list(os.getloadavg())}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
