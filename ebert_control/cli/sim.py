"""ebert-sim: simulation experiments (MuJoCo, headless, controller core in the loop).

  ebert-sim excite --mode 1..6 [--seconds S] [--velocity-limit V] [--out DIR] [--json]

  ebert-sim step --mode 1..6 [--excite S] [--seconds S] [--out DIR] [--json]

  ebert-sim optimise --mode 1..6 --trials N [--workers W] [--storage URL] [--study NAME]
                     [--profile-out PATH] [--out DIR] [--json]

  ebert-sim grid [--seconds 40] [--modes 1,2,..] [--workers W] [--out DIR] [--json]

Each prints a table and writes a JSON record and PNG plots into --out; --json prints the
record on stdout instead of the table.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import print_json
from ..analysis import animate


def _record(r: dict, path: Path, as_json: bool) -> bool:
    """Write the JSON record; with --json also print it (and the caller prints no table)."""
    path.write_text(json.dumps(r, indent=2))
    if as_json:
        print_json(r)
    return as_json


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
    if args.animate:
        r["animation"] = str(animate.write_gif(out / f"excite_mode{args.mode}.gif", robot, animate.from_sim_log(log),
                                               args.slow, f"ebert-sim excite mode {args.mode}"))
    if _record(r, record_path, args.json):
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
    print(f"  wrote {record_path} and {png}" + (f" and {r['animation']}" if args.animate else ""))
    return 0


def cmd_step(args) -> int:
    from ..robot import default
    from ..sim.experiments import step

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r = step(default(), args.mode, excite_seconds=args.excite, step_seconds=args.seconds, profile=args.profile,
             keep_log=args.animate)
    log = r.pop("_log", None)
    if args.animate:
        r["animation"] = str(animate.write_gif(out / f"step_mode{args.mode}.gif", default(), animate.from_sim_log(log),
                                               args.slow, f"ebert-sim step mode {args.mode}"))
    path = out / f"step_mode{args.mode}.json"
    if _record(r, path, args.json):
        return 0
    print(f"step mode {args.mode} (stepping posture, free feet; {args.excite:g} s excitation, then "
          f"{args.seconds:g} s stepping; published {args.profile} parameters)")
    print(f"  forward velocity   {r['forward_velocity_mps']:+.4f} m/s (lateral drift {r['lateral_drift_mps']:+.4f} m/s)")
    print("  gait frequency     " + ", ".join(f"{f:.2f} Hz" for f in r["gait_frequency_peaks_hz"]))
    print(f"  upright            {r['upright']} (lowest trunk height {r['min_height_m']:.3f} m)")
    print(f"  speed              {r['realtime_factor']:.1f}x real time")
    print(f"  wrote {path}" + (f" and {r['animation']}" if args.animate else ""))
    return 0


def cmd_optimise(args) -> int:
    from ..sim import optimise as opt

    out = Path(args.out)
    storage = args.storage or opt.default_storage(out)
    r = opt.optimise(args.mode, args.trials, storage, study_name=args.study, workers=args.workers, seed=args.seed,
                     excite_seconds=args.excite, step_seconds=args.seconds, progress=not args.json)
    profile_path = Path(args.profile_out) if args.profile_out else out / "controller_optimised.yaml"
    profile_path.parent.mkdir(parents=True, exist_ok=True)
    r["profile_file"] = str(profile_path)
    r["written_row"] = opt.write_profile(profile_path, args.mode, r["best_params"])
    r["plots"] = [str(_plot_study(storage, r["study"], out / f"optimise_mode{args.mode}.png"))]
    path = out / f"optimise_mode{args.mode}.json"
    if _record(r, path, args.json):
        return 0
    print(f"optimise mode {args.mode}: CMA-ES, {args.trials} trials ({r['trials_in_study']} in study {r['study']}), "
          f"{args.workers} worker(s), {r['wall_s']:.0f} s")
    print(f"  {'':10s} {'front hip':>9s} {'front knee':>10s} {'hind hip':>9s} {'hind knee':>9s} {'theta_hat':>9s} "
          f"{'velocity':>10s}")
    for label, p, v in (("published", r["start_params"], r["start_forward_velocity_mps"]),
                        ("best", r["best_params"], r["best_forward_velocity_mps"])):
        vtxt = f"{v:+.4f} m/s" if v is not None else "     n/a"
        print(f"  {label:10s} {p['front_hip']:+9.3f} {p['front_knee']:+10.3f} {p['hind_hip']:+9.3f} "
              f"{p['hind_knee']:+9.3f} {p['theta_hat']:9.3f} {vtxt:>10s}")
    print(f"  best trial {r['best_trial']}, upright {r['best_upright']}, gait peaks "
          + ", ".join(f"{f:.2f} Hz" for f in r["best_gait_frequency_peaks_hz"] or []))
    print(f"  wrote {profile_path} (profile sim, locomotion mode {args.mode}), {path}, {r['plots'][0]}")
    return 0


def _plot_study(storage: str, study_name: str, png: Path) -> Path:
    import matplotlib
    import optuna

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    study = optuna.load_study(study_name=study_name, storage=storage)
    done = [t for t in study.get_trials(deepcopy=False) if t.value is not None]
    n = [t.number for t in done]
    v = [t.user_attrs.get("forward_velocity_mps", t.value) for t in done]
    up = [t.user_attrs.get("upright", True) for t in done]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.scatter([a for a, u in zip(n, up) if u], [b for b, u in zip(v, up) if u], s=10, label="upright")
    ax.scatter([a for a, u in zip(n, up) if not u], [b for b, u in zip(v, up) if not u], s=10, marker="x",
               label="fell (scored -1)")
    best = np.maximum.accumulate([t.value for t in done]) if done else []
    ax.plot(n, np.maximum(best, min(v) if v else 0), color="k", lw=1, label="best so far")
    ax.axhline(0.03, color="r", lw=0.8, ls="--", label="0.03 m/s")
    ax.set_xlabel("trial")
    ax.set_ylabel("forward velocity [m/s]")
    ax.set_title(study_name)
    ax.legend(fontsize=8)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png


def cmd_grid(args) -> int:
    from ..sim.experiments import GRID, grid

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    modes = tuple(int(m) for m in args.modes.split(","))
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=len(GRID) * len(modes), desc="posture grid", unit="run")
    r = grid(modes, args.seconds, args.workers, progress=(lambda d, t: bar.update(1)) if bar else None)
    if bar is not None:
        bar.close()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({c["posture"] for c in r["cells"]})
    dist = np.array([[next(c["dx_m"] for c in r["cells"] if c["posture"] == nm and c["mode"] == m) for m in modes]
                     for nm in names])
    fig, ax = plt.subplots(figsize=(6, 8))
    lim = max(np.abs(dist).max(), 1e-6) * 1e3
    im = ax.imshow(dist * 1e3, cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
    ax.set_xticks(range(len(modes)), [f"M{m}" for m in modes])
    ax.set_yticks(range(len(names)), [n.replace("grid_", "ijkl ") for n in names])
    fig.colorbar(im, label=f"forward displacement in {args.seconds:g} s [mm]")
    ax.set_title("posture grid: bang-bang only, free feet")
    fig.tight_layout()
    png = out / "grid.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    r["plots"] = [str(png)]
    path = out / "grid.json"
    if _record(r, path, args.json):
        return 0
    print(f"posture grid: {len(names)} postures x {len(modes)} modes, {args.seconds:g} s each, bang-bang only, "
          f"free feet ({r['wall_s']:.0f} s on {args.workers} workers)")
    print("  ijkl  hip_F  knee_F hip_H  knee_H  " + "  ".join(f"{'M' + str(m):>8s}" for m in modes)
          + "   (x displacement mm; * fell)")
    for nm, row in zip(names, dist):
        i, j, k, l = (int(c) for c in nm[-4:])
        cells = {c["mode"]: c for c in r["cells"] if c["posture"] == nm}
        vals = "  ".join(f"{1e3 * v:+7.1f}{'*' if not cells[m]['upright'] else ' '}" for v, m in zip(row, modes))
        print(f"  {nm[-4:]}  {0.4 + 0.1 * i:5.2f} {-0.4 - 0.1 * j:6.2f} {0.4 - 0.1 * k:5.2f} {-0.4 + 0.1 * l:6.2f}  {vals}")
    print("  forward in every mode: " + (", ".join(r["forward_in_all_modes"]) or "none"))
    print(f"  wrote {path} and {png}")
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
    animate.add_arguments(e)
    e.set_defaults(func=cmd_excite)
    st = sub.add_parser("step", help="excitation then stepping, free feet, stepping posture")
    st.add_argument("--mode", type=int, required=True, choices=range(1, 7))
    st.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    st.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping")
    st.add_argument("--profile", default="sim", choices=("sim", "hardware"))
    st.add_argument("--out", default="out/sim")
    st.add_argument("--json", action="store_true")
    animate.add_arguments(st)
    st.set_defaults(func=cmd_step)
    o = sub.add_parser("optimise", help="CMA-ES over the step lengths and theta_hat (Optuna)")
    o.add_argument("--mode", type=int, required=True, choices=range(1, 7))
    o.add_argument("--trials", type=int, required=True, help="trials to run now (a study continues)")
    o.add_argument("--workers", type=int, default=1, help="worker processes sharing the study")
    o.add_argument("--storage", default=None,
                   help="Optuna RDB URL (default sqlite:///OUT/optuna.db; e.g. postgresql://user@host/db)")
    o.add_argument("--study", default=None, help="study name (default ebert_step_mode<M>_sim)")
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    o.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping per trial")
    o.add_argument("--profile-out", default=None,
                   help="controller YAML to write the best row into (default OUT/controller_optimised.yaml)")
    o.add_argument("--out", default="out/sim")
    o.add_argument("--json", action="store_true")
    o.set_defaults(func=cmd_optimise)
    g = sub.add_parser("grid", help="16-posture x 6-mode search, bang-bang only, free feet")
    g.add_argument("--seconds", type=float, default=40.0)
    g.add_argument("--modes", default="1,2,3,4,5,6")
    g.add_argument("--workers", type=int, default=2)
    g.add_argument("--out", default="out/sim")
    g.add_argument("--json", action="store_true")
    g.set_defaults(func=cmd_grid)
    args = ap.parse_args(argv)
    if getattr(args, "trials", 1) < 1 or getattr(args, "workers", 1) < 1:
        print("ebert-sim: --trials and --workers must be at least 1", file=sys.stderr)
        return 2
    if getattr(args, "modes", None) is not None and not set(args.modes.split(",")) <= set("123456"):
        print(f"ebert-sim: --modes must list modes 1..6, not {args.modes!r}", file=sys.stderr)
        return 2
    if getattr(args, "velocity_limit", None) is not None and not 0 < args.velocity_limit <= 5.0:
        print("ebert-sim: --velocity-limit must be in (0, 5] rad/s", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
