"""How a run is stopped: the signals it stops after, and long calls into XLA made on a helper
thread, so that Ctrl-C is heard while they run.

Python runs a signal handler only in the main thread, between bytecodes: while the main thread
sits inside XLA (compiling a survey kernel takes 10-60 s, waiting for a big chunk several seconds)
a Ctrl-C is not even acknowledged until XLA returns.  :func:`call` runs such a call on a daemon
thread and has the main thread wait for it in short slices, during which the handler runs at once.
A thread, not a process: JAX must never be forked, and the compiled program stays in this process.

A call that is *abandoned* (the survey stopped while it ran) goes on in its thread until XLA
returns; :func:`busy` says whether one still does, so that the command line can end the process
at once (``os._exit``) instead of letting the interpreter tear JAX down under a running compile.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable

__all__ = ["STOP_SIGNALS", "Abandoned", "busy", "call"]

#: Signals after which a survey stops once the chunks in flight are written (SIGTERM is what a
#: cluster scheduler sends before it kills a job); worker processes ignore them.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Seconds between the main thread's checks of the stop event (and its signal handlers' chances to run).
_SLICE = 0.05

_lock = threading.Lock()
_idle: list[_Worker] = []  # helper threads waiting for a call (a thread per call costs ~1 ms on a busy machine)
_busy: set[_Worker] = set()


class _Worker:
    """A daemon thread that runs one call at a time; back in :data:`_idle` when its call is done."""

    def __init__(self):
        self.task = None
        self.ready = threading.Event()  # a task was handed over
        self.thread = threading.Thread(target=self._loop, name="jaxmoto-call", daemon=True)
        self.thread.start()

    def _loop(self):
        while True:
            self.ready.wait()
            self.ready.clear()
            fn, args, box, done = self.task
            try:
                box["value"] = fn(*args)
            except BaseException as exc:  # handed to the waiting thread, re-raised there
                box["error"] = exc
            self.task = None
            with _lock:
                _busy.discard(self)
                _idle.append(self)
            done.set()


class Abandoned(Exception):
    """The stop event was set while the call ran; its result is not waited for."""


def busy() -> bool:
    """Whether a call abandoned by :func:`call` is still running in its thread."""
    with _lock:
        return bool(_busy)


def call(fn: Callable, *args, stop: threading.Event | None = None, grace: float = 0.5,
         slow: float | None = None, on_slow: Callable[[], None] | None = None):  # fmt: skip
    """``fn(*args)``, run on a helper thread while this (main) thread waits in short slices.

    Parameters
    ----------
    stop : threading.Event, optional
        Once set (by a signal handler), the call is given ``grace`` seconds more and then
        abandoned: :class:`Abandoned` is raised and its thread left to finish on its own.
        Without it the call is always waited for (a chunk whose rows are to be written).
    slow, on_slow : optional
        ``on_slow()`` is called once if the call has not returned after ``slow`` seconds (to say
        what is taking so long, e.g. compiling).

    Exceptions of ``fn`` are raised here; so is whatever a signal handler raises while this
    thread waits (a second Ctrl-C), leaving the call to finish in its thread.  Off the main
    thread (no signal reaches it) ``fn`` is simply called.
    """
    if threading.current_thread() is not threading.main_thread():
        return fn(*args)
    box: dict = {}
    done = threading.Event()
    with _lock:
        worker = _idle.pop() if _idle else None
    worker = worker or _Worker()
    with _lock:
        _busy.add(worker)
    worker.task = (fn, args, box, done)
    worker.ready.set()
    t0 = time.perf_counter()
    stopped_at = None
    while not done.wait(_SLICE):  # a signal interrupts the wait; its handler runs here
        now = time.perf_counter()
        if on_slow is not None and slow is not None and now - t0 > slow:
            on_slow()
            on_slow = None
        if stop is not None and stop.is_set():
            stopped_at = now if stopped_at is None else stopped_at
            if now - stopped_at > grace:
                raise Abandoned
    if "error" in box:
        raise box["error"]
    return box["value"]
