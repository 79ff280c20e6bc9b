"""Chunks computed in this process: the survey's own executor, below :mod:`jaxmoto.executors`.

:func:`jaxmoto.run_survey` runs here when no executor is given, and
:class:`jaxmoto.executors.LocalExecutor` with one worker calls :func:`pipelined_chunks` too, so
that the survey layer needs nothing from the executors built on top of it.
"""

from __future__ import annotations

import sys
import time

from . import kernel
from .interruptible import Abandoned, call

__all__ = ["InProcess", "pipelined_chunks"]


class InProcess:
    """Chunks computed in this process (:func:`pipelined_chunks`): what
    ``LocalExecutor(workers=1)`` does, without the executors package."""

    workers = 1  #: run_survey prefetches the sampler only where this process samples

    def __repr__(self):
        return "InProcess()"

    def chunks(self, spec, pending, stop):
        """Yield ``(k, rows, seconds)`` for each pending chunk: :func:`pipelined_chunks`, whose
        arguments these are."""
        yield from pipelined_chunks(spec, pending, stop)


def pipelined_chunks(spec, pending, stop):
    """Chunks in this process, two deep: chunk k+1 is dispatched (XLA computes it on its own
    threads) before chunk k is handed over, so that writing chunk k overlaps computing k+1.
    After ``stop``, nothing more is dispatched and the chunk in flight is still handed over; so
    it is if dispatching the next one fails (the error is raised after it).

    A chunk's ``seconds`` run from its dispatch or the previous chunk's hand-over, whichever is
    later, to its own: the time the loop waited for it, so that they add up to the loop's.

    Dispatching and collecting run on a helper thread (:mod:`jaxmoto.survey.interruptible`) so
    that a signal is handled at once: a dispatch still running after ``stop`` (the first chunk's,
    compiling the kernel) is abandoned; the chunk in flight is waited for (a second signal's
    handler raises).

    Parameters
    ----------
    spec : jaxmoto.SurveySpec
        The survey.
    pending : list of int
        Chunk indices still to compute.
    stop : threading.Event
        Set by the caller to stop; ``stop.kernel_notice`` (optional) says when the first dispatch
        is slow (it compiles the kernel).
    """
    in_flight, handed = None, 0.0

    def hand_over(chunk):
        nonlocal handed
        rows, _ = call(kernel.collect_chunk, chunk)
        now = time.perf_counter()
        seconds, handed = now - max(chunk.started, handed), now
        return chunk.k, rows, seconds

    for k in pending:
        if stop.is_set():  # e.g. Ctrl-C while the first chunk's kernel compiled: start no other
            break
        # The first dispatch of a resumed run compiles the kernel: run_survey may hand a notice
        # (stop.kernel_notice) that says so if it is slow.
        notice = getattr(stop, "kernel_notice", None) if in_flight is None and handed == 0.0 else None
        try:  # looked up here, as collect_chunk: tests wrap them
            if notice is not None:
                notice.start()
            dispatched = call(kernel.dispatch_chunk, spec, k, stop=stop, slow=1.0,
                              on_slow=notice.slow if notice is not None else None)  # fmt: skip
            if notice is not None:
                notice.ready()
        except Abandoned:  # stopped while it compiled: nothing of it to hand over
            break
        except BaseException:
            if in_flight is not None and not isinstance(sys.exc_info()[1], KeyboardInterrupt):
                yield hand_over(in_flight)  # computed work is written before the error propagates
            raise
        if in_flight is not None:
            yield hand_over(in_flight)
        in_flight = dispatched
    if in_flight is not None:
        yield hand_over(in_flight)
