"""Write measured blocks into one section of docs/RESULTS.md (the policy section unless told),
and only there.

`update_results(name, text)` replaces the block between `<!-- name:begin -->` and
`<!-- name:end -->` inside the section headed SECTION (or `section`; adding the block at the
section's end, in place of a "(pending)" placeholder, the first time). Other sections are never touched; a file
without the section is an error, not a silent append.

`python -m policy.report RUN_DIR ...` prints `seed_table`: the sweeps' results.json side by side
(one directory per seed), e.g. runs/policy/sweep runs/policy/sweep_seed1 runs/policy/sweep_seed2.
"""
from __future__ import annotations

import re
from pathlib import Path

SECTION = "## Policy (synthetic tasks, not CALVIN)"
RESULTS = Path(__file__).resolve().parent.parent / "docs" / "RESULTS.md"


def update_results(name: str, text: str, path: Path = RESULTS, section: str = SECTION) -> None:
    doc = Path(path).read_text()
    start = doc.find(section + "\n")
    if start < 0:
        raise ValueError(f"{path}: no section {section!r}")
    body_at = start + len(section) + 1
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


def seed_table(runs, names=None) -> str:
    """Markdown table, one row per policy and split, of the sweeps' results.json under `runs`
    (one directory per seed): success, RMSE frozen, path distance and inferences per seed,
    then their mean."""
    import json
    data = []
    for r in runs:
        doc = json.loads((Path(r) / "results.json").read_text())
        data.append((doc["config"]["seed"], {x["name"]: x for x in doc["results"]}))
    names = names or [n for n in data[0][1] if all(n in d for _, d in data)]
    seeds = ", ".join(str(s) for s, _ in data)
    out = [f"| policy | split | success (seeds {seeds}) | mean | RMSE frozen mm | path mm | "
           "inferences / episode |", "|---|---|---|---|---|---|---|"]
    for n in names:
        for split in ("seen", "unseen"):
            m = [d[n][split] for _, d in data]
            s = [x["success"] for x in m]
            def col(key, fmt):
                return " / ".join(format(x[key], fmt) for x in m)
            out.append(f"| {n} | {split} | {col('success', '.2f')} | {sum(s) / len(s):.2f} | "
                       f"{col('rmse_mm', '.1f')} | {col('path_mm', '.1f')} | "
                       f"{col('inferences', '.1f')} |")
    return "\n".join(out)


if __name__ == "__main__":
    import sys
    if len(sys.argv) < 2:
        raise SystemExit("usage: python -m policy.report RUN_DIR [RUN_DIR ...]  (sweeps' results.json)")
    print(seed_table(sys.argv[1:]))
