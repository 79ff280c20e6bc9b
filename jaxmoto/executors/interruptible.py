"""Long calls into XLA made on a helper thread, so that Ctrl-C is heard while they run.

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

import threading
import time
from collections.abc import Callable

__all__ = ["Abandoned", "busy", "call"]

#: Seconds between the main thread's checks of the stop event (and its signal handlers' chances to run).
_SLICE = 0.05

_threads: set[threading.Thread] = set()


class Abandoned(Exception):
    """The stop event was set while the call ran; its result is not waited for."""


def busy() -> bool:
    """Whether a call abandoned by :func:`call` is still running in its thread."""
    return any(t.is_alive() for t in list(_threads))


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

    def target():
        try:
            box["value"] = fn(*args)
        except BaseException as exc:  # handed to the waiting thread, re-raised there
            box["error"] = exc

    thread = threading.Thread(target=target, name=f"jaxmoto-{getattr(fn, '__name__', 'call')}", daemon=True)
    _threads.add(thread)
    thread.start()
    t0 = time.perf_counter()
    stopped_at = None
    try:
        while thread.is_alive():
            thread.join(_SLICE)  # a signal interrupts the wait; its handler runs here
            now = time.perf_counter()
            if on_slow is not None and slow is not None and now - t0 > slow and thread.is_alive():
                on_slow()
                on_slow = None
            if stop is not None and stop.is_set() and thread.is_alive():
                stopped_at = now if stopped_at is None else stopped_at
                if now - stopped_at > grace:
                    raise Abandoned
    finally:
        if not thread.is_alive():
            _threads.discard(thread)
    if "error" in box:
        raise box["error"]
    return box["value"]
