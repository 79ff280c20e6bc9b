"""Run survey chunks on a Dask cluster (``pip install jaxmoto[dask]``).

``python -m jaxmoto survey SPEC.toml --executor dask [--scheduler ADDRESS | --workers N]``: each
chunk is a Dask task (:func:`jaxmoto.executors.local.worker_compute`, a pure function of the survey
definition and the chunk index), computed in Dask worker processes; the results come back to
the one writer -- the process that runs the command -- which writes them into the same HDF5
layout as a local run (byte-for-byte identical datasets: the same kernel on the same designs).
Without ``--scheduler`` a ``LocalCluster`` of N single-threaded worker processes is started;
its scheduler, workers and nannies listen on 127.0.0.1 only (the dashboard is off), so nothing
else on the network can submit tasks to it or read its data.  ``--scheduler ADDRESS`` connects
out to a scheduler the user runs; what that one listens on is the user's choice.

Workers are configured by :class:`JaxWorker` (a Dask worker plugin; ``dask worker ...
--preload jaxmoto.executors.dask`` does the same): float64, and on a LocalCluster each worker
process pinned to its own core, since XLA's CPU runtime otherwise spreads every worker's kernel
over all cores.

Faults: if a worker dies mid-chunk, the scheduler recomputes that task elsewhere (Dask's
``allowed-failures``); every chunk is written exactly once, when its result first arrives.  If
the client (the writer) dies, the HDF5 file is as after any interruption and ``--resume``
continues it, locally or on a cluster.  At most ``2 x workers`` chunks are in flight, so
memory stays bounded whatever the survey size.
"""

from __future__ import annotations

import hashlib

__all__ = ["LOOPBACK", "DaskExecutor", "JaxWorker", "dask_chunks", "dask_setup"]

#: The address the LocalCluster of ``--workers N`` listens on.
LOOPBACK = "127.0.0.1"


def _configure_process(worker=None) -> None:
    from .._checks import configure_jax

    configure_jax()
    # LocalCluster names its workers 0, 1, ...: give each its own core (see pin_to_core).
    name = getattr(worker, "name", None)
    if isinstance(name, int) or (isinstance(name, str) and name.isdigit()):
        from .local import pin_to_core

        pin_to_core(int(name))


try:  # the plugin base class only exists where dask.distributed is installed
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - dask is an optional extra
    _WorkerPlugin = object


class JaxWorker(_WorkerPlugin):
    """Dask worker plugin: float64 in each worker process, pinned to its own core on a LocalCluster."""

    name = "jaxmoto-jax"

    def setup(self, worker=None):
        """Configure JAX in the worker process (called by Dask when the worker starts).

        Parameters
        ----------
        worker : distributed.Worker, optional
            The worker (unused).
        """
        _configure_process(worker)


def dask_setup(worker=None):
    """Entry point for ``dask worker ... --preload jaxmoto.executors.dask``.

    Parameters
    ----------
    worker : distributed.Worker, optional
        The worker being started (unused).
    """
    _configure_process(worker)


def _client(workers: int, scheduler: str | None):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise RuntimeError("--executor dask needs Dask: pip install 'jaxmoto[dask]'") from exc
    if scheduler:
        try:
            return Client(scheduler), None
        except OSError as exc:  # Dask's "Timed out trying to connect ..." names neither option nor cure
            raise RuntimeError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); check --scheduler, "
                               "or leave it out for a local cluster") from None  # fmt: skip
    # host: every listener of the cluster (scheduler, workers, nannies) on loopback, whatever
    # Dask's default; anyone who could reach the scheduler could run code in its workers.
    cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True, host=LOOPBACK,
                           dashboard_address=None)  # fmt: skip
    return Client(cluster), cluster


def dask_chunks(spec, pending, *, workers: int = 1, scheduler: str | None = None, stop=None, connection=None):
    """Yield ``(k, rows, seconds)`` for each pending chunk, computed on a Dask cluster.

    Parameters
    ----------
    spec : SurveySpec
        The survey.
    pending : list of int
        Chunk indices still to compute.
    workers : int
        Worker processes of the LocalCluster (ignored with ``scheduler``; the in-flight limit
        then follows the cluster's size).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``).
    stop : threading.Event, optional
        When set, no further chunks are submitted and the generator ends after those in flight.
    connection : (client, cluster), optional
        Already connected (:meth:`DaskExecutor.connect`); closed at the end all the same.
    """
    from dask.distributed import as_completed

    from .local import worker_compute

    client, cluster = connection if connection is not None else _client(workers, scheduler)
    try:
        client.register_plugin(JaxWorker())
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or workers)
        spec_json = spec.to_json()
        # Task keys name the whole definition, not just the survey's name: on a shared scheduler a
        # different survey of the same name must never be handed this one's results.
        tag = hashlib.sha1(spec_json.encode()).hexdigest()[:16]
        todo = list(pending)
        in_flight = as_completed()
        keys = {}

        def submit(k):
            fut = client.submit(worker_compute, spec_json, k, key=f"jaxmoto-{spec.name}-{tag}-chunk-{k}", pure=False)
            keys[fut.key] = k
            in_flight.add(fut)

        while todo and in_flight.count() < 2 * n_workers:
            submit(todo.pop(0))
        for fut in in_flight:
            k = keys.pop(fut.key)
            rows, seconds = fut.result()
            fut.release()
            yield k, rows, seconds
            if stop is not None and stop.is_set():
                todo.clear()
            if todo:
                submit(todo.pop(0))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class DaskExecutor:
    """Chunks computed as Dask tasks (``pip install 'jaxmoto[dask]'``; see the module docstring).

    Parameters
    ----------
    workers : int
        Worker processes of the LocalCluster started when no ``scheduler`` is given (listening
        on 127.0.0.1 only); with a scheduler the in-flight limit follows the cluster's size.
    scheduler : str, optional
        Address of a running scheduler to connect out to (``tcp://host:8786``).
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.workers, self.scheduler = workers, scheduler
        self._connection = None

    def __repr__(self):
        return f"DaskExecutor(workers={self.workers}, scheduler={self.scheduler!r})"

    def connect(self) -> None:
        """Connect to the scheduler (or start the LocalCluster) now; :func:`jaxmoto.run_survey` calls
        it before creating the output file, so that an unreachable scheduler leaves no file behind.
        The next :meth:`chunks` uses this connection and closes it."""
        if self._connection is None:
            self._connection = _client(self.workers, self.scheduler)

    def close(self) -> None:
        """Close a connection that :meth:`chunks` did not take over (the run failed before it)."""
        connection, self._connection = self._connection, None
        if connection is not None:
            client, cluster = connection
            client.close()
            if cluster is not None:
                cluster.close()

    def chunks(self, spec, pending, stop):
        """Yield ``(k, rows, seconds)`` for each pending chunk (:func:`dask_chunks`).

        Parameters
        ----------
        spec : jaxmoto.SurveySpec
            The survey.
        pending : list of int
            Chunk indices still to compute.
        stop : threading.Event
            When set, no further chunks are submitted; those in flight are handed over.
        """
        connection, self._connection = self._connection, None
        yield from dask_chunks(spec, pending, workers=self.workers, scheduler=self.scheduler, stop=stop,
                               connection=connection)  # fmt: skip
