"""Every results table in README.md, docs/results.md and the shipped model card is what
``l2o report`` prints from the committed ``results/`` files: no hand-typed figure.

A table is marked by the report command that prints it, on the line above it::

    <!-- l2o report compare results/cartpole/l2o_pretrained -->
    | # samples | ... |

The test reruns each command with ``--out`` naming a temporary file and compares the
Markdown table it writes with the block, line for line.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from l2o.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = (
    "README.md",
    "docs/results.md",
    "docs/efficiency.md",
    *sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("l2o/pretrained/*/README.md")),
)
MARK = re.compile(r"^<!-- (l2o report .+?) -->$")


def tables(text: str) -> list[tuple[str | None, list[str]]]:
    """``(command or None, table lines)`` of every Markdown table in ``text``; the command
    is the marker on the line above the table (blank lines between allowed)."""
    out, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        if lines[i].startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            k = i - 1
            while k >= 0 and not lines[k].strip():
                k -= 1
            mark = MARK.match(lines[k]) if k >= 0 else None
            out.append((mark.group(1) if mark else None, lines[i:j]))
            i = j
        else:
            i += 1
    return out


def _figures(table: list[str]) -> bool:
    """Whether a table reports measured figures (a success or time column)."""
    return bool(re.search(r"success|ms/step|McNemar", table[0]))


def _blocks():
    for page in PAGES:
        for command, table in tables((ROOT / page).read_text()):
            if command is not None:
                yield pytest.param(command, table, id=f"{page}: {command}")


def test_every_figure_table_is_marked_by_its_report_command():
    for page in PAGES:
        found = tables((ROOT / page).read_text())
        unmarked = [t[0] for c, t in found if c is None and _figures(t)]
        assert not unmarked, f"{page}: tables without an l2o report marker: {unmarked}"
        marked = [c for c, _ in found if c is not None]
        assert marked, page
        for command in marked:
            args = shlex.split(command)[3:]
            if "--out" in args:
                out = args.index("--out")
                assert args[out + 1].startswith("runs/"), command  # never into results/
                del args[out : out + 2]
            inputs = [a for a in args if not a.startswith("-") and "/" in a]
            assert inputs and all(a.startswith("results/") for a in inputs), command


def test_the_cartpole_headline_is_the_shipped_learner(capsys):
    readme = (ROOT / "README.md").read_text()
    assert "<!-- l2o report compare results/cartpole/l2o_pretrained" in readme


@pytest.mark.parametrize(("command", "block"), list(_blocks()))
def test_each_marked_table_is_what_its_command_writes(command, block, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    args = shlex.split(command)[1:]
    out = tmp_path / "table.md"
    if "--out" in args:
        args[args.index("--out") + 1] = str(out)
    else:  # its Markdown (``table`` prints a plain-text table and writes Markdown to --out)
        args += ["--out", str(out)]
    assert main(args) == 0, command
    written = [t for _, t in tables(out.read_text())]
    assert written, f"{command} wrote no table"
    assert block == written[0]
