"""ebert-sim: simulation experiments (MuJoCo, headless, controller core in the loop).

  ebert-sim excite --mode 1..6 [--seconds S] [--velocity-limit V] [--controller-config FILE]
                   [--injection linear|nnm] [--projection linear|nnm] [--theta-hat R] [--out DIR] [--json]

  ebert-sim step --mode 1..6 [--excite S] [--seconds S] [--controller-config FILE] [--out DIR] [--json]

  ebert-sim optimise --mode 1..6 --trials N [--workers W] [--storage URL] [--study NAME]
                     [--profile-out PATH] [--out DIR] [--json]

  ebert-sim gaitmap [--modes 1,3,..] [--theta-hat-factors 0.5,1,..] [--step-scales 0.5,1,..]
                    [--excite S] [--seconds S] [--window S] [--controller-config FILE]
                    [--workers W] [--storage URL] [--map-out FILE] [--out DIR] [--json]

  ebert-sim robustness --mode 1..6 [--models 20] [--seed 0] [--controller-config FILE] [--out DIR] [--json]

  ebert-sim drive --speeds 0.03,0.06,.. [--seconds 20] [--continuous] [--map FILE] [--out DIR] [--json]

  ebert-sim grid [--seconds 40] [--modes 1,2,..] [--workers W] [--out DIR] [--json]

  ebert-sim grid ... --resume OUT/grid.json     continue an interrupted grid

--controller-config FILE runs the rows of another controller file (e.g.
config/controller_optimised.yaml) instead of config/controller.yaml, here and in the worker
processes; gaitmap maps config/controller_robust.yaml's rows unless told otherwise.

Each prints a table and writes a JSON record and PNG plots into --out; --json prints the
record on stdout instead of the table. Bad arguments, output paths or configuration files
are refused before any work (one line, exit 2). A result that cannot be stood behind (too
few periods, nothing oscillated, the controller never fired) says why and exits 1 (the
JSON record has "valid": false and the reason). Ctrl-C stops optimise and grid after the
trials or cells in progress, writes what finished, prints how to resume and exits 130.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..analysis import animate
from ..errors import (
    EXIT_INVALID,
    UsageError,
    check_at_least,
    check_output_dir,
    check_output_file,
    check_positive,
    check_range,
    interrupted,
    main_guard,
    one_line,
)
from ..params import choices
from ..provenance import commit
from . import print_json
from .arguments import check_storage


def _record(r: dict, path: Path, as_json: bool) -> bool:
    """Write the JSON record; with --json also print it (and the caller prints no table)."""
    path.write_text(json.dumps(r, indent=2))
    if as_json:
        print_json(r)
    return as_json


def _invalid(what: str, r: dict) -> int:
    """An experiment whose result cannot be stood behind: say why; exit status 1."""
    print(f"ebert-sim: {what}: no valid result: {r['reason']}", file=sys.stderr)
    return EXIT_INVALID


def add_controller_config(parser) -> None:
    """--controller-config FILE: the controller file whose rows a command runs (default
    config/controller.yaml); checked before any work by _check."""
    parser.add_argument("--controller-config", default=None, metavar="FILE",
                        help="controller YAML whose rows to run (default config/controller.yaml; "
                             "e.g. config/controller_optimised.yaml)")


def _configs(args) -> None:
    """Every file the experiments read, validated before any work (a bad one: one line, exit 2);
    the row the command runs must exist in the controller file."""
    from .. import config
    from ..robot import default

    default()
    ctl = config.load("controller")
    config.load("modes")
    mode_index, profile = getattr(args, "mode", None), getattr(args, "profile", "sim")
    if mode_index is not None and args.command in ("step", "optimise", "robustness") \
            and mode_index not in ctl.profiles[profile].locomotion:
        raise UsageError(f"{config.file_of('controller')}: key 'profiles.{profile}.locomotion.{mode_index}': missing "
                         f"(no locomotion row for mode {mode_index} in profile {profile})")


def controller_source() -> str:
    """The controller file the run uses, for the records ('config/controller.yaml' or the file given)."""
    from .. import config

    return str(config.file_of("controller"))


def _plane_plot(robot, r: dict, log: dict, out: Path) -> Path:
    """The run's mode-plane path and phase portrait over the NNM orbit nearest its amplitude
    (when the modes file has the mode's nnm table)."""
    from .. import config
    from ..analysis import plots
    from ..modes.hysteresis import nnm_orbit_near, plane_figure
    from ..modes.linear import analyse, task_scale

    a = analyse(robot, r["posture"])
    entry = config.load("modes").postures[r["posture"]].modes[r["mode"]]
    half = log["t"] >= r["seconds"] / 2
    orbit = nnm_orbit_near(robot, r["posture"], r["mode"], entry, r["amplitude"])
    h = "n/a" if r["hysteresis"] is None else f"{r['hysteresis']:.4f}"
    fig = plane_figure(log["t"][half], log["x"][half], a.x_eq, task_scale(robot), a.modes[r["mode"] - 1].v, orbit,
                       f"mode {r['mode']}, injection {r['injection']}, projection {r['projection']}, theta_hat "
                       f"{r['theta_hat']:g} rad: amplitude "
                       f"{r['amplitude'] * 1e3:.2f} mm, hysteresis {h}")
    import time

    fig.text(0.99, 0.005, f"ebert-sim excite, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {commit()}",
             fontsize=6, ha="right", va="bottom", color="0.4")
    proj = "" if r["projection"] == "linear" else f"_projection-{r['projection']}"
    return plots.save(fig, out / f"excite_mode{r['mode']}_{r['injection']}_{r['theta_hat']:g}{proj}_plane.png")


def cmd_excite(args) -> int:
    from ..analysis import plots
    from ..robot import default
    from ..sim.experiments import excite

    robot = default()
    out = Path(args.out)
    r = excite(robot, args.mode, seconds=args.seconds, velocity_limit=args.velocity_limit, profile=args.profile,
               injection=args.injection, theta_hat=args.theta_hat, projection=args.projection)
    log, disp = r.pop("_log"), r.pop("_displacement")
    if r["projection_fallback"]:
        print(f"ebert-sim excite: --projection {args.projection}: {r['projection_fallback']}", file=sys.stderr)
    record_path = out / f"excite_mode{args.mode}.json"
    png = out / f"excite_mode{args.mode}.png"
    f_txt = "no frequency found" if r["frequency_hz"] is None else f"{r['frequency_hz']:.3f} Hz"
    title = (f"mode {args.mode}: {f_txt} (linear {r['predicted_frequency_hz']:.3f} Hz), eta "
             + ("n/a" if r["eta"] is None else f"{r['eta']:.3f}") + ("" if r["valid"] else " - NOT VALID"))
    j = 1                                                     # fr_hip
    plots.save(plots.excite(log["t"], disp, log["tau_z"], log["theta_z"], log["state"], log["theta"][:, j],
                            log["q"][:, j], robot.joint_names[j], title), png)
    r["plots"] = [str(png), str(_plane_plot(robot, r, log, out))]
    r["controller_config"] = controller_source()
    if args.animate:
        r["animation"] = str(animate.write_gif(out / f"excite_mode{args.mode}.gif", robot, animate.from_sim_log(log),
                                               args.slow, f"ebert-sim excite mode {args.mode}"))
    if _record(r, record_path, args.json):
        return 0 if r["valid"] else EXIT_INVALID
    if not r["valid"]:
        print(f"  wrote {record_path} and {png}", file=sys.stderr)
        return _invalid(f"excite mode {args.mode} ({args.seconds:g} s)", r)
    print(f"excite mode {args.mode} ({args.seconds:g} s, pinned feet, velocity limit {r['velocity_limit']:g} rad/s; "
          f"{r['controller_config']})")
    print(f"  frequency      {r['frequency_hz']:.3f} Hz   (linear prediction {r['predicted_frequency_hz']:.3f} Hz, "
          f"{100 * (r['frequency_hz'] / r['predicted_frequency_hz'] - 1):+.1f} %)")
    print(f"  amplitude      {r['amplitude'] * 1e3:.2f} mm along the mode (rotations scaled)")
    print("  eta            " + ("n/a (no whole cycle)" if r["eta"] is None else f"{r['eta']:.3f}"))
    print(f"  injection      {r['injection']}, projection {r['projection']}, theta_hat {r['theta_hat']:g} rad; "
          "hysteresis "
          + ("n/a" if r["hysteresis"] is None else f"{r['hysteresis']:.4f}"))
    med = r["xd_b_at_firing_over_amplitude_median"]
    print(f"  firings        {r['firings']}, |xd_b| at firing / amplitude: median "
          + ("n/a" if med is None else f"{med:.3f}"))
    amp = {k: v for k, v in r["amplification"].items() if v is not None}
    print("  amplification  " + ", ".join(f"{k} {v:.2f}" for k, v in amp.items()))
    print(f"  speed          {r['realtime_factor']:.1f}x real time")
    print(f"  wrote {record_path} and {png}" + (f" and {r['animation']}" if args.animate else ""))
    return 0


def cmd_step(args) -> int:
    from ..analysis import plots
    from ..robot import default
    from ..sim.experiments import step

    out = Path(args.out)
    r = step(default(), args.mode, excite_seconds=args.excite, step_seconds=args.seconds, profile=args.profile,
             keep_log=args.animate, gait=True)
    log = r.pop("_log")
    if args.animate:
        r["animation"] = str(animate.write_gif(out / f"step_mode{args.mode}.gif", default(), animate.from_sim_log(log),
                                               args.slow, f"ebert-sim step mode {args.mode}"))
    path = out / f"step_mode{args.mode}.json"
    png = out / f"step_mode{args.mode}.png"
    title = (f"mode {args.mode} stepping: {r['forward_velocity_mps']:+.4f} m/s forward"
             + ("" if r["upright"] else ", fell") + ("" if r["valid"] else " - NOT VALID"))
    plots.save(plots.step(log["t"], log["x"][:, 0], log["x"][:, 1], log["xd_b"], log["state"], title), png)
    r["plots"] = [str(png)]
    r["controller_config"] = controller_source()
    if _record(r, path, args.json):
        return 0 if r["valid"] else EXIT_INVALID
    if not r["valid"]:
        print(f"  wrote {path} and {png}", file=sys.stderr)
        return _invalid(f"step mode {args.mode} ({args.seconds:g} s stepping)", r)
    print(f"step mode {args.mode} (stepping posture, free feet; {args.excite:g} s excitation, then "
          f"{args.seconds:g} s stepping; {args.profile} row of {r['controller_config']})")
    print(f"  forward velocity   {r['forward_velocity_mps']:+.4f} m/s "
          f"(lateral drift {r['lateral_drift_mps']:+.4f} m/s)")
    print("  gait frequency     " + ", ".join(f"{f:.2f} Hz" for f in r["gait_frequency_peaks_hz"]))
    print(f"  upright            {r['upright']} (lowest trunk height {r['min_height_m']:.3f} m)")
    print(f"  firings            {r['firings']}")
    g = r["gait"]
    cot = "n/a (no forward motion)" if g["cost_of_transport"] is None else f"{g['cost_of_transport']:.2f}"
    print(f"  cost of transport  {cot} ({g['positive_motor_work_j']:.1f} J positive motor work, "
          f"{g['mass_kg']:.2f} kg)")
    print("  eta                " + ("n/a" if g["eta"] is None else f"{g['eta']:.3f}"))
    print("  duty factor        " + ", ".join(f"{k.upper()} {v:.2f}" for k, v in g["duty_factor"].items()))
    print("  stride             " + ("n/a (no foot stepped twice)" if g["stride_frequency_hz"] is None else
                                     f"{g['stride_frequency_hz']:.2f} Hz, {1e3 * g['stride_length_m']:+.1f} mm"))
    print(f"  speed              {r['realtime_factor']:.1f}x real time")
    print(f"  wrote {path} and {png}" + (f" and {r['animation']}" if args.animate else ""))
    return 0


def cmd_optimise(args) -> int:
    from ..sim import optimise as opt

    out = Path(args.out)
    storage = args.storage or opt.default_storage(out)
    profile_path = Path(args.profile_out) if args.profile_out else out / "controller_optimised.yaml"
    r = opt.optimise(args.mode, args.trials, storage, study_name=args.study, workers=args.workers, seed=args.seed,
                     excite_seconds=args.excite, step_seconds=args.seconds, progress=not args.json,
                     heartbeat=(args.heartbeat, args.grace))
    path = out / f"optimise_mode{args.mode}.json"
    resume = (f"ebert-sim optimise --mode {args.mode} --trials {max(args.trials - r['trials_done'], 1)} "
              f"--storage {storage} --study {r['study']} --out {args.out}")
    if r["best_params"] is None:                                 # interrupted before any trial finished
        r["profile_file"], r["written_row"], r["plots"] = None, None, []
        _record(r, path, args.json)
        return interrupted("ebert-sim", resume)
    if r["improved"]:
        r["profile_file"] = str(profile_path)
        r["written_row"] = opt.write_profile(profile_path, args.mode, r["best_params"])
    else:
        r["profile_file"], r["written_row"] = None, None
        r["profile_note"] = "the best trial is the published row: no profile written"
    r["plots"] = [str(_plot_study(storage, r["study"], out / f"optimise_mode{args.mode}.png"))]
    if not _record(r, path, args.json):
        print(f"optimise mode {args.mode}: CMA-ES, {r['trials_done']} of {args.trials} trials "
              f"({r['trials_in_study']} in study {r['study']}), {args.workers} worker(s), {r['wall_s']:.0f} s"
              + (", interrupted" if r["interrupted"] else ""))
        run = r["run"]
        print(f"  run        seed {run['seed']}, budget {run['trials']} trials x "
              f"({run['excite_seconds']:g} s excitation + "
              f"{run['step_seconds']:g} s stepping), model hash {run['model_hash']}, code {run['code_version']}")
        print(f"             storage {storage}; {r['trials_failed_in_study']} failed trial(s) in the study")
        print(f"  {'':10s} {'front hip':>9s} {'front knee':>10s} {'hind hip':>9s} {'hind knee':>9s} {'theta_hat':>9s} "
              f"{'velocity':>10s}")
        for label, p, v in (("published", r["start_params"], r["start_forward_velocity_mps"]),
                            ("best", r["best_params"], r["best_forward_velocity_mps"])):
            vtxt = f"{v:+.4f} m/s" if v is not None else "     n/a"
            print(f"  {label:10s} {p['front_hip']:+9.3f} {p['front_knee']:+10.3f} {p['hind_hip']:+9.3f} "
                  f"{p['hind_knee']:+9.3f} {p['theta_hat']:9.3f} {vtxt:>10s}")
        print(f"  best trial {r['best_trial']}, upright {r['best_upright']}, gait peaks "
              + ", ".join(f"{f:.2f} Hz" for f in r["best_gait_frequency_peaks_hz"] or []))
        if r["profile_file"]:
            print(f"  wrote {profile_path} (profile sim, locomotion mode {args.mode}), {path}, {r['plots'][0]}")
        else:
            print(f"  no profile written: no trial beat the published row; wrote {path}, {r['plots'][0]}")
    if r["interrupted"]:
        return interrupted("ebert-sim", resume)
    return 0


def cmd_robustness(args) -> int:
    from ..sim import robust

    params, source = robust.load_row(args.mode, args.controller_config)
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=args.models, desc=f"mode {args.mode} randomised models", unit="model")
    r = robust.robustness(args.mode, params, n=args.models, seed=args.seed, excite_seconds=args.excite,
                          step_seconds=args.seconds, progress=(lambda d, t: bar.update(1)) if bar else None)
    if bar is not None:
        bar.close()
    r["controller_file"] = source
    out = Path(args.out)
    path = out / f"robustness_mode{args.mode}.json"
    if not _record(r, path, args.json):
        print(f"robustness mode {args.mode}: the row of {source} over {args.models} randomised models (seed "
              f"{args.seed}): {100 * r['success_rate']:.0f} % upright and faster than {r['walk_min_speed_mps']:g} m/s")
        print(f"  velocity mean {r['velocity_mps']['mean']:+.4f} m/s, min {r['velocity_mps']['min']:+.4f} m/s")
        print("  trunk mass  stiffness  friction  delay   velocity  upright")
        for p in r["perturbations"]:
            print(f"  {p['trunk_mass']:9.3f}  {p['stiffness']:9.3f}  {p['friction']:8.3f}  {p['delay_ms']:3d} ms  "
                  f"{p['forward_velocity_mps']:+8.4f}  {p['upright']}")
        print(f"  wrote {path}")
    return 0


def _plot_study(storage: str, study_name: str, png: Path) -> Path:
    import optuna

    from ..analysis import plots

    study = optuna.load_study(study_name=study_name, storage=storage)
    done = [t for t in study.get_trials(deepcopy=False) if t.value is not None]
    n = [t.number for t in done]
    v = [t.user_attrs.get("forward_velocity_mps", t.value) for t in done]
    up = [t.user_attrs.get("upright", True) for t in done]
    start = next((t for t in done if t.number == 0), None)
    fig = plots.study(n, v, up, [t.value for t in done],
                      start.user_attrs.get("forward_velocity_mps") if start is not None else None, title=study_name)
    png.parent.mkdir(parents=True, exist_ok=True)
    return plots.save(fig, png)


def _grid_resume(path: str, args, modes) -> list:
    """The finished cells of an interrupted grid run with the same seconds and profile."""
    try:
        prev = json.loads(Path(path).read_text())
        cells, seconds = prev["cells"], float(prev["seconds"])
    except OSError as exc:
        raise UsageError(f"--resume {path}: {exc.strerror}") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"--resume {path}: not a grid record ({one_line(exc)})") from None
    if seconds != args.seconds or prev.get("profile", "sim") != "sim":
        raise UsageError(f"--resume {path}: that run had --seconds {seconds:g}, this one {args.seconds:g}")
    return [c for c in cells if c["mode"] in modes]


def cmd_grid(args) -> int:
    from ..analysis import plots
    from ..sim.experiments import GRID, grid

    out = Path(args.out)
    path = out / "grid.json"
    modes = tuple(int(m) for m in args.modes.split(","))
    done = _grid_resume(args.resume, args, modes) if args.resume else []
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=len(GRID) * len(modes), initial=len(done), desc="posture grid", unit="run")

    def save_partial(_cell):                       # every finished cell is on disk at once
        partial["cells"].append(_cell)
        path.write_text(json.dumps(partial, indent=2))

    partial = {"modes": list(modes), "seconds": args.seconds, "profile": "sim", "complete": False, "cells": list(done)}
    r = grid(modes, args.seconds, args.workers, progress=(lambda d, t: bar.update(1)) if bar else None,
             done_cells=done, on_cell=save_partial)
    if bar is not None:
        bar.close()
    names = [f"grid_{i}{j}{k}{m}" for i, j, k, m in GRID]
    by = {(c["posture"], c["mode"]): c for c in r["cells"]}
    dist = np.array([[by[(nm, m)]["dx_m"] if (nm, m) in by else np.nan for m in modes] for nm in names])
    fell = np.array([[(nm, m) in by and not by[(nm, m)]["upright"] for m in modes] for nm in names])
    png = out / "grid.png"
    plots.save(plots.grid(names, modes, dist * 1e3, fell, args.seconds, forward_min_mm=r["forward_min_dx_m"] * 1e3),
               png)
    r["plots"] = [str(png)]
    resume = (f"ebert-sim grid --seconds {args.seconds:g} --modes {args.modes} --workers {args.workers} "
              f"--out {args.out} --resume {path}")
    if not _record(r, path, args.json):
        print(f"posture grid: {len(names)} postures x {len(modes)} modes, {args.seconds:g} s each, bang-bang only, "
              f"free feet ({r['wall_s']:.0f} s on {args.workers} workers)"
              + ("" if r["complete"] else f"; interrupted: {len(r['cells'])} of {len(names) * len(modes)} cells"))
        print("  ijkl  hip_F  knee_F hip_H  knee_H  " + "  ".join(f"{'M' + str(m):>8s}" for m in modes)
              + "   (x displacement mm; * fell)")
        for nm, row in zip(names, dist, strict=True):
            i, j, k, n = (int(c) for c in nm[-4:])
            vals = "  ".join("     n/a " if not np.isfinite(v) else
                             f"{1e3 * v:+7.1f}{'*' if not by[(nm, m)]['upright'] else ' '}"
                             for v, m in zip(row, modes, strict=True))
            print(f"  {nm[-4:]}  {0.4 + 0.1 * i:5.2f} {-0.4 - 0.1 * j:6.2f} {0.4 - 0.1 * k:5.2f} "
                  f"{-0.4 + 0.1 * n:6.2f}  {vals}")
        scope = ("every mode" if r["all_modes"]
                 else "every mode run (" + ", ".join(f"M{m}" for m in modes) + "; not all six)")
        print(f"  forward (>= {r['forward_min_dx_m'] * 1e3:g} mm, upright) in {scope}: "
              + (", ".join(r["forward_in_all_modes"]) or "none") + ("" if r["complete"] else " (of the cells run)"))
        print(f"  wrote {path} and {png}")
    if not r["complete"]:
        return interrupted("ebert-sim", resume)
    return 0


def _floats(option: str, text: str, low: float, high: float) -> tuple:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise UsageError(f"{option} {text!r}: not a comma-separated list of numbers") from None
    if not values or len(set(values)) != len(values) or not all(low < v <= high for v in values):
        raise UsageError(f"{option} {text!r}: must list distinct numbers in ({low:g}, {high:g}]")
    return values


def cmd_gaitmap(args) -> int:
    from .. import config
    from ..analysis import gaitmap_plots, plots
    from ..sim import gaitmap as gm
    from ..sim import optimise as opt

    out = Path(args.out)
    storage = args.storage or opt.default_storage(out)
    ctl = config.load("controller")
    modes = (tuple(int(m) for m in args.modes.split(",")) if args.modes
             else tuple(sorted(ctl.profiles[args.profile].locomotion)))
    factors = _floats("--theta-hat-factors", args.theta_hat_factors, 0.0, 10.0)
    scales = _floats("--step-scales", args.step_scales, 0.0, 10.0)
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=len(modes) * len(factors) * len(scales), desc="gait map", unit="point")

    def progress(done, total):
        if done != bar.n:
            bar.n = done
            bar.refresh()

    r = gm.sweep(modes, storage, args.workers, factors, scales, args.excite, args.seconds, args.profile,
                 progress=progress if bar else None, heartbeat=(args.heartbeat, args.grace), window_seconds=args.window)
    if bar is not None:
        bar.close()
    data = gm.gaitmap_data(r, modes, factors, scales, args.excite, args.seconds, args.profile)
    map_path = Path(args.map_out) if args.map_out else config.config_dir() / "gaitmap.yaml"
    written = r["complete"]
    if written:
        gm.write(map_path, data)
    pts = {m: data["modes"][m]["points"] for m in modes if data["modes"][m]["points"]}
    pngs = [plots.save(gaitmap_plots.gaitmap_speed(pts, f"gait map: speed vs theta_hat ({args.seconds:g} s stepping)"),
                       out / "gaitmap_speed.png"),
            plots.save(gaitmap_plots.gaitmap_cost(pts, "gait map: speed across modes"), out / "gaitmap_cost.png")] \
        if pts else []
    rec = {k: v for k, v in r.items() if k != "points"}
    rec.update(map_file=str(map_path) if written else None, plots=[str(p) for p in pngs],
               cost_of_transport=data["source"]["cost_of_transport"], modes=data["modes"])
    path = out / "gaitmap.json"
    resume = (f"ebert-sim gaitmap --modes {','.join(map(str, modes))} --theta-hat-factors {args.theta_hat_factors} "
              f"--step-scales {args.step_scales} --excite {args.excite:g} --seconds {args.seconds:g} "
              f"--window {r['window_seconds']:g} "
              f"--storage {storage} --out {args.out} --map-out {map_path} --controller-config {controller_source()}")
    if not _record(rec, path, args.json):
        print(f"gait map: {r['points_done']} of {r['grid_points']} points ({len(modes)} modes x "
              f"{len(factors)} theta_hat "
              f"x {len(scales)} step scales), {args.workers} worker(s), {r['wall_s']:.0f} s; study {r['study']}")
        print(f"  model hash {r['model_hash']}, code {r['run']['code_version']}, rows of {controller_source()}; "
              f"speeds over the last {r['window_seconds']:g} s of stepping")
        print(f"  {'mode':>4s} {'th_hat':>7s} {'scale':>5s} {'speed':>9s} {'lateral':>9s} {'yaw':>8s} {'stride':>7s} "
              f"{'length':>7s} {'CoT':>6s} upright")
        for m in modes:
            for q in data["modes"][m]["points"]:
                f = q.get("stride_hz")
                print(f"  {m:4d} {q['theta_hat']:7.3f} {q['step_scale']:5.2f} {q['velocity_mps']:+9.4f} "
                      f"{q['lateral_mps']:+9.4f} {q['yaw_rate_rps']:+8.3f} "
                      + (f"{f:7.2f} {q['stride_m']:+7.4f}" if f else f"{'-':>7s} {'-':>7s}")
                      + (f" {q['cost_of_transport']:6.2f}" if "cost_of_transport" in q else f" {'-':>6s}")
                      + f" {q['upright']}")
        if data["source"]["cost_of_transport"] == "not measured":
            print("  cost of transport: not measured (no point moved forward): the selector prefers the lower "
                  "mode number where costs are missing")
        print(f"  wrote {map_path if written else '(no map: sweep incomplete)'}, {path}"
              + "".join(f", {p}" for p in pngs))
    if r["interrupted"]:
        return interrupted("ebert-sim", resume)
    return 0


def cmd_drive(args) -> int:
    from ..analysis import gaitmap_plots, plots
    from ..robot import default
    from ..sim import drive as dr
    from ..sim import gaitmap as gm

    out = Path(args.out)
    data = gm.load(args.map)
    speeds = _floats("--speeds", args.speeds, -10.0, 10.0)
    r = dr.drive(default(), data, speeds, seconds=args.seconds, continuous=args.continuous)
    traces = r.pop("_traces")
    r["map"] = str(args.map or "config/gaitmap.yaml")
    r["map_source"] = data["source"]
    png = out / "drive.png"
    how = "continuous" if args.continuous else "each from rest"
    plots.save(gaitmap_plots.drive(traces, r["runs"], title=f"ebert-sim drive ({how}, {args.seconds:g} s per speed)"),
               png)
    r["plots"] = [str(png)]
    path = out / "drive.json"
    if not _record(r, path, args.json):
        print(f"drive: {len(speeds)} commanded speeds, {args.seconds:g} s each "
              f"({'one continuous run' if args.continuous else 'each from rest'}), free feet, gait map "
              f"{r['map']} ({data['source']['controller_config']}); {r['wall_s']:.0f} s")
        print(f"  {'commanded':>10s} {'achieved':>10s} {'error':>7s} {'mode':>4s} {'changes':>7s} {'upright':>7s}")
        for x in r["runs"]:
            err = "-" if x["error"] is None else f"{100 * x['error']:+.0f} %"
            print(f"  {x['commanded_mps']:+10.4f} {x['achieved_mps']:+10.4f} {err:>7s} {'M' + str(x['mode']):>4s} "
                  f"{x['mode_changes']:7d} {str(x['upright']):>7s}" + ("  (saturated)" if x["saturated"] else ""))
        print(f"  fastest point of the map: {r['fastest_map_mps']:.4f} m/s (M{r['fastest_map_mode']})")
        print(f"  wrote {path} and {png}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ebert-sim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    e = sub.add_parser("excite", help="bang-bang excitation of one mode, pinned feet")
    e.add_argument("--mode", type=int, required=True, choices=choices("controller", "mode"))
    e.add_argument("--seconds", type=float, default=12.0)
    e.add_argument("--velocity-limit", type=float, default=None,
                   help="rad/s (default: published; 5 for the fast modes M5, M6)")
    e.add_argument("--profile", default="sim", choices=choices("controller", "profile"))
    e.add_argument("--injection", default="linear", choices=choices("controller", "injection"),
                   help="push along w (linear) or along the mode's direction at its energy (nnm: the modes "
                        "file's nnm table, ebert-modes nnm)")
    e.add_argument("--projection", default="linear", choices=choices("tau_z", "projection"),
                   help="tau_z along w (linear) or along the mode's direction at its energy (nnm: the same table; "
                        "without one for the mode, along w, saying so)")
    e.add_argument("--theta-hat", type=float, default=None, help="rad (default: the profile's excitation row)")
    e.add_argument("--out", default="out/sim")
    e.add_argument("--json", action="store_true")
    add_controller_config(e)
    animate.add_arguments(e)
    e.set_defaults(func=cmd_excite)
    st = sub.add_parser("step", help="excitation then stepping, free feet, stepping posture")
    st.add_argument("--mode", type=int, required=True, choices=choices("controller", "mode"))
    st.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    st.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping")
    st.add_argument("--profile", default="sim", choices=choices("controller", "profile"))
    st.add_argument("--out", default="out/sim")
    st.add_argument("--json", action="store_true")
    add_controller_config(st)
    animate.add_arguments(st)
    st.set_defaults(func=cmd_step)
    o = sub.add_parser("optimise", help="CMA-ES over the step lengths and theta_hat (Optuna)")
    o.add_argument("--mode", type=int, required=True, choices=choices("controller", "mode"))
    o.add_argument("--trials", type=int, required=True, help="trials to run now (a study continues)")
    o.add_argument("--workers", type=int, default=1, help="worker processes sharing the study")
    o.add_argument("--storage", default=None,
                   help="Optuna RDB URL (default sqlite:///OUT/optuna.db; e.g. postgresql://user@host/db)")
    o.add_argument("--study", default=None, help="study name (default ebert_step_mode<M>_sim)")
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--heartbeat", type=int, default=10,
                   help="s between a running trial's heartbeats in the storage (default 10)")
    o.add_argument("--grace", type=int, default=60,
                   help="s without a heartbeat after which a trial's worker counts as dead: the trial is "
                        "marked failed and its parameters run again (default 60)")
    o.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    o.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping per trial")
    o.add_argument("--profile-out", default=None,
                   help="controller YAML to write the best row into (default OUT/controller_optimised.yaml)")
    o.add_argument("--out", default="out/sim")
    o.add_argument("--json", action="store_true")
    add_controller_config(o)
    o.set_defaults(func=cmd_optimise)
    gm = sub.add_parser("gaitmap", help="speed, drift, stride and cost per mode over theta_hat x step scale "
                                        "(Optuna grid study), free feet")
    gm.add_argument("--modes", default=None, help="modes to map (default: every locomotion row of the controller file)")
    gm.add_argument("--theta-hat-factors", default="0.5,0.75,1,1.25", help="x the row's theta_hat")
    gm.add_argument("--step-scales", default="0.5,0.75,1,1.25", help="x the row's steps")
    gm.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    gm.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping per point")
    gm.add_argument("--window", type=float, default=None,
                    help="seconds at the end of the stepping over which the speeds are measured (default 10, "
                         "at most --seconds)")
    gm.add_argument("--profile", default="sim", choices=choices("controller", "profile"))
    gm.add_argument("--workers", type=int, default=1)
    gm.add_argument("--storage", default=None, help="Optuna RDB URL (default sqlite:///OUT/optuna.db)")
    gm.add_argument("--heartbeat", type=int, default=10, help="s between a running point's heartbeats")
    gm.add_argument("--grace", type=int, default=60, help="s without a heartbeat before a point is run again")
    gm.add_argument("--map-out", default=None, help="the map file (default config/gaitmap.yaml)")
    gm.add_argument("--out", default="out/sim")
    gm.add_argument("--json", action="store_true")
    gm.add_argument("--controller-config", default=None, metavar="FILE",
                    help="controller YAML whose locomotion rows are mapped (default config/controller_robust.yaml)")
    gm.set_defaults(func=cmd_gaitmap)
    d = sub.add_parser("drive", help="commanded speeds through gait selector, controller and plant, free feet")
    d.add_argument("--speeds", required=True, help="commanded forward speeds, m/s, comma-separated")
    d.add_argument("--seconds", type=float, default=20.0, help="seconds per commanded speed")
    d.add_argument("--continuous", action="store_true",
                   help="one run, the speeds one after another (mode changes on the way); default: each from rest")
    d.add_argument("--map", default=None, help="gait map (default config/gaitmap.yaml)")
    d.add_argument("--out", default="out/sim")
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=cmd_drive)
    rb = sub.add_parser("robustness", help="a locomotion row over randomised models (mass, springs, friction, delay)")
    rb.add_argument("--mode", type=int, required=True, choices=choices("controller", "mode"))
    rb.add_argument("--models", type=int, default=20, help="randomised models to run")
    rb.add_argument("--seed", type=int, default=0, help="seed of the models' sampler")
    rb.add_argument("--excite", type=float, default=3.0, help="seconds of excitation before stepping")
    rb.add_argument("--seconds", type=float, default=8.0, help="seconds of stepping")
    rb.add_argument("--out", default="out/sim")
    rb.add_argument("--json", action="store_true")
    rb.add_argument("--controller-config", default=None, metavar="FILE",
                    help="controller YAML whose row to run (default config/controller_robust.yaml if it has the "
                         "mode, else config/controller_optimised.yaml, else config/controller.yaml)")
    rb.set_defaults(func=cmd_robustness)
    g = sub.add_parser("grid", help="16-posture x 6-mode search, bang-bang only, free feet")
    g.add_argument("--seconds", type=float, default=40.0)
    g.add_argument("--modes", default="1,2,3,4,5,6")
    g.add_argument("--workers", type=int, default=2)
    g.add_argument("--out", default="out/sim")
    g.add_argument("--resume", default=None, help="grid.json of an interrupted run: keep its cells, run the rest")
    g.add_argument("--json", action="store_true")
    g.set_defaults(func=cmd_grid)
    args = ap.parse_args(argv)
    return main_guard("ebert-sim", _run, args)


def _check(args) -> None:
    """Every argument, output path and configuration file, before any work."""
    from ..params import bounds

    for option in ("seconds", "excite", "window"):
        if getattr(args, option, None) is not None:
            check_positive(f"--{option}", getattr(args, option), "s")
    if getattr(args, "grace", None) is not None and not args.grace > getattr(args, "heartbeat", 0):
        raise UsageError(f"--grace {args.grace}: must be longer than --heartbeat {args.heartbeat} (s)")
    for option in ("trials", "workers", "heartbeat", "models"):
        if getattr(args, option, None) is not None:
            check_at_least(f"--{option}", getattr(args, option), 1)
    if getattr(args, "modes", None) is not None:
        parts = args.modes.split(",")
        if args.command == "gaitmap":
            from .. import config

            missing = [m for m in parts if m in "123456" and int(m) not in
                       config.load("controller").profiles[args.profile].locomotion]
            if missing:
                raise UsageError(f"--modes {args.modes}: {config.file_of('controller')} has no {args.profile} "
                                 f"locomotion row for mode {missing[0]}")
        if not parts or not set(parts) <= set("123456") or len(set(parts)) != len(parts):
            raise UsageError(f"--modes {args.modes!r}: must list distinct modes 1..6, e.g. 1,3,6")
    if getattr(args, "theta_hat", None) is not None:
        check_range("--theta-hat", args.theta_hat, 0.0, 1.0, "rad")
    if getattr(args, "velocity_limit", None) is not None:
        lo, hi, unit, lo_open = bounds("controller", "velocity_limit")
        check_range("--velocity-limit", args.velocity_limit, lo, hi, unit, low_open=lo_open)
    if getattr(args, "storage", None):
        check_storage(args.storage)
    if getattr(args, "resume", None) and not Path(args.resume).is_file():
        raise UsageError(f"--resume {args.resume}: no such grid record")
    check_output_dir("--out", args.out)
    if getattr(args, "profile_out", None):
        check_output_file("--profile-out", args.profile_out)
    if getattr(args, "speeds", None) is not None:
        _floats("--speeds", args.speeds, -10.0, 10.0)
    if getattr(args, "map", None) is not None and not Path(args.map).is_file():
        raise UsageError(f"--map {args.map}: no such gait map (ebert-sim gaitmap writes one)")
    if getattr(args, "map_out", None):
        check_output_file("--map-out", args.map_out)
    for option in ("theta_hat_factors", "step_scales"):
        if getattr(args, option, None) is not None:
            _floats("--" + option.replace("_", "-"), getattr(args, option), 0.0, 10.0)
    _configs(args)


def _run(args) -> int:
    from .. import config

    ctl = getattr(args, "controller_config", None)
    if ctl is None and args.command == "gaitmap":        # the map is of the robust gaits
        ctl = config.config_dir() / "controller_robust.yaml"
    with config.use_file("controller", ctl):
        _check(args)
        return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
