"""The Markdown tables of a docs section and the command marked above each, for the tests
that check docs tables against the commands that print them."""

from __future__ import annotations

import re


def marked_tables(lines: list[str], mark: re.Pattern) -> list[tuple[str | None, list[str]]]:
    """(marking command or None, table lines) of every table in ``lines``: the command is
    group 1 of ``mark`` matched on the line just above the table."""
    out, i = [], 0
    while i < len(lines):
        if not lines[i].startswith("|"):
            i += 1
            continue
        j = i
        while j < len(lines) and lines[j].startswith("|"):
            j += 1
        found = mark.match(lines[i - 1]) if i > 0 else None
        out.append((found.group(1) if found else None, lines[i:j]))
        i = j
    return out
