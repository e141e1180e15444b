"""ebert-analyze BAG [BAG ...]: numbers, PNG plots and a Markdown report of a recorded run.

  ebert-analyze runs/ebert_20261213_120000            # table + report.md + plots next to the bag
  ebert-analyze BAG --out DIR --json                   # the numbers as JSON on stdout
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from . import print_json

from ..analysis import animate
from ..analysis.run import analyse, read_bag, spectrum


def plots(data, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    t0 = min((s.t[0] for s in data.streams.values() if len(s.t)), default=0.0)
    sig = data.streams.get("signal")
    if sig is not None and len(sig.t):
        fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        ax[0].plot(sig.t - t0, sig.v[:, 0], lw=0.8, label="tau_z [N m]")
        ax[0].fill_between(sig.t - t0, 0, 1, where=sig.v[:, 2] > 0.5, color="orange", alpha=0.3,
                           transform=ax[0].get_xaxis_transform(), label="armed")
        ax[0].fill_between(sig.t - t0, 0, 1, where=sig.v[:, 3] > 0.5, color="red", alpha=0.3,
                           transform=ax[0].get_xaxis_transform(), label="fired")
        ax[0].legend(loc="upper right")
        ax[1].plot(sig.t - t0, sig.v[:, 4], lw=0.8, label="theta_z [rad]")
        ax[1].plot(sig.t - t0, sig.v[:, 1], lw=0.8, label="xd_b [m/s]")
        ax[1].set_xlabel("t [s]")
        ax[1].legend(loc="upper right")
        written.append(_save(fig, out / "tau_z_timeline.png"))
    th, q = data.streams.get("motor_states.position"), data.streams.get("link_states.position")
    if th is not None and q is not None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
        for j, (ax, name) in enumerate(zip(axes, ("fr_shoulder", "fr_hip", "fr_knee"))):
            ax.plot(th.t - t0, th.v[:, j], lw=0.8, label="theta")
            ax.plot(q.t - t0, q.v[:, j], lw=0.8, label="q")
            ax.set_ylabel(f"{name} [rad]")
        axes[0].legend(loc="upper right")
        axes[-1].set_xlabel("t [s]")
        written.append(_save(fig, out / "theta_q_fr.png"))
    proj = data.streams.get("projection")
    if proj is not None and len(proj.t) > 16:
        f, p = spectrum(proj.t, proj.v[:, 1])
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.semilogy(f, p + 1e-20)
        ax.set_xlim(0, 20)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("PSD of xd_b")
        written.append(_save(fig, out / "spectrum.png"))
    pose = data.streams.get("pose")
    if pose is not None and len(pose.t):
        fig, ax = plt.subplots(figsize=(5, 5))
        ax.plot(pose.v[:, 0], pose.v[:, 1])
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("trunk path, seen from above")
        written.append(_save(fig, out / "trunk_path.png"))
    return written


def _save(fig, path):
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def report(result: dict, pngs: list[Path], out: Path, bags) -> Path:
    lines = [f"# eBert run: {', '.join(str(b) for b in bags)}", "", "| quantity | value |", "|---|---|"]
    for key in ("mode", "dominant_frequency_hz", "secondary_frequency_hz", "xd_b_amplitude", "eta",
                "forward_velocity_mps"):
        v = result.get(key)
        lines.append(f"| {key} | {v:.4g} |" if isinstance(v, float) else f"| {key} | {v} |")
    lines.append(f"| bang-bang firings | {len(result.get('firing_times_s', []))} |")
    if "amplification" in result:
        lines += ["", "Amplification (q amplitude / theta amplitude):", "", "| joint | ratio |", "|---|---|"]
        lines += [f"| {k} | {'-' if v is None else f'{v:.3f}'} |" for k, v in result["amplification"].items()]
    lines += ["", "Messages per stream: " + ", ".join(f"{k} {v}" for k, v in result["topics"].items()), ""]
    lines += [f"![{p.stem}]({p.name})" for p in pngs]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ebert-analyze", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="rosbag2 directories (MCAP or SQLite) of one run")
    ap.add_argument("--out", help="directory for plots and report (default: <first bag>_analysis)")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON on stdout")
    animate.add_arguments(ap)
    args = ap.parse_args(argv)
    for b in args.bags:
        if not Path(b).exists():
            print(f"ebert-analyze: {b}: no such bag", file=sys.stderr)
            return 2
    from ..recording.reindex import check

    for b in args.bags:
        if why := check(b):
            print(f"ebert-analyze: {why}; repair it with `ebert-bag reindex {b}`", file=sys.stderr)
            return 2
    try:
        data = read_bag(args.bags)
    except Exception as exc:  # noqa: BLE001 - any reader failure is reported with the bag's name
        print(f"ebert-analyze: cannot read {args.bags}: {exc}", file=sys.stderr)
        return 2
    result = analyse(data)
    out = Path(args.out) if args.out else Path(str(args.bags[0]).rstrip("/") + "_analysis")
    out.mkdir(parents=True, exist_ok=True)
    pngs = plots(data, out)
    rep = report(result, pngs, out, args.bags)
    result.update(animate.for_analysis(args, out))
    result["report"] = str(rep)
    result["plots"] = [str(p) for p in pngs]
    if args.json:
        print_json(result, default=lambda o: float(o) if isinstance(o, np.floating) else str(o))
    else:
        print(rep.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
