"""The run wing: suites executed into results folders.

:mod:`.runner` (``run_suite``), :mod:`.execution` (a run or snapshot task, in-process, in a
forked worker, on a local pool or on Dask), :mod:`.dask_plugin`, :mod:`.snapshots` (the
open-loop instances), :mod:`.stamp` (versions and the machine speed figure), :mod:`.tune`
(settings search) and :mod:`.perf` (this library's own speed figures).

Imports: every wing below it.
"""
