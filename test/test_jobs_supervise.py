"""jobs.supervise, the worker supervision of `ebert-sim gaitmap` and `ebert-sim optimise`:
every process started and joined, a worker's failure reported by exit code, the first Ctrl-C
forwarded once to the live workers, a second one (abandon=True) terminating them, and the
caller's SIGINT handler back in place afterwards. The workers are real spawned processes."""
import multiprocessing as mp
import os
import signal
import time

from ebert_control.jobs import supervise

CTX = mp.get_context("spawn")


def _exit_with(code, ready):
    ready.set()
    os._exit(code)


def _until_sigint(ready):
    """Ends cleanly (exit 0) once SIGINT comes, as a study worker after its trial."""
    got = []
    signal.signal(signal.SIGINT, lambda *_: got.append(True))
    ready.set()
    deadline = time.monotonic() + 60.0
    while not got and time.monotonic() < deadline:
        time.sleep(0.01)
    os._exit(0 if got else 9)


def _deaf(ready):
    """Ignores SIGINT: only a terminate ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    ready.set()
    time.sleep(60.0)


def _sigint_self_when(ready_events, times=1):
    """on_poll: SIGINT to this process (the parent) `times` times, once every worker is ready."""
    sent = []

    def poll():
        if len(sent) < times and all(e.is_set() for e in ready_events):
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)
    return poll


def test_exit_codes_are_reported_and_nothing_was_interrupted():
    events = [CTX.Event() for _ in range(2)]
    procs = [CTX.Process(target=_exit_with, args=(c, e)) for c, e in zip((0, 3), events, strict=True)]
    before = signal.getsignal(signal.SIGINT)
    done = supervise(procs, poll_s=0.02)
    assert done.exitcodes == (0, 3) and done.failed() == [3]
    assert done.interrupts == 0 and not done.forwarded and not done.abandoned
    assert signal.getsignal(signal.SIGINT) is before


def test_the_first_ctrl_c_is_forwarded_once_and_the_workers_finish():
    events = [CTX.Event() for _ in range(2)]
    procs = [CTX.Process(target=_until_sigint, args=(e,)) for e in events]
    told = []
    before = signal.getsignal(signal.SIGINT)
    t0 = time.monotonic()
    done = supervise(procs, poll_s=0.02, on_poll=_sigint_self_when(events), on_interrupt=lambda: told.append(1))
    assert time.monotonic() - t0 < 30.0
    assert done.exitcodes == (0, 0) and done.failed() == []        # each ended on the forwarded SIGINT
    assert done.interrupts == 1 and done.forwarded and not done.abandoned and told == [1]
    assert signal.getsignal(signal.SIGINT) is before


def test_a_second_ctrl_c_abandons_the_workers_only_when_asked():
    event = CTX.Event()
    done = supervise([CTX.Process(target=_deaf, args=(event,))], poll_s=0.02,
                     on_poll=_sigint_self_when([event], times=2), abandon=True)
    assert done.abandoned and done.interrupts == 2 and done.exitcodes == (-signal.SIGTERM,)
    # without abandon, the second Ctrl-C changes nothing: the worker that ignores SIGINT is
    # terminated here by the test itself once both came
    event = CTX.Event()
    proc = CTX.Process(target=_deaf, args=(event,))
    poll = _sigint_self_when([event], times=2)
    polls = []

    def watch():
        poll()
        polls.append(1)
        if len(polls) > 20 and proc.is_alive():
            proc.terminate()
    done = supervise([proc], poll_s=0.02, on_poll=watch)
    assert not done.abandoned and done.interrupts == 2 and done.forwarded and len(polls) > 20
