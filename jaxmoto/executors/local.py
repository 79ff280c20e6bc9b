"""Chunks computed in this process, or in a pool of spawned worker processes, each pinned to a core."""

from __future__ import annotations

import functools
import json
import signal
import sys

from .._checks import configure_jax
from ..survey import kernel
from .interruptible import Abandoned, call

__all__ = ["LocalExecutor", "pin_to_core", "worker_compute", "worker_init"]


#: Signals after which a survey stops once the chunks in flight are written (SIGTERM is what a
#: cluster scheduler sends before it kills a job); worker processes ignore them.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class LocalExecutor:
    """Chunks computed in this process (``workers=1``, the default: one process already keeps
    every core busy with the classification kernel; chunk k+1 is dispatched before chunk k is
    handed over, so that writing overlaps computing) or in ``workers`` spawned processes, each
    pinned to its own core.  Processes are spawned, never forked: JAX is not fork-safe.

    Parameters
    ----------
    workers : int
        Worker processes (>= 1).
    """

    def __init__(self, workers: int = 1):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.workers = workers

    def __repr__(self):
        return f"LocalExecutor(workers={self.workers})"

    def chunks(self, spec, pending, stop):
        """Yield ``(k, rows, seconds)`` for each pending chunk, in completion order; after ``stop``
        is set, none is started and those in flight are still handed over.

        Parameters
        ----------
        spec : jaxmoto.SurveySpec
            The survey.
        pending : list of int
            Chunk indices still to compute.
        stop : threading.Event
            Set by the caller to stop (Ctrl-C, SIGTERM).
        """
        workers = min(self.workers, len(pending))  # no point spawning idle processes
        if workers <= 1:
            yield from _pipelined_chunks(spec, pending, stop)
            return
        yield from _process_pool_chunks(spec, pending, workers, stop)


def _pipelined_chunks(spec, pending, stop):
    """Chunks in this process, two deep: chunk k+1 is dispatched (XLA computes it on its own
    threads) before chunk k is handed over, so that writing chunk k overlaps computing k+1.
    After ``stop``, nothing more is dispatched and the chunk in flight is still handed over; so
    it is if dispatching the next one fails (the error is raised after it).

    A chunk's ``seconds`` run from its dispatch or the previous chunk's hand-over, whichever is
    later, to its own: the time the loop waited for it, so that they add up to the loop's.

    Dispatching and collecting run on a helper thread (:mod:`jaxmoto.executors.interruptible`) so that a signal is
    handled at once: a dispatch still running after ``stop`` (the first chunk's, compiling the
    kernel) is abandoned; the chunk in flight is waited for (a second signal's handler raises)."""
    import time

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


def _process_pool_chunks(spec, pending, workers, stop):
    import concurrent.futures as cf
    import multiprocessing as mp

    spec_json = spec.to_json()
    ctx = mp.get_context("spawn")  # never fork a process that has imported JAX
    counter = ctx.Value("i", 0)
    pool = cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=worker_init, initargs=(counter,))
    finished, handed = False, 0
    try:
        todo = list(pending)
        running = {}
        while todo or running:
            while todo and len(running) < 2 * workers and not stop.is_set():
                k = todo.pop(0)
                running[pool.submit(worker_compute, spec_json, k)] = k
            if not running:
                break
            done, _ = cf.wait(running, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            if not done and stop.is_set() and handed == 0:
                return  # stopped while the workers start and compile: nothing computed to wait for
            for fut in done:
                k = running.pop(fut)
                rows, seconds = fut.result()
                handed += 1
                yield k, rows, seconds
        finished = True
    finally:
        if not finished:
            _stop_pool(pool)


def _stop_pool(pool) -> None:
    """After an error, a second Ctrl-C or a stop before any chunk came back: no chunk being computed
    is waited for (nothing of it would be written), so the command stops at once."""
    processes = list(getattr(pool, "_processes", {}).values())  # CPython's; 3.14 has terminate_workers
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        proc.terminate()  # the workers ignore SIGINT; a chunk cut short is computed again on resume


def pin_to_core(index: int) -> None:
    """Pin this process to core ``index % cores`` (Linux; elsewhere a no-op).

    XLA's CPU runtime spreads one process's kernel over every core it may use, so N worker
    processes on N cores would each spawn N busy threads; pinning gives each worker its own core.
    """
    import os

    if not hasattr(os, "sched_setaffinity"):
        return
    cores = sorted(os.sched_getaffinity(0))
    core = {cores[index % len(cores)]}
    # Affinity is per thread on Linux: pin every existing thread; new ones inherit it.
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, core)
        except OSError:
            pass


def worker_init(counter=None, warm_spec_json: str | None = None) -> None:
    """Configure a spawned worker: float64, SIGINT and SIGTERM ignored, its own core.

    Parameters
    ----------
    counter : multiprocessing.Value, optional
        Shared counter handing each worker the index of the core it is pinned to.
    warm_spec_json : str, optional
        Compile that survey's kernel now (the benchmark times steady state).
    """
    for sig in STOP_SIGNALS:  # the parent decides when to stop (a scheduler signals the whole group)
        signal.signal(sig, signal.SIG_IGN)
    if counter is not None:
        with counter.get_lock():
            index = counter.value
            counter.value += 1
        pin_to_core(index)
    configure_jax()
    if warm_spec_json is not None:
        kernel.compute_chunk(_spec_from_json(warm_spec_json), 0)


@functools.lru_cache(maxsize=8)
def _spec_from_json(spec_json: str):
    from ..survey.spec import SurveySpec

    return SurveySpec.from_dict(json.loads(spec_json))


def worker_compute(spec_json: str, k: int):
    """Entry point of a worker process: compute chunk ``k`` of the survey given as JSON."""
    return kernel.compute_chunk(_spec_from_json(spec_json), k)
