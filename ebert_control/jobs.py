"""Long jobs over a process pool that stop cleanly (ROS-free).

`run_jobs` runs func(item) for every item in `workers` spawned processes, at most one item
in flight per worker, and hands each result to on_result(item, result) in the parent as it
arrives (the caller saves it at once). Invariants:
- An exception in a worker ends the job at once with that exception in the parent (the
  pool is terminated): a worker error never hangs the pool (errors.in_worker makes every
  exception picklable).
- Ctrl-C (SIGINT in the parent; the workers ignore it, so a terminal's Ctrl-C reaching the
  whole process group changes nothing) stops handing out items: the items in flight finish
  and are delivered, then run_jobs returns False. SIGINT is only counted while run_jobs
  runs (its handler raises nothing), so a result being saved by on_result is saved whole. A second Ctrl-C abandons the items in
  flight. Returns True when every item was done (also when Ctrl-C came during the last ones).
"""
from __future__ import annotations

import signal
import sys
import time

from .errors import in_worker


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(func, item):
    return in_worker(func, item)


def run_jobs(func, items, workers: int, on_result, label: str = "item", log=None) -> bool:
    import multiprocessing as mp

    log = log or (lambda text: print(text, file=sys.stderr))
    items = list(items)
    pending = list(range(len(items)))
    running: dict = {}                                   # index -> AsyncResult
    interrupts = []                                      # one entry per SIGINT, set by the handler
    previous = signal.signal(signal.SIGINT, lambda *_: interrupts.append(True))
    stopping = False
    pool = mp.get_context("spawn").Pool(max(1, min(workers, len(items) or 1)), initializer=_ignore_sigint)
    try:
        while pending or running:
            if interrupts and not stopping:
                stopping = True
                if running:
                    log(f"stopping after the {len(running)} {label}(s) in progress (Ctrl-C again to abandon them)")
            if len(interrupts) > 1:
                log(f"abandoning the {len(running)} {label}(s) in progress")
                return False
            if stopping and not running:
                break
            while pending and not stopping and len(running) < workers:
                i = pending.pop(0)
                running[i] = pool.apply_async(_call, (func, items[i]))
            done = [i for i, r in running.items() if r.ready()]
            if not done:
                time.sleep(0.05)
                continue
            for i in done:                               # a SIGINT meanwhile only counts: the result is saved whole
                kind, value = running.pop(i).get()
                if kind == "error":
                    raise value
                on_result(items[i], value)
        return not pending
    finally:
        signal.signal(signal.SIGINT, previous)
        pool.terminate()
        pool.join()
