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
    rows = ["| mode | f [Hz] | linear [Hz] | amplitude [mm] | eta | firings | valid |", "|---|---|---|---|---|---|---|"]
    for out in outputs:
        r = json.loads(out)
        eta = "n/a" if r.get("eta") is None else f"{r['eta']:.2f}"
        rows.append(f"| M{r['mode']} | {r['frequency_hz']:.3f} | {r['predicted_frequency_hz']:.3f} | "
                    f"{r['amplitude'] * 1e3:.2f} | {eta} | {r['firings']} | {r.get('valid', '')} |")
    return "\n".join(rows) + "\n"


GENERATORS: list[Generator] = [
    Generator("modes_linear", "Linear modes at the standing and stepping postures", "results",
              [_cli("modes", "linear", "--posture", "standing", "--no-write"),
               _cli("modes", "linear", "--posture", "stepping", "--no-write")],
              note="v: task-space unit vector with rotations multiplied by the trunk's radius of gyration; "
                   "w = J_ik v, the joint-space vector in rad."),
    Generator("modes_nnm", "Nonlinear normal modes at the standing posture (20 energies per mode)", "results",
              [_cli("modes", "nnm", "--posture", "standing", "--energies", "20", "--workers", "1", "--out", "{tmp}")],
              note="Brake-orbit families up to a 2 cm linear amplitude (rotations scaled); T(E_max)/T0 is the "
                   "period at the highest energy over the linear period; the singular values are the "
                   "nonlinearity measure (docs/method.md)."),
    Generator("sim_excite", "Bang-bang excitation of each mode from rest (MuJoCo, pinned feet, 8 s)", "results",
              [_cli("sim", "excite", "--mode", str(m), "--seconds", "8", "--json", "--out", "{tmp}")
               for m in range(1, 7)],
              format=_excite_table,
              note="Published sim parameters (standing posture; velocity limit 5 rad/s for M5 and M6); "
                   "eta over whole cycles of the last part of the run."),
    Generator("sim_optimise", "CMA-ES step optimisation, 150 trials per mode from the published row", "experiments",
              [_cli("sim", "optimise", "--mode", str(m), "--trials", "150", "--workers", "2", "--out", "{tmp}")
               for m in range(1, 7)]),
    Generator("sim_grid", "Posture grid: bang-bang excitation only, free feet, 40 s per cell", "experiments",
              [_cli("sim", "grid", "--seconds", "40", "--workers", "2", "--out", "{tmp}")]),
    Generator("bench_modes", "ebert-bench modes", "bench", [_cli("bench", "modes")]),
    Generator("bench_bridge", "ebert-bench bridge", "bench", [_cli("bench", "bridge", "--duration", "60")]),
    Generator("bench_estimation", "ebert-bench estimation", "bench",
              [_cli("bench", "estimation", "--duration", "30")]),
    Generator("bench_recorder", "ebert-bench recorder", "bench", [_cli("bench", "recorder", "--duration", "20")]),
    Generator("bench_loop", "ebert-bench loop", "bench", [_cli("bench", "loop", "--duration", "60")]),
    Generator("bench_sim", "ebert-bench sim", "bench", [_cli("bench", "sim")]),
    Generator("bench_faults", "ebert-bench faults", "bench", [_cli("bench", "faults")]),
    Generator("bench_can_wire", "ebert-bench can-wire", "bench", [_cli("bench", "can-wire")]),
    Generator("bench_soak", "ebert-bench soak", "bench", [_cli("bench", "soak", "--minutes", "5")]),
]


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _commit() -> str:
    commit = _git("rev-parse", "--short=12", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", "ebert_control", "config")
    return commit + (" (with uncommitted changes in ebert_control/ or config/)" if dirty and dirty != "unknown" else "")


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
