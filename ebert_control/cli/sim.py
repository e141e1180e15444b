"""ebert-sim: simulation experiments (MuJoCo, headless, controller core in the loop).

  ebert-sim excite --mode 1..6 [--seconds S] [--velocity-limit V] [--out DIR] [--json]

  ebert-sim step --mode 1..6 [--excite S] [--seconds S] [--out DIR] [--json]

Prints a table, writes a JSON record (excite also a PNG). (optimise and grid: not yet.)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import print_json


def cmd_excite(args) -> int:
    from ..robot import default
    from ..sim.experiments import excite

    robot = default()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r = excite(robot, args.mode, seconds=args.seconds, velocity_limit=args.velocity_limit, profile=args.profile)
    log, disp = r.pop("_log"), r.pop("_displacement")
    record_path = out / f"excite_mode{args.mode}.json"
    png = out / f"excite_mode{args.mode}.png"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    ax[0].plot(log["t"], disp * 1e3, lw=0.8)
    ax[0].set_ylabel("along the mode [mm]")
    ax[1].plot(log["t"], log["tau_z"], lw=0.8, label="tau_z [N m]")
    ax[1].plot(log["t"], log["theta_z"], lw=0.8, label="theta_z [rad]")
    ax[1].legend(loc="upper right")
    ax[2].plot(log["t"], log["theta"][:, 1], lw=0.8, label="theta fr_hip")
    ax[2].plot(log["t"], log["q"][:, 1], lw=0.8, label="q fr_hip")
    ax[2].legend(loc="upper right")
    ax[2].set_xlabel("t [s]")
    ax[0].set_title(f"mode {args.mode}: {r['frequency_hz']:.3f} Hz (linear {r['predicted_frequency_hz']:.3f} Hz), "
                    f"eta {r['eta']:.3f}")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    r["plots"] = [str(png)]
    record_path.write_text(json.dumps(r, indent=2))
    if args.json:
        print_json(r)
        return 0
    print(f"excite mode {args.mode} ({args.seconds:g} s, pinned feet, velocity limit {r['velocity_limit']:g} rad/s)")
    print(f"  frequency      {r['frequency_hz']:.3f} Hz   (linear prediction {r['predicted_frequency_hz']:.3f} Hz, "
          f"{100 * (r['frequency_hz'] / r['predicted_frequency_hz'] - 1):+.1f} %)")
    print(f"  amplitude      {r['amplitude'] * 1e3:.2f} mm along the mode (rotations scaled)")
    print(f"  eta            {r['eta']:.3f}")
    print(f"  firings        {r['firings']}, |xd_b| at firing / amplitude: median "
          f"{r['xd_b_at_firing_over_amplitude_median']:.3f}")
    amp = {k: v for k, v in r["amplification"].items() if v is not None}
    print("  amplification  " + ", ".join(f"{k} {v:.2f}" for k, v in amp.items()))
    print(f"  speed          {r['realtime_factor']:.1f}x real time")
    print(f"  wrote {record_path} and {png}")
    return 0


def cmd_step(args) -> int:
    from ..robot import default
    from ..sim.experiments import step

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r = step(default(), args.mode, excite_seconds=args.excite, step_seconds=args.seconds, profile=args.profile)
    path = out / f"step_mode{args.mode}.json"
    path.write_text(json.dumps(r, indent=2))
    if args.json:
        print_json(r)
        return 0
    print(f"step mode {args.mode} (stepping posture, free feet; {args.excite:g} s excitation, then "
          f"{args.seconds:g} s stepping; published {args.profile} parameters)")
    print(f"  forward velocity   {r['forward_velocity_mps']:+.4f} m/s (lateral drift {r['lateral_drift_mps']:+.4f} m/s)")
    print("  gait frequency     " + ", ".join(f"{f:.2f} Hz" for f in r["gait_frequency_peaks_hz"]))
    print(f"  upright            {r['upright']} (lowest trunk height {r['min_height_m']:.3f} m)")
    print(f"  speed              {r['realtime_factor']:.1f}x real time")
    print(f"  wrote {path}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ebert-sim", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    e = sub.add_parser("excite", help="bang-bang excitation of one mode, pinned feet")
    e.add_argument("--mode", type=int, required=True, choices=range(1, 7))
    e.add_argument("--seconds", type=float, default=12.0)
    e.add_argument("--velocity-limit", type=float, default=None,
                   help="rad/s (default: published; 5 for the fast modes M5, M6)")
    e.add_argument("--profile", default="sim", choices=("sim", "hardware"))
    e.add_argument("--out", default="out/sim")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_excite)
    st = sub.add_parser("step", help="excitation then stepping, free feet, stepping posture")
    st.add_argument("--mode", type=int, required=True, choices=range(1, 7))
    st.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    st.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping")
    st.add_argument("--profile", default="sim", choices=("sim", "hardware"))
    st.add_argument("--out", default="out/sim")
    st.add_argument("--json", action="store_true")
    st.set_defaults(func=cmd_step)
    args = ap.parse_args(argv)
    if getattr(args, "velocity_limit", None) is not None and not 0 < args.velocity_limit <= 5.0:
        print("ebert-sim: --velocity-limit must be in (0, 5] rad/s", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
