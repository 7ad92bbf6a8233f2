"""The results wing: what a results folder holds and what is judged from it.

:mod:`.store` (records written atomically, tables rebuilt from them), :mod:`.provenance` (what
produced a result), :mod:`.judge` (the task's judgement), :mod:`.stats` (aggregates, the
time-accuracy front), :mod:`.breakdown` (breakdown points of swept runs),
:mod:`.perf_profiles` (Dolan–Moré performance profiles) and :mod:`.scaling` (times against
the robot's size, power-law fits).

Imports: ``errors`` and ``columns`` only: it reads results, nothing else.
"""
