"""Every relative link in README.md, CHANGELOG.md and docs/*.md lands: its file exists and its
anchor is a heading of that file, by GitHub's anchor rule (docs/design.md: the reader map)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\(([^()\s]+)\)")


def prose(text: str) -> str:
    """The text without fenced code blocks and inline code (no links are read there)."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)
    return re.sub(r"`[^`\n]*`", "", text)


def github_anchor(heading: str) -> str:
    """GitHub's anchor of a heading: its text as rendered (links by their text, no markup),
    lower-cased, every character but letters, digits, '_', '-' and spaces dropped, spaces → '-'."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip())
    text = re.sub(r"[\\`*]", "", text).lower()
    text = "".join(c for c in text if c.isalnum() or c in "_- ")
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """The anchors of a Markdown file's headings (a repeated one gets GitHub's -1, -2, …)."""
    seen: dict[str, int] = {}
    out = set()
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.M | re.S)
    for m in re.finditer(r"^#{1,6} +(.+?) *#* *$", text, re.M):
        a = github_anchor(m.group(1))
        n = seen.get(a, 0)
        seen[a] = n + 1
        out.add(a if n == 0 else f"{a}-{n}")
    return out


def links(path: Path) -> list[tuple[str, str]]:
    """The relative links of a page as (file part, anchor); web links are left out."""
    out = []
    for m in LINK.finditer(prose(path.read_text())):
        target = m.group(2)
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        out.append((file, anchor))
    return out


def test_github_anchor_rule_on_known_headings():
    """The rule on headings whose anchors GitHub shows (punctuation, §, markup, unicode)."""
    assert github_anchor("§1 The problem and the exact reference k\\*") == (
        "1-the-problem-and-the-exact-reference-k")
    assert github_anchor("The networks' loops") == "the-networks-loops"
    assert github_anchor("`toknet-bench run` (`--jobs`)") == "toknet-bench-run---jobs"
    assert github_anchor("[[paths]]") == "paths"
    assert github_anchor("Plan, then track: toppra-track") == "plan-then-track-toppra-track"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_land(page):
    bad = []
    for file, anchor in links(page):
        target = (page.parent / file).resolve() if file else page
        if not target.exists():
            bad.append(f"{file}: no such file")
        elif anchor and target.suffix == ".md" and anchor not in anchors(target):
            bad.append(f"{file}#{anchor}: no heading of {target.name} has that anchor")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


def test_readme_links_into_design_have_anchors():
    """design.md is long: a README link into it names its section (but where the link names
    the page itself, as the reader map does: `[docs/design.md](docs/design.md)`)."""
    text = prose((ROOT / "README.md").read_text())
    bare = [m.group(1) for m in LINK.finditer(text)
            if m.group(2) == "docs/design.md" and m.group(1) != "docs/design.md"]
    assert not bare, f"README links into docs/design.md without an anchor: {bare}"


DESIGN_MAX_LINES = 800  # issue 31: design.md stays readable; details go to reference/validation


def test_design_is_short_and_has_contents_of_its_sections():
    """docs/design.md has at most 800 lines and opens with a table of contents: one list entry
    per ## heading, in order, each entry's first link that heading's anchor; every other link of
    the contents lands on a heading of the page."""
    path = ROOT / "docs" / "design.md"
    text = path.read_text()
    assert len(text.splitlines()) <= DESIGN_MAX_LINES, f"design.md: {len(text.splitlines())} lines"
    toc = re.search(r"^\*\*Contents\*\*\n((?:- .*\n)+)", text, re.M)
    assert toc, "design.md has no '**Contents**' list"
    body = re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)
    sections = [github_anchor(h) for h in re.findall(r"^## +(.+?) *$", body, re.M)]
    entries = [LINK.search(line) for line in toc.group(1).splitlines()]
    firsts = [m.group(2).removeprefix("#") if m else None for m in entries]
    assert firsts == sections, f"contents {firsts} against ## headings {sections}"
    targets = [m.group(2) for m in LINK.finditer(toc.group(1))]
    assert all(t.startswith("#") and t[1:] in anchors(path) for t in targets), targets
