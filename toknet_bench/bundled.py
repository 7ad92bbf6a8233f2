"""Where the bundled suites (``problems/``) and solver profiles (``solvers/``) are.

Both folders live at the repository root and are shipped inside the package as
``toknet_bench.bundled_problems`` and ``toknet_bench.bundled_profiles`` (pyproject's
package-dir mapping): one source of truth for a checkout, an editable and a regular install.
"""

from __future__ import annotations

import importlib
from pathlib import Path


def bundled_dir(package: str, folder: str) -> Path:
    """The checkout's ``folder`` beside the package when there is one (a source checkout or a
    git worktree: its own files, even when another checkout is the editable install), else the
    installed data package ``package``'s folder."""
    local = Path(__file__).resolve().parent.parent / folder
    if (local / "__init__.py").is_file() or any(local.glob("*.toml")):
        return local
    try:
        for entry in importlib.import_module(package).__path__:  # namespace package paths
            if Path(entry).is_dir():
                return Path(entry)
    except ImportError:
        pass
    return local


def suites_dir() -> Path:
    """Folder of the bundled suites."""
    return bundled_dir("toknet_bench.bundled_problems", "problems")


def profiles_dir() -> Path:
    """Folder of the bundled solver profiles."""
    return bundled_dir("toknet_bench.bundled_profiles", "solvers")
