"""The documentation stays true to the code and stays a guide (issue 22).

- `docs/keys.md` holds exactly the table `dolfinx-pfem keys` prints: it fails when a key changes and the
  page is not regenerated (`dolfinx-pfem keys` under the page's heading).
- README.md is a user guide: at most 12 KB, no revision ids, no dates (the history is in CHANGELOG.md, the
  measurements in docs/).
- Every relative link in README.md and docs/**/*.md points to a file that exists.
"""

from __future__ import annotations

import pathlib
import re

from dolfinx_pfem.config import schema_markdown

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MAX_README_BYTES = 12_288

REVISION_ID = re.compile(r"(?<![0-9A-Za-z])[0-9a-f]{7,40}(?![0-9A-Za-z])")
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")
# Markdown links and images: [text](target) and ![alt](target); the target up to a space or ")".
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def _markdown_pages():
    return [README, *sorted((ROOT / "docs").rglob("*.md"))]


def test_keys_page_is_the_generated_table():
    table = schema_markdown()
    text = (ROOT / "docs" / "keys.md").read_text(encoding="utf-8")
    assert table in text, "docs/keys.md is stale: regenerate it with `dolfinx-pfem keys`"


def test_readme_is_short():
    size = len(README.read_bytes())
    assert size <= MAX_README_BYTES, f"README.md is {size} bytes, the limit is {MAX_README_BYTES}"


def test_readme_has_no_revision_ids_or_dates():
    text = README.read_text(encoding="utf-8")
    # A hex run with a digit and a letter is a revision id; a plain number (e.g. 1234567) is not.
    ids = [m for m in REVISION_ID.findall(text) if re.search(r"\d", m) and re.search(r"[a-f]", m)]
    assert not ids, f"revision ids in README.md: {ids}"
    assert not DATE.findall(text), f"dates in README.md: {DATE.findall(text)}"


def _relative_links(page: pathlib.Path):
    text = page.read_text(encoding="utf-8")
    # Code spans and blocks are not links.
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # an absolute URL (http:, mailto:) or an anchor on the same page
        yield target.split("#", 1)[0]


def test_relative_links_resolve():
    broken = []
    for page in _markdown_pages():
        for target in _relative_links(page):
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_link_checker_sees_links():
    """Guard the guard: the link pattern finds the links it is meant to check."""
    sample = "see [the keys](docs/keys.md), ![fig](docs/x.png \"t\") and [web](https://example.org) `[a](b)`"
    text = re.sub(r"`[^`\n]*`", "", sample)
    assert LINK.findall(text) == ["docs/keys.md", "docs/x.png", "https://example.org"]
