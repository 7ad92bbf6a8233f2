"""The Dask worker plugin of the ``dask`` executor (imported only when it runs: it imports
``distributed``)."""

from __future__ import annotations

from collections.abc import Callable

from distributed import WorkerPlugin


class Preload(WorkerPlugin):
    """Pays in each Dask worker, once, what every forked child would pay again: the imports
    of a run (``load``: :func:`toknet_bench.run.execution.preload`, pickled by name), as the local
    pool does in its parent."""

    name = "toknet-bench-preload"

    def __init__(self, load: Callable[[], None]) -> None:
        self.load = load

    def setup(self, worker) -> None:  # noqa: ARG002 - the WorkerPlugin interface
        self.load()
