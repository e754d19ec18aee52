"""docs/benchmarks.md sections written by the bench scripts' --write-docs."""
from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"


def _section(title: str):
    return re.compile(rf"^## {re.escape(title)}\n.*?(?=^## |\Z)", re.S | re.M)


def write_section(title: str, text: str, after: str | None = None) -> None:
    """Replaces the section `## title` with text; a new one goes after the section
    `## after` if there is one, else at the end."""
    doc = DOC.read_text() if DOC.exists() else "# Benchmarks\n"
    section = f"## {title}\n\n" + text
    pat = _section(title)
    if pat.search(doc):
        doc = pat.sub(lambda _: section + "\n", doc, count=1)
    else:
        m = _section(after).search(doc) if after else None
        at = m.end() if m else len(doc)
        doc = doc[:at].rstrip("\n") + "\n\n" + section + "\n" + doc[at:]
    DOC.write_text(doc)
