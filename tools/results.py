#!/usr/bin/env python3
"""Regenerate the figures in docs/results/: `make results`, `make experiments`, `make bench`.

Each generator runs one or more commands of the stack and writes docs/results/<name>.md:
the figures, the commands that produced them, the date, the commit, the machine and its load
before and after. The documentation links to these files instead of quoting their numbers,
so a figure is always one command away from being measured again.

    python tools/results.py [--group results|experiments|bench|all] [--only NAME,...] [--list] [--out DIR]

To add a generator, append a Generator to GENERATORS: a name (the file's), a title, a group,
the commands (argument lists; "{tmp}" is replaced by a scratch directory) and, optionally, a
`format` function from the commands' outputs to Markdown (default: each output verbatim).

Exit status: 0 when every command succeeded, 1 when one failed (its file says so, with its
stderr), 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PY = sys.executable


def _cli(module: str, *args: str) -> list[str]:
    return [PY, "-m", f"ebert_control.cli.{module}", *args]


def _bench(*args: str) -> list[str]:
    return [PY, "-m", "ebert_emulation.bench.cli", *args]


@dataclass
class Generator:
    name: str
    title: str
    group: str                      # "results" (quick), "experiments" (minutes), "bench": the make target
    commands: list[list[str]]
    format: Callable[[list[str]], str] | None = None
    note: str = ""                  # what the figures are, in a sentence or two


def _verbatim(outputs: list[str]) -> str:
    return "\n".join(f"```\n{out.rstrip()}\n```\n" for out in outputs)


def _excite_table(outputs: list[str]) -> str:
    rows = ["| mode | f [Hz] | linear [Hz] | amplitude [mm] | eta | firings | xd_b at firing / amplitude "
            "(median) | valid |",
            "|---|---|---|---|---|---|---|---|"]
    for out in outputs:
        r = json.loads(out)
        eta = "n/a" if r.get("eta") is None else f"{r['eta']:.2f}"
        rows.append(f"| M{r['mode']} | {r['frequency_hz']:.3f} | {r['predicted_frequency_hz']:.3f} | "
                    f"{r['amplitude'] * 1e3:.2f} | {eta} | {r['firings']} | "
                    f"{r['xd_b_at_firing_over_amplitude_median']:.3f} | {r.get('valid', '')} |")
    return "\n".join(rows) + "\n"


def _nnm_edge_table(outputs: list[str]) -> str:
    r = json.loads(outputs[0])
    rows = ["| mode | dominant | orbits | E_max [J] | amplitude at E_max [mm] | T(E_max)/T0 | lift-off E [J] | "
            "significant sv | sv (rotations in rad) | stop reason |", "|---|---|---|---|---|---|---|---|---|---|"]
    for m in r["modes"]:
        lift = "-" if m["lift_off_energy_j"] is None else f"{m['lift_off_energy_j']:.4g}"
        rows.append(f"| M{m['mode']} | {m['dominant']} | {len(m['energies_j'])} | {m['e_max_j']:.4g} | "
                    f"{m['amplitude_at_e_max_m'] * 1e3:.1f} | {m['period_ratio_at_e_max']:.4f} | {lift} | "
                    f"{m['significant_singular_values']} | {m['significant_singular_values_rotations_in_rad']} | "
                    f"{m['stop_reason']} |")
    out = "\n".join(rows) + "\n\nPCA scaling: " + r["pca_scaling"] + ".\n\nT(E)/T0 along each family:\n\n"
    for m in r["modes"]:
        out += (f"- M{m['mode']}: " + ", ".join(f"{a * 1e3:.1f} mm {q:.4f}" for a, q in
                                                zip(m["amplitudes_m"], m["period_ratio"], strict=True)) + "\n")
    sv = "\n".join(f"- M{m['mode']}: " + " ".join(f"{v:.4f}" for v in m["singular_values"][:6]) for m in r["modes"])
    return out + "\nNormalised singular values (first six):\n\n" + sv + "\n"


INJECTION_FACTORS = (1.0, 2.0)            # theta_hat x the profile's excitation row


def _theta_hat(mode_index: int) -> float:
    import yaml

    return float(yaml.safe_load((REPO / "config" / "controller.yaml").read_text())["profiles"]["sim"]["excitation"]
                 [mode_index]["theta_hat"])


def _edge_amplitudes() -> dict:
    """mode -> the amplitude (m) at the end of its nnm family in config/modes.yaml (standing)."""
    import yaml

    modes = yaml.safe_load((REPO / "config" / "modes.yaml").read_text())["postures"]["standing"]["modes"]
    return {int(m): e["nnm"]["amplitude"][-1] for m, e in modes.items() if "nnm" in e}


def _injection_commands() -> list[list[str]]:
    """Every mode with an nnm table in config/modes.yaml."""
    return [_cli("sim", "excite", "--mode", str(m), "--seconds", "8", "--injection", inj,
                 "--theta-hat", f"{f * _theta_hat(m):g}", "--json", "--out", "{tmp}")
            for m in sorted(_edge_amplitudes()) for f in INJECTION_FACTORS for inj in ("linear", "nnm")]


def _injection_table(outputs: list[str]) -> str:
    runs = [json.loads(o) for o in outputs]
    edge = _edge_amplitudes()
    rows = ["| mode | theta_hat [rad] | injection | amplitude [mm] | A / A_edge | f [Hz] | eta | motor power [W] | "
            "amplitude per sqrt(W) [mm] | hysteresis | valid | nnm vs linear |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    helps, hurts = [], []
    for lin, nnm in zip(runs[0::2], runs[1::2], strict=True):
        for r in (lin, nnm):
            w = r.get("motor_work_per_second_j")
            per = (f"{r['amplitude'] * 1e3 / w ** 0.5:.2f}" if w and w > 0 else "n/a")
            h = "n/a" if r["hysteresis"] is None else f"{r['hysteresis']:.4f}"
            eta = "n/a" if r["eta"] is None else f"{r['eta']:.2f}"
            f_hz = "n/a" if r["frequency_hz"] is None else f"{r['frequency_hz']:.3f}"
            verdict = ""
            if r is nnm and lin["hysteresis"] is not None and nnm["hysteresis"] is not None:
                dh = nnm["hysteresis"] - lin["hysteresis"]
                da = nnm["amplitude"] / lin["amplitude"] - 1 if lin["amplitude"] else 0.0
                verdict = f"hysteresis {dh:+.4f}, amplitude {100 * da:+.1f} %"
                (helps if dh < 0 else hurts).append(f"M{r['mode']} at {r['theta_hat']:g} rad")
            rel = f"{r['amplitude'] / edge[r['mode']]:.2f}" if edge.get(r["mode"]) else "n/a"
            rows.append(f"| M{r['mode']} | {r['theta_hat']:g} | {r['injection']} | {r['amplitude'] * 1e3:.2f} | "
                        f"{rel} | {f_hz} | {eta} | {w if w is None else round(w, 4)} | {per} | {h} | {r['valid']} "
                        f"| {verdict} |")
    summary = (f"\nnnm injection lowered the hysteresis in {len(helps)} of {len(helps) + len(hurts)} cases"
               + (f" ({', '.join(helps)})" if helps else "")
               + "; it raised it in " + (", ".join(hurts) or "none") + ".\n")
    return "\n".join(rows) + "\n" + summary


# (mode, theta_hat x its sim excitation row): the strongest-bending families (M3 turns 59 degrees
# off w at its edge, M1 36), each at the larger amplitude that stays inside its family
PROJECTION_RUNS = ((1, 1.0), (3, 2.0))
PROJECTION_SECONDS = "6"                  # the second half holds 3 periods of M1


def _projection_commands() -> list[list[str]]:
    return [[PY, "tools/projection_cost.py"]] + [
        _cli("sim", "excite", "--mode", str(m), "--seconds", PROJECTION_SECONDS, "--injection", "nnm",
             "--projection", proj, "--theta-hat", f"{f * _theta_hat(m):g}", "--json", "--out", "{tmp}")
        for m, f in PROJECTION_RUNS for proj in ("linear", "nnm")]


def _projection_table(outputs: list[str]) -> str:
    cost = json.loads(outputs[0])
    runs = [json.loads(o) for o in outputs[1:]]
    edge = _edge_amplitudes()
    rows = ["| mode | theta_hat [rad] | projection | amplitude [mm] | A / A_edge | f [Hz] | eta | motor power [W] | "
            "hysteresis | firings | valid | nnm vs linear |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for lin, nnm in zip(runs[0::2], runs[1::2], strict=True):
        for r in (lin, nnm):
            w = r.get("motor_work_per_second_j")
            eta = "n/a" if r["eta"] is None else f"{r['eta']:.3f}"
            h = "n/a" if r["hysteresis"] is None else f"{r['hysteresis']:.4f}"
            f_hz = "n/a" if r["frequency_hz"] is None else f"{r['frequency_hz']:.3f}"
            verdict = ""
            if r is nnm:
                da = nnm["amplitude"] / lin["amplitude"] - 1 if lin["amplitude"] else None
                parts = ["" if da is None else f"amplitude {100 * da:+.1f} %"]
                if lin["eta"] is not None and nnm["eta"] is not None:
                    parts.append(f"eta {nnm['eta'] - lin['eta']:+.3f}")
                if lin["hysteresis"] is not None and nnm["hysteresis"] is not None:
                    parts.append(f"hysteresis {nnm['hysteresis'] - lin['hysteresis']:+.4f}")
                verdict = ", ".join(p for p in parts if p)
            rel = f"{r['amplitude'] / edge[r['mode']]:.2f}" if edge.get(r["mode"]) else "n/a"
            rows.append(f"| M{r['mode']} | {r['theta_hat']:g} | {r['projection']} | {r['amplitude'] * 1e3:.2f} | "
                        f"{rel} | {f_hz} | {eta} | {w if w is None else round(w, 4)} | {h} | {r['firings']} | "
                        f"{r['valid']} | {verdict} |")
    return ("\n".join(rows) + "\n\nPer-call cost of the projection (tools/projection_cost.py, M"
            f"{cost['mode']} at |tau_z| {cost['amplitude_nm']:g} N m, {cost['samples']} samples, fastest of "
            f"{cost['repeats']} alternating repeats, load average {cost['load_average'][0]:.1f}): linear "
            f"{cost['linear_us']:.2f} us, nnm {cost['nnm_us']:.2f} us, ratio {cost['ratio']:.2f}.\n")


CODESIGN_SCALES = "0.5:1.5:3"           # springs.hip_knee_scale grid of the gait sweep (0.5, 1, 1.5)


def _codesign_gaits_table(outputs: list[str]) -> str:
    runs = [json.loads(o) for o in outputs]
    scales = [p["params"]["springs.hip_knee_scale"] for p in runs[0]["points"]]
    head = "| gait | " + " | ".join(f"x{s:g}: speed [mm/s], CoT" for s in scales) + " |"
    rows = [head, "|---|" + "---|" * len(scales)]
    for r in runs:
        cells = []
        for p in r["points"]:
            sim = p.get("sim") or {}
            if "forward_velocity_mps" not in sim:
                cells.append(sim.get("error", p.get("error", "n/a"))[:40])
                continue
            cot = "n/a" if sim["cost_of_transport"] is None else f"{sim['cost_of_transport']:.1f}"
            cells.append(f"{sim['forward_velocity_mps'] * 1e3:+.1f}, {cot}" + ("" if sim["upright"] else " (fell)"))
        rows.append(f"| M{r['sim']['mode']} | " + " | ".join(cells) + " |")
    freq = ["", "Linear frequency of the gait's mode at the stepping posture [Hz]:", "",
            "| gait | " + " | ".join(f"x{s:g}" for s in scales) + " |", "|---|" + "---|" * len(scales)]
    for r in runs:
        freq.append(f"| M{r['sim']['mode']} | " + " | ".join(
            "n/a" if not (p.get("sim") or {}).get("linear_hz") else f"{p['sim']['linear_hz']:.3f}"
            for p in r["points"]) + " |")
    return "\n".join(rows + freq) + "\n"


def _sweep_summary(outputs: list[str]) -> str:
    r = json.loads(outputs[0])
    pts = [p for p in r["points"] if p["frequencies_hz"]]
    lines = [f"{len(pts)} of {r['points_total']} design points with a stable equilibrium; plot: "
             f"[sweep.png](../img/codesign_sweep.png).", "",
             "| mode (unchanged robot) | lowest [Hz] | at | highest [Hz] | at | dominant motions met |",
             "|---|---|---|---|---|---|"]

    def fmt(p):
        return ", ".join(f"{n.split('.')[-1]} {v:.3g}" for n, v in p["params"].items())

    for k in range(6):
        lo = min(pts, key=lambda p: p["frequencies_hz"][k])
        hi = max(pts, key=lambda p: p["frequencies_hz"][k])
        doms = sorted({p["dominant"][k] for p in pts})
        lines.append(f"| M{k + 1} | {lo['frequencies_hz'][k]:.3f} | {fmt(lo)} | {hi['frequencies_hz'][k]:.3f} "
                     f"| {fmt(hi)} | {', '.join(doms)} |")
    return "\n".join(lines) + "\n"


def _drive_table(outputs: list[str]) -> str:
    rows = ["| run | commanded [m/s] | achieved [m/s] | error | mode | mode changes | upright | lateral [m/s] |",
            "|---|---|---|---|---|---|---|---|"]
    for out in outputs:
        r = json.loads(out)
        kind = "continuous" if r["continuous"] else "from rest"
        for x in r["runs"]:
            err = "-" if x["error"] is None else f"{100 * x['error']:+.0f} %"
            rows.append(f"| {kind} | {x['commanded_mps']:.3f} | {x['achieved_mps']:+.4f} | {err} | M{x['mode']} | "
                        f"{x['mode_changes']} | {x['upright']} | {x['lateral_mps']:+.4f} |")
    src = json.loads(outputs[0])["map_source"]
    return ("\n".join(rows) + f"\n\nGait map: generated {src['generated_utc']} at {src['code_version']} from "
            f"{src['controller_config']} (model hash {src['model_hash']}); fastest point "
            f"{json.loads(outputs[0])['fastest_map_mps']:.4f} m/s.\n")


GENERATORS: list[Generator] = [
    Generator("modes_linear", "Linear modes at the standing and stepping postures", "results",
              [_cli("modes", "linear", "--posture", "standing", "--no-write"),
               _cli("modes", "linear", "--posture", "stepping", "--no-write")],
              note="v: task-space unit vector with rotations multiplied by the trunk's radius of gyration; "
                   "w = J_ik v, the joint-space vector in rad."),
    Generator("modes_nnm", "Nonlinear normal modes at the standing posture (20 energies per mode)", "results",
              [_cli("modes", "nnm", "--posture", "standing", "--amplitude", "0.02", "--energies", "20",
                    "--workers", "1", "--no-write", "--out", "{tmp}")],
              note="Brake-orbit families up to a 2 cm linear amplitude (rotations scaled); T(E_max)/T0 is the "
                   "period at the highest energy over the linear period; the singular values are the "
                   "nonlinearity measure (docs/method.md)."),
    Generator("sim_excite", "Bang-bang excitation of each mode from rest (MuJoCo, pinned feet, 8 s)", "results",
              [_cli("sim", "excite", "--mode", str(m), "--seconds", "8", "--json", "--out", "{tmp}")
               for m in range(1, 7)],
              format=_excite_table,
              note="Published sim parameters (standing posture; velocity limit 5 rad/s for M5 and M6); "
                   "frequency, amplitudes and eta over the second half of the run (eta over its whole cycles)."),
    Generator("modes_nnm_edge", "Nonlinear normal modes to the edge of the pinned-feet model (standing)", "experiments",
              [_cli("modes", "nnm", "--posture", "standing", "--max-steps", "30", "--rtol", "1e-8", "--samples", "60",
                    "--workers", "1", "--no-write", "--out", "{tmp}", "--json"),
               _cli("modes", "plot", "--input", "{tmp}", "--out", "docs/img", "--json")],
              format=lambda outputs: _nnm_edge_table(outputs),
              note="Pseudo-arclength continuation of each brake-orbit family from 2 mm until the model stops "
                   "being valid over an orbit (a foot's normal force at zero, a spring torque at 5 N m, a leg "
                   "out of its workspace) or 30 steps; amplitude along the linear mode, rotations scaled. The "
                   "plots in docs/img are redrawn from this run (docs/nnm.md)."),
    Generator("injection", "Linear against nnm injection (MuJoCo, pinned feet, 8 s per run)", "experiments",
              _injection_commands()
              + [["sh", "-c", "mkdir -p docs/img/injection && cp {tmp}/*_plane.png docs/img/injection/"]],
              format=lambda outputs: _injection_table(outputs[:-1]),
              note="Each mode with an nnm table in config/modes.yaml at theta_hat 1 and 2 x its sim excitation row, "
                   "pushed along w (linear) or along the table's direction at the half-cycle's tau_z (nnm); "
                   "amplitude along the linear mode over the second half of the run, A_edge the amplitude at "
                   "the end of the mode's family (the pinned-feet model's edge, or its step budget), motor "
                   "power = mean net motor power there, hysteresis as docs/modes.md defines it (0: the path "
                   "retraces itself). Mode-plane paths and phase portraits over the NNM orbit nearest each "
                   "run's amplitude: docs/img/injection/excite_mode<M>_<injection>_<theta_hat>_plane.png."),
    Generator("projection", "Linear against nnm tau_z projection, injection nnm (MuJoCo, pinned feet, 6 s per run)",
              "experiments", _projection_commands(), format=_projection_table,
              note="ebert-sim excite --injection nnm with --projection linear (tau_z along w) and nnm (along "
                   "the table's direction at the mode's energy, docs/modes.md), M1 at its sim excitation row's "
                   "theta_hat and M3 at twice it; amplitude along the linear mode over the second half of the "
                   "run, A_edge the amplitude at the end of the mode's nnm family, motor power the mean net "
                   "motor power there, hysteresis as docs/modes.md defines it."),
    Generator("codesign_sweep", "Linear frequencies over spring scale and trunk mass (standing)", "experiments",
              [_cli("modes", "sweep", "--param", "springs.hip_knee_scale", "0.5:2:16", "--param", "trunk.mass", "4:7:7",
                    "--workers", "1", "--out", "{tmp}", "--json"),
               ["cp", "{tmp}/sweep.png", "docs/img/codesign_sweep.png"]],
              format=lambda outputs: _sweep_summary(outputs[:1]),
              note="ebert-modes sweep, 16 x 7 grid, mode identity tracked by MAC from the unchanged robot "
                   "(docs/codesign.md)."),
    Generator("codesign_gaits", "Gait speed and cost of transport against the hip-knee spring scale", "experiments",
              [_cli("modes", "sweep", "--param", "springs.hip_knee_scale", CODESIGN_SCALES, "--sim", "step",
                    "--sim-mode", str(m), "--sim-seconds", "8", "--workers", "1", "--out", "{tmp}/m" + str(m), "--json")
               for m in range(1, 7)],
              format=_codesign_gaits_table,
              note="Each gait with its published sim locomotion row (3 s excitation, then 8 s stepping, free "
                   "feet, stepping posture) on a robot whose hip-knee springs are scaled; speed = trunk x "
                   "displacement over the stepping time; cost of transport = the motors' positive work "
                   "(no regeneration) / (total mass x g x distance). One run per point: no seeds to "
                   "average, so a difference of a few mm/s is within what a changed start does."),
    Generator("sim_optimise", "CMA-ES step optimisation, 150 trials per mode from the published row", "experiments",
              [_cli("sim", "optimise", "--mode", str(m), "--trials", "150", "--workers", "2", "--out", "{tmp}")
               for m in range(1, 7)]),
    Generator("sim_grid", "Posture grid: bang-bang excitation only, free feet, 40 s per cell", "experiments",
              [_cli("sim", "grid", "--seconds", "40", "--workers", "2", "--out", "{tmp}")]),
    Generator("drive", "Driving at commanded speeds: gait selector, controller and plant (config/gaitmap.yaml)",
              "experiments",
              [_cli("sim", "drive", "--speeds", "0.03,0.06,0.1,0.15", "--seconds", "20", "--json",
                    "--out", "{tmp}/rest"),
               _cli("sim", "drive", "--speeds", "0.03,0.12", "--seconds", "20", "--continuous", "--json",
                    "--out", "{tmp}/step"),
               ["cp", "{tmp}/rest/drive.png", "docs/img/drive_from_rest.png"],
               ["cp", "{tmp}/step/drive.png", "docs/img/drive_speed_step.png"]],
              format=lambda outputs: _drive_table(outputs[:2]),
              note="ebert-sim drive: each speed from rest for 20 s, and one continuous run stepping from 0.03 to "
                   "0.12 m/s; achieved = trunk x displacement over the last 10 s of each speed (docs/gaitmap.md)."),
    Generator("bench_modes", "ebert-bench modes", "bench", [_bench("modes")]),
    Generator("bench_bridge", "ebert-bench bridge", "bench", [_bench("bridge", "--duration", "60")]),
    Generator("bench_estimation", "ebert-bench estimation", "bench",
              [_bench("estimation", "--duration", "30")]),
    Generator("bench_recorder", "ebert-bench recorder", "bench", [_bench("recorder", "--duration", "20")]),
    Generator("bench_loop", "ebert-bench loop", "bench", [_bench("loop", "--duration", "60")]),
    Generator("bench_sim", "ebert-bench sim", "bench", [_bench("sim")]),
    Generator("bench_faults", "ebert-bench faults", "bench", [_bench("faults")]),
    Generator("bench_can_wire", "ebert-bench can-wire", "bench", [_bench("can-wire")]),
    Generator("bench_soak", "ebert-bench soak", "bench", [_bench("soak", "--minutes", "5")]),
    Generator("bench_cycle_cost", "ebert-bench cycle-cost: the composed chain's work per cycle", "bench",
              [_bench("cycle-cost", "--transport", t) for t in ("ethercat", "can", "loopback")],
              note="Instructions per cycle (callgrind, load-independent) split by part, and thread CPU per cycle, "
                   "each against a fixed reference workload in the same run, for each transport (ethercat needs "
                   "root for its network namespace); the robot side against its budget."),
    Generator("bench_loop_foxglove", "ebert-bench loop: the composed loop with and without the live view", "bench",
              [_bench("loop", "--setups", "composed,composed_foxglove", "--duration", "20")],
              note="composed_foxglove: the foxglove node composed beside the chain and a viewer in its own process "
                   "subscribed to every channel; the host's load during the run beside the figures."),
    Generator("bench_loop_budget", "The 1 kHz loop's CPU budget: composed, composed_ethercat, baseline", "bench",
              [_bench("loop", "--transport", "ethercat", "--setups", "composed,composed_ethercat,baseline",
                    "--duration", "20")],
              note="Wall-clock figures: cycles/s, fresh commands, latency, CPU per cycle by part, with the host's "
                   "steal and busy shares during the run (composed_ethercat needs root for its network namespace)."),
]


def _commit() -> str:
    from ebert_control import provenance

    return provenance.commit(("ebert_control", "config"), length=12,
                             marker=" (with uncommitted changes in ebert_control/ or config/)")


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.node()}, {os.cpu_count()} CPUs ({cpu}), {platform.system()} {platform.release()}"


def _load() -> str:
    try:
        return "/".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def _display(cmd: list[str]) -> str:
    shown = ["python" if c == PY else c for c in cmd]
    return " ".join(shown)


def run(gen: Generator, out_dir: Path) -> bool:
    started = datetime.now(UTC)
    load_before = _load()
    t0 = time.monotonic()
    outputs, failures = [], []
    with tempfile.TemporaryDirectory(prefix=f"results_{gen.name}_") as tmp:
        for cmd in gen.commands:
            cmd = [c.replace("{tmp}", tmp) for c in cmd]
            p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
            if p.returncode != 0:
                failures.append((cmd, p.returncode, p.stderr.strip()[-2000:]))
            outputs.append(p.stdout.replace(tmp, "TMP"))
    seconds = time.monotonic() - t0
    body = []
    if failures:
        for cmd, rc, err in failures:
            body.append(f"**`{_display(cmd)}` exited with status {rc}:**\n\n```\n{err}\n```\n")
    else:
        body.append((gen.format or _verbatim)(outputs))
    commands = "\n".join(_display(c).replace("{tmp}", "TMP") for c in gen.commands)
    text = (f"# {gen.title}\n\n"
            f"Generated by `python tools/results.py --only {gen.name}` (`make {gen.group}`); do not edit by hand.\n\n"
            f"- date: {started:%Y-%m-%d %H:%M} UTC ({seconds:.0f} s)\n"
            f"- commit: {_commit()}\n"
            f"- machine: {_machine()}\n"
            f"- load average (1/5/15 min) before: {load_before}, after: {_load()}\n\n"
            + (f"{gen.note}\n\n" if gen.note else "")
            + "\n".join(body) + f"\nCommands:\n\n```sh\n{commands}\n```\n")
    (out_dir / f"{gen.name}.md").write_text(text)
    return not failures


def write_index(out_dir: Path) -> None:
    lines = ["# Generated results", "",
             "Each file here is written by `tools/results.py` and names the date, the commit and the machine it",
             "came from. `make results` writes the quick experiments, `make experiments` the long ones",
             "(optimisation, posture grid), `make bench` the benchmarks (timings depend on the machine and",
             "its load, stated in each file).", "",
             "| file | what | make target |", "|---|---|---|"]
    for gen in GENERATORS:
        path = out_dir / f"{gen.name}.md"
        link = f"[{gen.name}.md]({gen.name}.md)" if path.exists() else f"{gen.name}.md (not generated here)"
        lines.append(f"| {link} | {gen.title} | `make {gen.group}` |")
    known = {f"{gen.name}.md" for gen in GENERATORS} | {"README.md"}
    for path in sorted(out_dir.glob("*.md")):
        if path.name not in known:                  # written by another script: its first line is its title
            title = path.read_text().splitlines()[0].lstrip("# ").strip() if path.stat().st_size else path.stem
            lines.append(f"| [{path.name}]({path.name}) | {title} | the script the file names |")
    (out_dir / "README.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--group", choices=["results", "experiments", "bench", "all"], default="results")
    ap.add_argument("--only", default="", help="comma-separated generator names")
    ap.add_argument("--list", action="store_true", help="list the generators and exit")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results")
    args = ap.parse_args(argv)
    if args.list:
        for gen in GENERATORS:
            print(f"{gen.name:18s} {gen.group:8s} {gen.title}")
        return 0
    names = [n for n in args.only.split(",") if n]
    unknown = sorted(set(names) - {g.name for g in GENERATORS})
    if unknown:
        print(f"results: unknown generator {', '.join(unknown)} (--list shows them)", file=sys.stderr)
        return 2
    chosen = [g for g in GENERATORS if (g.name in names if names else args.group in ("all", g.group))]
    args.out.mkdir(parents=True, exist_ok=True)
    ok = True
    for gen in chosen:
        print(f"results: {gen.name} ...", file=sys.stderr, flush=True)
        good = run(gen, args.out)
        ok &= good
        status = "" if good else " (a command failed)"
        print(f"results: wrote {args.out / (gen.name + '.md')}{status}", file=sys.stderr)
    write_index(args.out)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
