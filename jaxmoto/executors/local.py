"""Chunks computed in this process, or in a pool of spawned worker processes, each pinned to a core."""

from __future__ import annotations

import functools
import json
import signal

from .._checks import configure_jax
from ..survey import kernel
from ..survey.inprocess import pipelined_chunks
from ..survey.interruptible import STOP_SIGNALS

__all__ = ["LocalExecutor", "pin_to_core", "worker_compute", "worker_init"]


class LocalExecutor:
    """Chunks computed in this process (``workers=1``, the default: one process already keeps
    every core busy with the classification kernel; chunk k+1 is dispatched before chunk k is
    handed over, so that writing overlaps computing: :func:`jaxmoto.survey.inprocess.pipelined_chunks`)
    or in ``workers`` spawned processes, each pinned to its own core.  Processes are spawned,
    never forked: JAX is not fork-safe.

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
            yield from pipelined_chunks(spec, pending, stop)
            return
        yield from _process_pool_chunks(spec, pending, workers, stop)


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
