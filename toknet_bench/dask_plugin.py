"""The Dask worker plugin of the ``dask`` executor (imported only when it runs: it imports
``distributed``)."""

from __future__ import annotations

from distributed import WorkerPlugin


class Preload(WorkerPlugin):
    """Pays in each Dask worker, once, what every forked child would pay again: the imports
    of a run (:func:`toknet_bench.execution.preload`), as the local pool does in its parent."""

    name = "toknet-bench-preload"

    def setup(self, worker) -> None:  # noqa: ARG002 - the WorkerPlugin interface
        from .execution import preload

        preload()
