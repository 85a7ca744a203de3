"""Writing measured figures into docs/RESULTS.md: each script owns one `## ` section of it."""
from __future__ import annotations

import re
from pathlib import Path

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "RESULTS.md"


def write_section(heading: str, body: str, path: Path = RESULTS) -> None:
    """Replace the body under the line `## {heading}` (up to the next `## `), or append it."""
    text = path.read_text() if path.exists() else "# Measured results\n"
    pattern = re.compile(rf"^## {re.escape(heading)}\n.*?(?=^## |\Z)", re.S | re.M)
    block = f"## {heading}\n\n{body.strip()}\n\n"
    text = pattern.sub(lambda _: block, text, count=1) if pattern.search(text) else \
        text.rstrip() + "\n\n" + block
    path.write_text(text)
