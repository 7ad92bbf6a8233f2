"""docs/reference.md is generated from the code and kept current: every result column, every
suite key and every command and flag, each checked against a source other than the generator
(the column table, the pydantic models' fields, argparse's own ``--help``)."""

from __future__ import annotations

import os
import re
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from toknet_bench.cli import REFERENCE_COMMAND, build_parser, main, reference_markdown
from toknet_bench.columns import BREAKDOWN_COLUMNS, COLUMNS, PROFILE_COLUMNS
from toknet_bench.suite.schema import SuiteFile

REFERENCE = Path(__file__).resolve().parent.parent / "docs" / "reference.md"


@pytest.fixture(scope="module")
def text() -> str:
    return reference_markdown()


def section(text: str, heading: str) -> str:
    """The lines under ``heading`` up to the next heading of the same or a higher level."""
    level = heading.split(" ", 1)[0]
    body = text.split(f"\n{heading}\n", 1)[1]
    stop = re.search(rf"^#{{1,{len(level)}}} ", body, re.M)
    return body[: stop.start()] if stop else body


def rows(part: str) -> dict[str, list[str]]:
    """A section's table rows by their first cell's `name`."""
    out = {}
    for line in part.splitlines():
        m = re.match(r"\| `([^`]+)` \|(.*)\|$", line)
        if m:
            out[m.group(1)] = [c.strip() for c in m.group(2).split(" | ")]
    return out


def test_reference_is_current(text):
    """docs/reference.md is what the code generates today."""
    stored = REFERENCE.read_text() if REFERENCE.exists() else ""
    if stored != text:
        old, new = stored.splitlines(), text.splitlines()
        i = next((i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b),
                 min(len(old), len(new)))
        pytest.fail(f"docs/reference.md is stale (first difference at line {i + 1}): "
                    f"regenerate it with `{REFERENCE_COMMAND}`")


def test_every_column_is_in_its_tables(text):
    """Each column of the column table is a row of each file it belongs to, with its unit
    and meaning; breakdown.csv's and performance_profiles.csv's too."""
    runs, snaps = rows(section(text, "### runs.csv")), rows(section(text, "### snapshots.csv"))
    for c in COLUMNS:
        for table, got in (("runs", runs), ("snapshots", snaps)):
            assert (c.name in got) == c.in_table(table), (c.name, table)
            if c.in_table(table):
                meaning = " ".join(c.meaning.replace("|", "\\|").split())
                assert got[c.name][0] == c.unit and got[c.name][-1] == meaning, c.name
    breakdown = rows(section(text, "### breakdown.csv"))
    assert list(breakdown) == [name for name, _, _ in BREAKDOWN_COLUMNS]
    profiles = rows(section(text, "### performance_profiles.csv"))
    assert list(profiles) == [name for name, _, _ in PROFILE_COLUMNS]


def _models(annotation: object) -> list[type[BaseModel]]:
    """The pydantic models inside a field's annotation (unions, lists, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


def _is_list(annotation: object) -> bool:
    return typing.get_origin(annotation) is list or any(
        _is_list(a) for a in typing.get_args(annotation))


def suite_keys(model: type[BaseModel] = SuiteFile, prefix: str = "") -> set[str]:
    """Every key path of a suite file, from the pydantic models' own fields."""
    keys = set()
    for name, field in model.model_fields.items():
        keys.add(prefix + name)
        for sub in _models(field.annotation):
            inner = f"{prefix}{name}[]." if _is_list(field.annotation) else f"{prefix}{name}."
            keys |= suite_keys(sub, inner)
    return keys


def test_every_suite_key_is_described_with_its_unit(text):
    """Each key of the suite models is a row with a description; a key taking numbers
    states its unit in brackets ([-] when it has none)."""
    part = section(text, "## Suite files")
    got: dict[str, list[list[str]]] = {}
    for line in part.splitlines():
        m = re.match(r"\| `([^`]+)` \|(.*)\|$", line)
        if m:
            got.setdefault(m.group(1), []).append([c.strip() for c in m.group(2).split(" | ")])
    expected = suite_keys()
    assert len(expected) > 60 and set(got) == expected
    for key, entries in got.items():
        for kind, _default, description in entries:
            assert description, f"suite key {key} has no description"
            if "number" in kind:
                assert re.search(r"\[[^\]]+\]", description), f"{key}: no unit in {description!r}"


def _help(args: list[str], capsys) -> str:
    with pytest.raises(SystemExit):
        build_parser().parse_args(args)
    return capsys.readouterr().out


def test_every_command_and_flag_is_listed(text, capsys):
    """The commands argparse's ``--help`` lists, each with the flags its own ``--help``
    shows, each flag with a meaning."""
    top = _help(["--help"], capsys)
    listing = top.split("COMMAND\n", 1)[1].split("\noptions:", 1)[0]
    commands = re.findall(r"^    ([a-z][a-z-]*)", listing, re.M)
    assert len(commands) >= 10 and "reference" in commands
    cli = section(text, "## Command line")
    for command in commands:
        part = section(cli, f"### {command}")
        listed = rows(part)
        own = _help([command, "--help"], capsys)
        shown = {o for line in own.splitlines() if line.startswith("  -")
                 for o in re.findall(r"(?:^|, )(--?[a-z][a-z-]*)",
                                     re.split(r"\s{2,}", line.strip())[0])}
        assert shown, command
        assert shown - {"-h", "--help", "--debug"} <= {o for r in part.splitlines()
                                                      for o in re.findall(r"`(--?[a-z-]+)`", r)}
        positionals = own.split("positional arguments:\n", 1)[1].split("\n\n")[0] \
            if "positional arguments:" in own else ""
        assert set(re.findall(r"^  ([a-z]\w*)", positionals, re.M)) <= set(listed), command
        assert all(cells[-1] for cells in listed.values()), command


def test_reference_does_not_depend_on_the_machine(text, monkeypatch):
    """Another CPU count (the --jobs default) and terminal width give the same page."""
    monkeypatch.setattr(os, "cpu_count", lambda: 97)
    monkeypatch.setenv("COLUMNS", "37")
    assert reference_markdown() == text


def test_reference_command_writes_the_page(tmp_path, text):
    out = tmp_path / "reference.md"
    assert main(["reference", "-o", str(out)]) == 0
    assert out.read_text() == text
