"""ebert-analyze BAG [BAG ...]: numbers, PNG plots and a Markdown report of a recorded run.

  ebert-analyze runs/ebert_20261213_120000            # table + report.md + plots next to the bag
  ebert-analyze BAG --out DIR --json                   # the numbers as JSON on stdout
  ebert-analyze BAG_0 BAG_1                             # the pieces of one split recording

A result that does not describe an oscillation (too few periods, amplitude at the noise
floor, no firing, no messages) is marked: "valid": false and the reason in the JSON and the
report, exit status 1. Bags of different recordings (overlapping, or apart in time) are
refused unless --merge-runs. Unreadable or missing bags: one line, exit 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..analysis import animate
from ..analysis.run import read_bag, spectrum
from ..errors import EXIT_INVALID, UsageError, check_output_dir, main_guard, one_line
from . import print_json


def plots(data, out: Path, predicted_hz: float | None = None, dominant_hz: float | None = None) -> list[Path]:
    from ..analysis import plots as P

    written = []
    t0 = min((s.t[0] for s in data.streams.values() if len(s.t)), default=0.0)
    sig = data.streams.get("signal")
    if sig is not None and len(sig.t):
        fig = P.tau_z_timeline(sig.t - t0, sig.v[:, 0], sig.v[:, 1], sig.v[:, 4], sig.v[:, 2], sig.v[:, 3],
                               title=f"mode {data.mode}: tau_z, switching and the excitation")
        written.append(P.save(fig, out / "tau_z_timeline.png"))
    th, q = data.streams.get("motor_states.position"), data.streams.get("link_states.position")
    if th is not None and q is not None and len(th.t) and len(q.t):
        written.append(P.save(P.theta_q(th.t - t0, th.v, q.t - t0, q.v, ("fr_shoulder", "fr_hip", "fr_knee")),
                              out / "theta_q_fr.png"))
    proj = data.streams.get("projection")
    if proj is not None and len(proj.t) > 16:
        f, p = spectrum(proj.t, proj.v[:, 1])
        written.append(P.save(P.spectrum(f, p, dominant_hz, predicted_hz), out / "spectrum.png"))
    pose = data.streams.get("pose")
    if pose is not None and len(pose.t):
        written.append(P.save(P.trunk_path(pose.v[:, 0], pose.v[:, 1]), out / "trunk_path.png"))
    return written


def report(result: dict, pngs: list[Path], out: Path, bags) -> Path:
    lines = [f"# eBert run: {', '.join(str(b) for b in bags)}", ""]
    if not result.get("valid", True):
        lines += [f"**Not a valid result: {result['reason']}.** The numbers below do not describe an oscillation.", ""]
    lines += ["| quantity | value |", "|---|---|"]
    for key in ("mode", "dominant_frequency_hz", "predicted_frequency_hz", "secondary_frequency_hz", "xd_b_amplitude",
                "eta", "forward_velocity_mps"):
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


def analyse_bags(bags, merge_runs: bool = False):
    """(data, result) of the bags of one run; refuses bags of different runs unless merge_runs."""
    from ..analysis.run import analyse, bag_spans, predicted_frequency, same_run
    from ..recording.reindex import check, not_a_bag

    for b in bags:
        if why := not_a_bag(b):
            raise UsageError(why)
    for b in bags:
        if why := check(b):
            raise UsageError(f"{why}; repair it with `ebert-bag reindex {b}`")
    try:
        spans = bag_spans(bags) if len(bags) > 1 else []
        data = read_bag(bags)
    except Exception as exc:  # noqa: BLE001 - any reader failure is reported with the bag's name
        raise UsageError(f"cannot read {', '.join(map(str, bags))}: {one_line(exc)}") from None
    why = same_run(spans) if spans else ""
    if why and not merge_runs:
        raise UsageError(f"the bags are not one run: {why}; analyse them one by one, or pass --merge-runs")
    predicted = predicted_frequency(data.mode, data.posture) if data.mode else None
    result = analyse(data, predicted_hz=predicted)
    result["predicted_frequency_hz"] = predicted
    if why:
        result["merged_runs"] = why
    return data, result


def _main(args) -> int:
    data, result = analyse_bags(args.bags, args.merge_runs)
    out = check_output_dir("--out", args.out) if args.out else \
        check_output_dir("--out", str(args.bags[0]).rstrip("/") + "_analysis")
    pngs = plots(data, out, result.get("predicted_frequency_hz"), result.get("dominant_frequency_hz"))
    rep = report(result, pngs, out, args.bags)
    result.update(animate.for_analysis(args, out))
    result["report"] = str(rep)
    result["plots"] = [str(p) for p in pngs]
    if args.json:
        print_json(result, default=lambda o: float(o) if isinstance(o, np.floating) else str(o))
    else:
        print(rep.read_text())
    if not result["valid"]:
        print(f"ebert-analyze: no valid result: {result['reason']}", file=sys.stderr)
        return EXIT_INVALID
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ebert-analyze", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="rosbag2 directories (MCAP or SQLite) of one run")
    ap.add_argument("--out", help="directory for plots and report (default: <first bag>_analysis)")
    ap.add_argument("--merge-runs", action="store_true",
                    help="analyse bags of different recordings as one (refused otherwise)")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON on stdout")
    animate.add_arguments(ap)
    args = ap.parse_args(argv)
    return main_guard("ebert-analyze", _main, args)


if __name__ == "__main__":
    sys.exit(main())
