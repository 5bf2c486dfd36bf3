"""Every relative link and image in README.md and docs/*.md resolves: the file exists, and a
`#fragment` names a heading of it (GitHub's anchors). Reads the files only."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE_OR_INDENT = re.compile(r"^( {4}|\t|```)")


def prose(text: str) -> str:
    """The page without its code blocks (indented or fenced) and inline code."""
    kept, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            continue
        if not fenced and not FENCE_OR_INDENT.match(line):
            kept.append(re.sub(r"`[^`]*`", "", line))
    return "\n".join(kept)


def headings_unquoted(text: str) -> str:
    """The text with the backticks of its headings dropped: their words count for anchors."""
    return "\n".join(re.sub(r"`([^`]*)`", r"\1", line) if line.startswith("#") else line
                     for line in text.splitlines())


def broken(page: Path) -> list[str]:
    found = []
    for target in LINK.findall(prose(headings_unquoted(page.read_text()))):
        if re.match(r"[a-z]+:", target):
            continue                                    # http:, https:, mailto:
        path, _, fragment = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            found.append(f"{target}: no such file")
        elif fragment and file.suffix == ".md" and fragment not in heading_anchors(file):
            found.append(f"{target}: no heading #{fragment}")
    return found


def heading_anchors(page: Path) -> set[str]:
    """GitHub's anchor of each heading: lower case, punctuation dropped, spaces to dashes."""
    found = set()
    for line in prose(headings_unquoted(page.read_text())).splitlines():
        heading = re.match(r"#{1,6} (.*)", line)
        if heading:
            found.add(re.sub(r"[^\w\- ]", "", heading.group(1).strip().lower()).replace(" ", "-"))
    return found


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page):
    assert broken(page) == []


def test_a_broken_link_is_caught(tmp_path):
    (tmp_path / "there.md").write_text("# A heading, with `code`\n")
    page = tmp_path / "page.md"
    page.write_text("[ok](there.md) [ok](there.md#a-heading-with-code) ![gone](gone.png)\n"
                    "[bad](there.md#nowhere)\n\n    [in code](skipped.md)\n")
    assert broken(page) == ["gone.png: no such file", "there.md#nowhere: no heading #nowhere"]


def test_a_sudo_in_a_command_block_says_when_it_is_needed():
    """A reader who is root already (a container) needs no `sudo`: the paragraph before a
    block that uses it (the prose since the block before) says so."""
    for page in PAGES:
        prose, paragraph = [], ""
        for line in page.read_text().splitlines():
            if line.startswith("    "):
                paragraph = " ".join(prose) or paragraph
                prose = []
                if line.lstrip().startswith("sudo "):
                    assert "root" in paragraph, f"{page.name}: {line.strip()}"
            elif line.strip():
                prose.append(line)
