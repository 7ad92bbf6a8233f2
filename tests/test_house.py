"""The house's wings: imports run one way between them (docs/design.md, "The wings").

Every import inside ``toknet_bench`` is read from the source (``ast``, nothing imported), each
module is given its wing (its subpackage, or ``base`` for errors, columns and bundled at the
top), and every import from one wing to another must run down :data:`WING_LAYERS`, with
``results`` and ``report`` reading only results. Also: no two modules share a name, at most
six modules sit directly in ``toknet_bench/``.
"""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "toknet_bench"

#: The wings from the ground up: a wing may import only wings on a lower layer (and itself).
WING_LAYERS: tuple[tuple[str, ...], ...] = (
    ("base",),                   # errors, columns, bundled
    ("problem",),
    ("reference",),
    ("solvers", "networks"),
    ("loop",),
    ("results",),
    ("report",),
    ("suite",),
    ("run",),
    ("cli",),                    # cli, the public API (__init__) and __main__
)
#: Wings that read results only: they may import nothing but these.
READS_RESULTS_ONLY = {"results": {"base", "results"}, "report": {"base", "results", "report"}}
BASE = {"errors", "columns", "bundled"}
TOP = {"cli", "__main__", ""}


def _module_name(path: Path) -> tuple[str, bool]:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    is_pkg = parts[-1] == "__init__"
    return ".".join(parts[:-1] if is_pkg else parts), is_pkg


def wing_of(module: str) -> str:
    """The wing of a module ``toknet_bench.X[.Y...]``."""
    parts = module.split(".")[1:]
    if not parts or parts[0] in TOP:
        return "cli"
    if parts[0] in BASE:
        return "base"
    return parts[0]


def imports() -> list[tuple[str, str]]:
    """Every (importer, imported) pair of package modules, read from the source."""
    modules = {_module_name(p)[0] for p in PKG.rglob("*.py")}
    pairs = []
    for path in PKG.rglob("*.py"):
        name, is_pkg = _module_name(path)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                targets = [target, *(f"{target}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            pairs += [(name, t) for t in targets if t in modules and t != name]
    return pairs


def layer(wing: str) -> int:
    return next(i for i, ws in enumerate(WING_LAYERS) if wing in ws)


def test_every_wing_has_a_layer_and_a_docstring():
    wings = {wing_of(_module_name(p)[0]) for p in PKG.rglob("*.py")}
    assert wings <= {w for ws in WING_LAYERS for w in ws}
    for w in wings - {"base", "cli"}:
        doc = ast.get_docstring(ast.parse((PKG / w / "__init__.py").read_text()))
        assert doc and "Imports:" in doc, f"{w}/__init__.py says what it owns and imports"


def test_imports_run_down_the_wings():
    up = [(a, b) for a, b in imports()
          if wing_of(a) != wing_of(b) and layer(wing_of(b)) >= layer(wing_of(a))]
    assert not up, f"imports that run up or across a layer: {up}"


@pytest.mark.parametrize("wing", sorted(READS_RESULTS_ONLY))
def test_results_and_report_read_only_results(wing):
    bad = [(a, b) for a, b in imports()
           if wing_of(a) == wing and wing_of(b) not in READS_RESULTS_ONLY[wing]]
    assert not bad


def test_no_two_modules_share_a_name_and_few_sit_at_the_top():
    names = Counter(p.stem for p in PKG.rglob("*.py") if p.stem != "__init__")
    assert [n for n, c in names.items() if c > 1] == []
    top = [p.name for p in PKG.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
    assert len(top) <= 6, top
