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
  runs (its handler raises nothing), so a result being saved by on_result is saved whole. A
  second Ctrl-C abandons the items in flight. Returns True when every item was done (also
  when Ctrl-C came during the last ones). With abandon=True (items that take minutes) the
  first Ctrl-C abandons the items in flight at once (the pool is terminated) and run_jobs
  returns False; the results delivered before stay delivered.

`supervise` watches worker processes that fetch their own work (Optuna study workers: each
stops after its trial in progress on SIGINT). Invariants:
- Every process is started and joined (also when on_poll raises); the caller's SIGINT handler
  is back in place when it returns.
- Ctrl-C (SIGINT in the parent) is counted, never raised, and the first one is forwarded once
  to each worker still alive; with abandon=True a second one terminates the workers.
- It returns what the caller needs to tell an interrupted run from a failed one: the exit codes,
  how many SIGINTs came, and whether they were forwarded.
"""
from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from multiprocessing.process import BaseProcess
from typing import TypeVar

from .errors import in_worker

T = TypeVar("T")
R = TypeVar("R")


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(func: Callable[[T], R], item: T) -> tuple[str, R | BaseException]:
    return in_worker(func, item)


def run_jobs(func: Callable[[T], R], items: Iterable[T], workers: int, on_result: Callable[[T, R], object],
             label: str = "item", log: Callable[[str], object] | None = None, abandon: bool = False) -> bool:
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
            if interrupts and not stopping and not abandon:
                stopping = True
                if running:
                    log(f"stopping after the {len(running)} {label}(s) in progress (Ctrl-C again to abandon them)")
            if len(interrupts) > 1 or (interrupts and abandon):
                if running:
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
                if isinstance(value, BaseException) and kind == "error":
                    raise value
                on_result(items[i], value)
        return not pending
    finally:
        signal.signal(signal.SIGINT, previous)
        pool.terminate()
        pool.join()


@dataclass(frozen=True)
class Supervised:
    exitcodes: tuple          # per process, after join
    interrupts: int           # SIGINTs received while supervising
    forwarded: bool           # the first one was passed on to the workers alive then
    abandoned: bool           # a second one terminated them (abandon=True)

    def failed(self) -> list:
        """The exit codes of the processes that did not end cleanly."""
        return [c for c in self.exitcodes if c not in (0, None)]


def supervise(procs: Sequence[BaseProcess], poll_s: float = 0.1, on_poll: Callable[[], object] | None = None,
              on_interrupt: Callable[[], object] | None = None, abandon: bool = False) -> Supervised:
    """Start `procs` (multiprocessing processes, not yet started), wait until none is alive,
    calling on_poll() every poll_s; the first Ctrl-C calls on_interrupt() and is sent to each
    live worker as SIGINT, a second (abandon=True) terminates them."""
    interrupts: list = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupts.append(True))
    forwarded = abandoned = False
    try:
        for p in procs:
            p.start()
        while any(p.is_alive() for p in procs):
            if abandon and len(interrupts) > 1:
                abandoned = True
                for p in procs:
                    p.terminate()
                break
            if interrupts and not forwarded:
                forwarded = True
                if on_interrupt is not None:
                    on_interrupt()
                for p in procs:
                    if p.is_alive() and p.pid is not None:
                        os.kill(p.pid, signal.SIGINT)
            time.sleep(poll_s)
            if on_poll is not None:
                on_poll()
    finally:
        for p in procs:
            p.join()
        signal.signal(signal.SIGINT, previous)
    return Supervised(tuple(p.exitcode for p in procs), len(interrupts), forwarded, abandoned)
