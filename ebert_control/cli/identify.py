"""ebert-identify: model parameters from recorded runs, written as the robot's calibration.

  ebert-identify springs BAG [BAG ...]     # spring rates from quasi-static motor sweeps
  ebert-identify modes BAG [BAG ...]       # mode frequencies and damping from free decays,
                                           # then damping ratio, COM, trunk mass (and spring scales)
  ... --out FILE        the calibration file (default config/calibration/<robot>.yaml)
  ... --json            the report as JSON on stdout
  ... --dry-run         report only, write nothing

The bags hold motor_states (with the drives' torque feedback as effort), link_states and
imu/data_raw, as the recorder writes them (`ebert-up --record`). `springs` wants sweeps of
one motor (group) at a time with the feet on the ground; `modes` wants a rest period at the
standing pose first (the statics of the COM and mass), then free decays (docs/identification.md).
The file is merged: `springs` replaces its springs section, `modes` its damping ratio and
trunk mass and COM; what the other wrote stays. Results outside plausible bounds are
refused with the reason (exit 1) and nothing is written.
"""
from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

import numpy as np

from .. import config
from ..errors import EXIT_INVALID, UsageError, check_output_file, main_guard, one_line
from ..provenance import commit
from ..robot import calibration_path, load
from . import print_json

SPRING_BOUNDS = (0.5, 2.0)           # fitted / description: outside this the sweep or the sensors are wrong
DAMPING_BOUNDS = (0.001, 0.2)        # s, D gain / spring rate
COM_SHIFT_MAX = 0.03                 # m from the description's COM
MASS_BOUNDS = (0.7, 1.3)             # fitted / description


def _read(bags):
    from ..identification import bagio
    from ..recording.reindex import check, not_a_bag

    for b in bags:
        if why := not_a_bag(b):
            raise UsageError(why)
        if why := check(b):
            raise UsageError(f"{why}; repair it with `ebert-bag reindex {b}`")
    try:
        return bagio.read(bags)
    except Exception as exc:  # noqa: BLE001 - any reader failure is reported with the bag's name
        raise UsageError(f"cannot read {', '.join(map(str, bags))}: {one_line(exc)}") from None


def calibration_of(path: Path, robot_name: str) -> config.Settings | None:
    """The calibration file of robot `robot_name` at `path`, None when there is none yet."""
    if not path.is_file():
        return None
    cal = config.load("calibration", path)
    if cal.robot != robot_name:
        raise UsageError(f"{path}: key 'robot': the file calibrates {cal.robot!r}, not {robot_name!r}")
    return cal


def existing(path: Path, robot_name: str) -> dict:
    """The calibration file's content as YAML data to add to and write back ({'robot': name}
    when there is none yet)."""
    cal = calibration_of(path, robot_name)
    return {"robot": robot_name} if cal is None else config.as_dict(cal)


def write_calibration(path: Path, cal: dict) -> None:
    """Validate and write (atomically)."""
    config.CALIBRATION_SCHEMA.check(cal, "", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    header = (f"# Calibration of robot {cal['robot']}: merged into config/robot.yaml's values by the\n"
              "# description loader (robot.py). Written by ebert-identify and ebert-commission.\n")
    config.write_yaml(path, cal, header)


def _provenance(kind: str, bags) -> dict:
    return {"bags": [str(Path(b).resolve()) for b in bags],
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "commit": commit(length=7, marker=""), "tool": f"ebert-identify {kind}"}


def springs_command(args) -> tuple[dict, dict, str]:
    from ..identification import springs as S

    base = load(args.robot, calibration=None)
    rec = _read(args.bags)
    res = S.fit(rec.theta, rec.q, rec.tau, rec.thetad, rec.qd)
    why = ""
    ratios = [res.k_shoulder / base.k_shoulder] + list((res.k_hip_knee / base.k_hip_knee).ravel())
    if not all(SPRING_BOUNDS[0] <= r <= SPRING_BOUNDS[1] for r in ratios):
        why = (f"fitted springs {np.round(ratios, 3).tolist()} x the description's (shoulder, hip-knee block) "
               f"are outside {list(SPRING_BOUNDS)}: check the sweep, the torque feedback's scale "
               "and the sensors' signs")
    report = {**res.report(base), **_provenance("springs", args.bags)}
    section = {"shoulder": round(res.k_shoulder, 5), "hip_knee": np.round(res.k_hip_knee, 5).tolist()}
    return {"springs": section}, report, why


def modes_command(args) -> tuple[dict, dict, str]:
    from ..identification import fit as F
    from ..identification import modes as M

    base = config.load("robot", args.robot)
    out = Path(args.out) if args.out else calibration_path(base.name)
    cal = calibration_of(out, base.name)
    have_springs = cal is not None and cal.springs is not None and not args.fit_springs
    robot = load(args.robot, calibration=None)
    if have_springs:
        import dataclasses

        from ..robot import from_settings

        merged = from_settings(config.with_values(base, {"springs": cal.springs}, str(out)))
        robot = dataclasses.replace(robot, k_shoulder=merged.k_shoulder, k_hip_knee=merged.k_hip_knee)
    rec = _read(args.bags)
    if not np.all(np.isfinite(rec.accel)):
        raise UsageError("the bags hold no imu/data_raw: the statics (COM, mass) need the accelerometer at rest")
    rest, estimates = M.identify(rec, robot)
    mf = F.fit(robot, rest, estimates, hold_springs=have_springs)
    p = mf.parameters
    why = []
    if not DAMPING_BOUNDS[0] <= p["damping_ratio"] <= DAMPING_BOUNDS[1]:
        why.append(f"damping ratio {p['damping_ratio']:.4f} s outside {list(DAMPING_BOUNDS)}")
    shift = float(np.hypot(p["com_x"] - robot.trunk_com[0], p["com_y"] - robot.trunk_com[1]))
    if shift > COM_SHIFT_MAX:
        why.append(f"COM {shift * 1e3:.1f} mm from the description's (more than {COM_SHIFT_MAX * 1e3:.0f} mm)")
    if not MASS_BOUNDS[0] <= p["trunk_mass"] / robot.trunk_mass <= MASS_BOUNDS[1]:
        why.append(f"trunk mass {p['trunk_mass']:.3f} kg is {p['trunk_mass'] / robot.trunk_mass:.2f} x the "
                   f"description's, outside {list(MASS_BOUNDS)}")
    report = {**mf.report(), "springs_held": have_springs,
              "decays": {m: [{"start_s": round(d.start, 3), "frequency_hz": round(d.frequency_hz, 5),
                              "damping_ratio": round(d.damping_ratio, 5), "share": round(d.share, 3),
                              "rms": round(d.rms, 4)} for d in e.decays] for m, e in estimates.items()},
              **_provenance("modes", args.bags)}
    com = [round(p["com_x"], 6), round(p["com_y"], 6), round(float(robot.trunk_com[2]), 6)]
    section = {"damping_ratio": round(p["damping_ratio"], 6), "trunk": {"mass": round(p["trunk_mass"], 5), "com": com}}
    if args.springs_from_modes:
        if have_springs:
            raise UsageError("--springs-from-modes with springs from a sweep in the file: pass --fit-springs too")
        section["springs"] = {"shoulder": round(robot.k_shoulder * p["spring_scale_shoulder"], 5),
                              "hip_knee": np.round(robot.k_hip_knee * p["spring_scale_hip_knee"], 5).tolist()}
    return section, report, "; ".join(why)


def _table(kind: str, report: dict) -> str:
    if kind == "springs":
        lines = ["| leg | k_shoulder | k_hh | k_hk | k_kk | (N m/rad, +- 1 sigma) |", "|---|---|---|---|---|---|"]
        for leg, v in report["legs"].items():
            k, s = v["k_hip_knee"], v["std"]
            lines.append(f"| {leg} | {v['k_shoulder']:.4f} +- {s['k_shoulder']:.4f} | {k[0][0]:.4f} +- {s['k_hh']:.4f} "
                         f"| {k[0][1]:.4f} +- {s['k_hk']:.4f} | {k[1][1]:.4f} +- {s['k_kk']:.4f} | |")
        k = report["k_hip_knee"]
        lines.append(f"| all | {report['k_shoulder']:.4f} | {k[0][0]:.4f} | {k[0][1]:.4f} | {k[1][1]:.4f} | |")
        m = report["model"]
        lines.append(f"| model | {m['k_shoulder']:.4f} | {m['k_hip_knee'][0][0]:.4f} | {m['k_hip_knee'][0][1]:.4f} "
                     f"| {m['k_hip_knee'][1][1]:.4f} | |")
        return "\n".join(lines)
    lines = ["| mode | measured Hz | model Hz | fitted Hz | measured zeta | model zeta | fitted zeta |",
             "|---|---|---|---|---|---|---|"]
    for m, v in report["modes"].items():
        lines.append(f"| {m} | {v['measured_hz']:.4f} +- {v['measured_hz_std']:.4f} | {v['model_hz']:.4f} | "
                     f"{v['fitted_hz']:.4f} | {v['measured_zeta']:.4f} +- {v['measured_zeta_std']:.4f} | "
                     f"{v['model_zeta']:.4f} | {v['fitted_zeta']:.4f} |")
    lines += ["", "| parameter | description | fitted | std |", "|---|---|---|---|"]
    for k, v in report["parameters"].items():
        held = " (held)" if v.get("held") else ""
        lines.append(f"| {k} | {v['nominal']:.6g} | {v['fitted']:.6g}{held} | {v['std']:.2g} |")
    return "\n".join(lines)


def _main(args) -> int:
    base = config.load("robot", args.robot)
    out = Path(args.out) if args.out else calibration_path(base.name)
    if not args.dry_run:
        if not args.out:
            out.parent.mkdir(parents=True, exist_ok=True)
        check_output_file("--out", out)
    cal = existing(out, base.name)
    from ..identification.springs import IdentificationError

    try:
        section, report, why = (springs_command if args.kind == "springs" else modes_command)(args)
    except IdentificationError as exc:
        print(f"ebert-identify {args.kind}: {one_line(exc)}", file=sys.stderr)
        return EXIT_INVALID
    report["valid"] = not why
    if why:
        report["reason"] = why
    if args.json:
        print_json({"kind": args.kind, "calibration": str(out), "values": section, "report": report})
    else:
        print(_table(args.kind, report))
    if why:
        print(f"ebert-identify {args.kind}: refused, nothing written: {why}", file=sys.stderr)
        return EXIT_INVALID
    if args.dry_run:
        return 0
    for k, v in section.items():
        if k == "trunk":
            cal.setdefault("trunk", {}).update(v)
        else:
            cal[k] = v
    cal.setdefault("report", {})[args.kind] = report
    write_calibration(out, cal)
    print(f"ebert-identify {args.kind}: wrote {out}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ebert-identify", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=("springs", "modes"), help="what to identify")
    ap.add_argument("bags", nargs="+", help="rosbag2 directories of one run")
    ap.add_argument("--out", help="calibration file (default: config/calibration/<robot name>.yaml)")
    ap.add_argument("--robot", help="robot description (default: config/robot.yaml)")
    ap.add_argument("--json", action="store_true", help="print the report as JSON")
    ap.add_argument("--dry-run", action="store_true", help="report only, write nothing")
    ap.add_argument("--fit-springs", action="store_true",
                    help="modes: fit the spring scales even when the file holds springs from a sweep")
    ap.add_argument("--springs-from-modes", action="store_true",
                    help="modes: write the fitted spring scales into the springs section")
    args = ap.parse_args(argv)
    return main_guard(f"ebert-identify {args.kind}", _main, args)


if __name__ == "__main__":
    sys.exit(main())
