"""Deprecated: the Dask executor moved to :mod:`jaxmoto.executors.dask`.

Kept so that running clusters started with ``dask worker ... --preload jaxmoto.distributed``
keep working; use ``--preload jaxmoto.executors.dask``.
"""

import warnings

from .executors.dask import JaxWorker, dask_chunks, dask_setup

__all__ = ["JaxWorker", "dask_chunks", "dask_setup"]

warnings.warn("jaxmoto.distributed moved to jaxmoto.executors.dask", DeprecationWarning, stacklevel=2)
