"""The documentation describes the project, not its making, and its links lead somewhere.

Every tracked file (``git ls-files``) is read as text, so these checks cover code comments,
docstrings, configs and docs alike. The patterns are assembled from pieces so that this file
does not match them itself.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from tests.conftest import ROOT

# A development log's markers: "<session> 12", "<issue> #7", and the plurals.
_WORDS = "|".join(("sess" + "ion", "iss" + "ue"))
HISTORY = re.compile(rf"\b(?:{_WORDS})s?(?:\s+#?|#)\d", re.IGNORECASE)
# Something that names a path above the checkout (a sibling directory of notes, say).
OUTSIDE = re.compile(r"\.\./" + "sha" + "red")
# [text](target) or [text](target "title"); code spans and fenced blocks are removed first.
LINK = re.compile(r"\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"`[^`\n]*`")


def tracked() -> list[str]:
    """Paths of the tracked files, relative to the checkout."""
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    return [p for p in out.stdout.decode().split("\0") if p]


def text_of(path: str, root: Path = ROOT) -> str | None:
    """The file's text, or ``None`` for a binary file (or one gone from the work tree)."""
    try:
        data = (root / path).read_bytes()
    except FileNotFoundError:
        return None
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def markdown_pages(files: list[str]) -> list[str]:
    """README.md and every Markdown page under docs/ and configs/."""
    return [p for p in files if p.endswith(".md")
            and (p == "README.md" or p.startswith(("docs/", "configs/")))]


def links(text: str) -> list[str]:
    """Link targets of a Markdown page, outside code blocks and code spans."""
    prose = CODE_SPAN.sub("", FENCE.sub("", text))
    return LINK.findall(prose)


def broken_links(page: str, files: set[str], root: Path = ROOT) -> list[str]:
    """Relative links of ``page`` (under ``root``) that resolve to no file or directory of
    ``files``."""
    dirs = {str(Path(f).parent) for f in files}
    dirs |= {str(parent) for f in files for parent in Path(f).parents}
    text = text_of(page, root) or ""
    bad = []
    for target in links(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE) or target.startswith("#"):
            continue  # http(s), mailto and the like; an anchor on the same page
        path = target.split("#", 1)[0]
        resolved = (root / page).parent / path
        try:
            rel = resolved.resolve().relative_to(root.resolve())
        except ValueError:
            bad.append(f"{target} (outside the repository)")
            continue
        if str(rel) not in files and str(rel) not in dirs:
            bad.append(target)
    return bad


def test_no_tracked_file_tells_the_development_history():
    hits = []
    for path in tracked():
        text = text_of(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if HISTORY.search(line) or OUTSIDE.search(line):
                hits.append(f"{path}:{n}: {line.strip()[:120]}")
    assert not hits, "history or outside paths in tracked files:\n" + "\n".join(hits)


def test_relative_markdown_links_resolve_to_tracked_files():
    files = set(tracked())
    pages = markdown_pages(sorted(files))
    assert "README.md" in pages and "docs/design.md" in pages
    bad = {page: broken for page in pages if (broken := broken_links(page, files))}
    assert not bad, f"links to nothing tracked: {bad}"


@pytest.mark.parametrize("text, found", [
    ("see [the design](docs/design.md#2-mathematics)", ["docs/design.md#2-mathematics"]),
    ('[a](b.md "title") and [c](<d e.md>)', ["b.md"]),
    ("`[not](a-link.md)` and\n```\n[nor](this.md)\n```\n[but](this.md)", ["this.md"]),
])
def test_links_are_read_outside_code(text, found):
    assert links(text) == found


def test_the_checks_catch_what_they_are_for(tmp_path):
    # The history pattern on phrases it must and must not catch.
    word_s, word_i = "Sess" + "ion", "iss" + "ue"
    for caught in (f"{word_s} 12: the figures", f"as {word_i} #7 asks", f"{word_i}s 10 and 11"):
        assert HISTORY.search(caught), caught
    for fine in ("a Zenoh session opens", "sessions of one router", "an issue with clocks"):
        assert not HISTORY.search(fine), fine
    # A link to a file nobody tracks is reported; a tracked one, a directory and a URL are not.
    page = "docs/page.md"
    (tmp_path / "docs").mkdir()
    (tmp_path / page).write_text("[ok](design.md) [dir](../docs) [web](https://zenoh.io) "
                                 "[up](../../elsewhere.md) [gone](nowhere.md#x)")
    files = {"README.md", "docs/design.md", page}
    assert broken_links(page, files, tmp_path) == ["../../elsewhere.md (outside the repository)",
                                                   "nowhere.md#x"]
