"""The suite wing: benchmark suites declared in TOML and expanded into runs.

:mod:`.load` (loading and checks), :mod:`.runs` (a run's configuration and its ``run_id``),
:mod:`.schema` (the suite file's pydantic schema and its JSON Schema).

Imports: ``problem``, ``solvers``, ``loop``, and ``results`` for the task tolerances.
"""
