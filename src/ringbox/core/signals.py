"""Stopping a run on SIGINT, SIGTERM or SIGHUP: the signal sets a flag, the loop stops on it.

Python's own SIGINT handler raises KeyboardInterrupt at whatever point the main thread has
reached. When that is the dispatch of a numba kernel, the kernel returns with the exception set
and Python reports "SystemError: CPUDispatcher(...) returned a result with an exception set"
(measured: 2 of 6 Ctrl-C's in an N 3000 SEI run); SIGTERM and SIGHUP end the process at once,
with no word and nothing committed since the last checkpoint. ``StopSignals`` replaces their
handlers, for the duration of ``Simulation.run`` and in the main thread only (Python allows
handlers nowhere else; a run in a worker thread keeps the process's handling), by one that only
records the signal. The loop looks at the record between steps, never inside one: it commits a
checkpoint of the state it has reached and raises ``RunInterrupted``. So the stop waits for the
step under way: at N 1e5 a step takes seconds, and so may the answer to Ctrl-C. Signals that
arrive while that last checkpoint is committed are recorded too, and wait for it (the commit is
atomic anyway: a SIGKILL then leaves the previous file whole). A signal whose disposition is
SIG_IGN when the run starts (``nohup`` ignores SIGHUP) is left ignored. ``deferred_signals``
does the same for work that has nothing to commit (a simulation's set-up: initial conditions and
the first gravity, seconds at large N, and numba's compilation on a first run), and then hands
the signals on to the handlers it restores: Ctrl-C is a KeyboardInterrupt after the kernels. A
second signal of a kind there is handed on at once, so an impatient Ctrl-C still stops it.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from . import units

# The signals a run stops on, those this platform has (Windows lacks SIGHUP).
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, name))


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal, at a step boundary, after committing a checkpoint there.

    A KeyboardInterrupt, so that code written for Ctrl-C (a notebook, ``except
    KeyboardInterrupt``) keeps working. ``signum``, ``t`` (1/Omega, the checkpoint's time),
    ``path`` (the run file), ``finished`` (the signal came as the run reached its end, so the file
    holds the whole run) and ``exit_status`` (128 + signum, the shell's convention: 130 for
    SIGINT, 143 for SIGTERM).
    """

    def __init__(self, signum: int, t: float, path, finished: bool = False):
        self.signum = int(signum)
        self.t = float(t)
        self.path = path
        self.finished = finished
        how = "" if finished else f": Simulation.resume('{path}').run() continues it"
        super().__init__(self.sentence() + how)

    @property
    def signal_name(self) -> str:
        return signal_name(self.signum)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum

    def sentence(self) -> str:
        where = f"t = {self.t / units.T_ORBIT:.6g} orbits"
        if self.finished:
            return (f"{self.signal_name} as the run reached its end, {where}; '{self.path}' holds "
                    f"the whole run")
        return (f"stopped by {self.signal_name} at {where}, after the step under way; "
                f"'{self.path}' holds the run up to there (a checkpoint was committed)")


class StopSignals:
    """Context manager: while inside, SIGINT, SIGTERM and SIGHUP are recorded, not acted on.

    ``received`` lists the signal numbers in order of arrival; ``signum`` is the first, or None.
    The previous handlers are restored on exit. Outside the main thread it does nothing. With
    ``escalate``, a signal that arrives a second time goes to the previous handler at once.
    """

    def __init__(self, escalate: bool = False):
        self.received: list[int] = []
        self._previous: dict[int, object] = {}
        self._escalate = escalate
        self.escalated = False  # a signal was handed on at once

    @property
    def signum(self) -> int | None:
        return self.received[0] if self.received else None

    def _handle(self, signum, frame) -> None:
        # Only a record: whatever the main thread was doing (a kernel's dispatch, a commit)
        # goes on untouched.
        again = signum in self.received
        self.received.append(signum)
        if again and self._escalate:
            self.escalated = True
            self.__exit__()
            signal.raise_signal(signum)

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is not threading.main_thread():
            return self
        for signum in STOP_SIGNALS:
            previous = signal.getsignal(signum)
            # SIG_IGN: the user asked for the signal to be ignored (nohup); None: a handler
            # installed outside Python, which could not be put back.
            if previous is signal.SIG_IGN or previous is None:
                continue
            signal.signal(signum, self._handle)
            self._previous[signum] = previous
        return self

    def __exit__(self, *exc) -> bool:
        while self._previous:
            signum, previous = self._previous.popitem()
            signal.signal(signum, previous)
        return False


@contextmanager
def deferred_signals():
    """While inside, SIGINT, SIGTERM and SIGHUP are held; on leaving, each one held is raised
    again, once, for the handlers then restored (the default: KeyboardInterrupt for SIGINT, the
    end of the process for SIGTERM and SIGHUP)."""
    stop = StopSignals(escalate=True)
    try:
        with stop:
            yield
    finally:
        if not stop.escalated:
            for signum in dict.fromkeys(stop.received):
                signal.raise_signal(signum)
