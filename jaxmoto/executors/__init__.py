"""Where a survey's chunks are computed: objects behind one interface, passed to
:func:`jaxmoto.run_survey` (``executor=``) rather than picked by a string.

An executor has one method, ``chunks(spec, pending, stop)``, that yields ``(k, rows, seconds)``
for each pending chunk in completion order and, once ``stop`` (a :class:`threading.Event`) is
set, starts no more but still hands over the chunks in flight, which the one writer then
writes.  :class:`LocalExecutor`: this process or a pool of spawned processes;
:class:`DaskExecutor`: a Dask cluster (imported on first use: Dask is an optional extra).
"""

from .local import LocalExecutor

__all__ = ["DaskExecutor", "LocalExecutor"]


def __getattr__(name):
    if name == "DaskExecutor":
        from .dask import DaskExecutor

        return DaskExecutor
    raise AttributeError(f"module 'jaxmoto.executors' has no attribute {name!r}")
