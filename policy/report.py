"""Write measured blocks into the policy section of docs/RESULTS.md, and only there.

`update_results(name, text)` replaces the block between `<!-- name:begin -->` and
`<!-- name:end -->` inside the section headed SECTION (adding the block at the section's end,
in place of a "(pending)" placeholder, the first time). Other sections are never touched; a file
without the section is an error, not a silent append.
"""
from __future__ import annotations

import re
from pathlib import Path

SECTION = "## Policy (synthetic tasks, not CALVIN)"
RESULTS = Path(__file__).resolve().parent.parent / "docs" / "RESULTS.md"


def update_results(name: str, text: str, path: Path = RESULTS) -> None:
    doc = Path(path).read_text()
    start = doc.find(SECTION + "\n")
    if start < 0:
        raise ValueError(f"{path}: no section {SECTION!r}")
    body_at = start + len(SECTION) + 1
    nxt = re.search(r"^## ", doc[body_at:], flags=re.M)
    end = body_at + nxt.start() if nxt else len(doc)
    body = doc[body_at:end]
    begin, stop = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    block = f"{begin}\n{text.strip()}\n{stop}\n"
    if begin in body and stop in body:
        i, j = body.index(begin), body.index(stop) + len(stop)
        body = body[:i] + block.rstrip("\n") + body[j:]
    else:
        body = body.replace("(pending)\n", "", 1).rstrip("\n")
        body = (body + "\n\n" if body.strip() else "\n") + block
    if not body.endswith("\n\n"):
        body = body.rstrip("\n") + "\n\n"
    Path(path).write_text(doc[:body_at] + body + doc[end:])
