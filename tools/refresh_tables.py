"""Rewrite every marked results table of the given Markdown pages from ``results/``.

A table marked ``<!-- l2o report ... -->`` on the line above it (as
``tests/test_results_docs.py`` reads them) is replaced by what that command writes with
``--out``, one marked ``<!-- l2o bench franka|cartpole --table FILE -->`` (as the bench
docs tests read them) by what it prints; a marker followed by a placeholder line (any line
not starting with ``|``) gets the table in its place. Other text is left alone.

Usage: ``python tools/refresh_tables.py README.md docs/results.md ...``
"""

from __future__ import annotations

import re
import shlex
import sys
import tempfile
from pathlib import Path

MARK = re.compile(r"^<!-- (l2o report .+?|l2o bench (?:franka|cartpole) --table \S+) -->$")


def table_of(command: str) -> list[str]:
    """The lines of the first Markdown table that ``command`` writes to ``--out`` (a bench
    ``--table`` command: the table it prints)."""
    import contextlib
    import io

    from l2o.cli import main

    args = shlex.split(command)[1:]
    if args[0] == "bench":  # ``--table`` prints its table
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            if main(args) != 0:
                raise SystemExit(f"failed: {command}")
        return printed.getvalue().splitlines()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "table.md"
        if main([*args, "--out", str(out)]) != 0:
            raise SystemExit(f"failed: {command}")
        lines = out.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]  # the first table, as tests/test_results_docs.py compares


def refresh(text: str) -> str:
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        out.append(lines[i])
        mark = MARK.match(lines[i])
        i += 1
        if not mark:
            continue
        while i < len(lines) and not lines[i].strip():
            out.append(lines[i])
            i += 1
        if i < len(lines) and lines[i].startswith("|"):
            while i < len(lines) and lines[i].startswith("|"):
                i += 1
        else:
            i += 1  # the placeholder line
        out.extend(table_of(mark.group(1)))
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    for page in sys.argv[1:]:
        path = Path(page)
        path.write_text(refresh(path.read_text()))
        print(f"refreshed {page}")
