"""Where the bundled suites (``problems/``) and solver profiles (``solvers/``) are.

Both folders live at the repository root and are shipped inside the package as
``toknet_bench.bundled_problems`` and ``toknet_bench.bundled_profiles`` (pyproject's
package-dir mapping): one source of truth for a checkout, an editable and a regular install.
"""

from __future__ import annotations

import importlib
from pathlib import Path


def bundled_dir(package: str, folder: str) -> Path:
    """The installed data package ``package``'s folder, else the checkout's ``folder``."""
    try:
        for entry in importlib.import_module(package).__path__:  # namespace package paths
            if Path(entry).is_dir():
                return Path(entry)
    except ImportError:
        pass
    return Path(__file__).resolve().parent.parent / folder


def suites_dir() -> Path:
    """Folder of the bundled suites."""
    return bundled_dir("toknet_bench.bundled_problems", "problems")


def profiles_dir() -> Path:
    """Folder of the bundled solver profiles."""
    return bundled_dir("toknet_bench.bundled_profiles", "solvers")
