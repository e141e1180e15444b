"""ebert-bench: benchmarks that print figures, each against a baseline measured in the same run.

  ebert-bench modes [--energies N] [--workers W] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def bench_modes(args) -> dict:
    from ..model.conservative import PinnedTrunkModel
    from ..modes import nnm
    from ..modes.linear import analyse
    from ..robot import default
    from .modes import _solve_mode
    from concurrent.futures import ProcessPoolExecutor

    robot = default()
    t0 = time.perf_counter()
    analyses = {p: analyse(robot, p) for p in ("standing", "stepping")}
    t_linear = (time.perf_counter() - t0) / 2

    # Baseline for the corrector: plain Newton (fresh finite-difference Jacobian every
    # iteration) against Newton-Broyden, same mode, same energies.
    model = PinnedTrunkModel.for_posture(robot, "standing")
    times = {}
    for name, broyden in (("newton", False), ("broyden", True)):
        solver = nnm.BrakeOrbitSolver(model, analyses["standing"], broyden=broyden)
        e_max = nnm.default_max_energy(solver, 4)
        t0 = time.perf_counter()
        nnm.continue_family(solver, 4, e_max * np.arange(1, 6) / 5)
        times[name] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        list(pool.map(_solve_mode, [None] * 6, ["standing"] * 6, range(1, 7), [args.energies] * 6,
                      [0.02] * 6, [200] * 6))
    t_nnm = time.perf_counter() - t0
    return {"linear_analysis_s": t_linear, "nnm_6_modes_s": t_nnm, "energies_per_mode": args.energies,
            "workers": args.workers, "corrector_mode4_5_energies_s": times,
            "broyden_speedup_vs_newton": times["newton"] / times["broyden"]}


def cmd_modes(args) -> int:
    r = bench_modes(args)
    if args.json:
        json.dump(r, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print("modal analysis benchmark")
    print(f"  linear analysis (equilibrium + eigenproblem), per posture: {r['linear_analysis_s'] * 1e3:8.1f} ms")
    print(f"  NNM, 6 modes x {r['energies_per_mode']} energies, {r['workers']} workers:   {r['nnm_6_modes_s']:8.1f} s")
    c = r["corrector_mode4_5_energies_s"]
    print(f"  corrector, M4 x 5 energies: Newton (baseline) {c['newton']:.2f} s, Newton-Broyden {c['broyden']:.2f} s"
          f"  -> {r['broyden_speedup_vs_newton']:.2f}x")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ebert-bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("modes", help="time of the linear analysis and of a 6-mode NNM run")
    m.add_argument("--energies", type=int, default=20)
    m.add_argument("--workers", type=int, default=2)
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_modes)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
