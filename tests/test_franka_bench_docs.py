"""The Franka CPU tables of docs/benchmarks.md are what ``l2o bench franka --table`` prints
from the committed results files: no hand-typed figure.

A table is marked by the command that prints it, on the line above it::

    <!-- l2o bench franka --table results/bench/franka_cpu_b1.json -->
    | B | N | ... |
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from doc_tables import marked_tables

from l2o.bench.franka_table import read
from l2o.cli import main
from l2o.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
MARK = re.compile(r"^<!-- (l2o bench franka --table \S+) -->$")


def _section() -> list[str]:
    """The lines of the Franka section's CPU part and its profile."""
    lines = (ROOT / "docs" / "benchmarks.md").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("## Franka"))
    start = next(i for i in range(start, len(lines)) if lines[i] == "### CPU")
    end = next(i for i in range(start, len(lines)) if lines[i].startswith("The rest of this"))
    return lines[start:end]


def _tables() -> list[tuple[str | None, list[str]]]:
    """(marking command or None, table lines) of every table in the that part."""
    return marked_tables(_section(), MARK)


def test_every_franka_cpu_table_is_marked_and_reads_a_committed_file():
    found = _tables()
    assert found and [c for c, _ in found if c is None] == []
    for command, _ in found:
        path = ROOT / shlex.split(command)[-1]
        assert read(path)["device"] == "cpu", path


@pytest.mark.parametrize(("command", "block"), [t for t in _tables() if t[0] is not None])
def test_each_franka_table_is_what_its_command_prints(command, block, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(shlex.split(command)[1:]) == 0
    assert capsys.readouterr().out.splitlines() == block


def test_table_of_a_file_that_is_no_franka_benchmark_is_one_line(tmp_path):
    path = tmp_path / "other.json"
    path.write_text('{"benchmark": "cartpole", "rows": []}')
    with pytest.raises(ConfigError, match="holds no franka benchmark results"):
        read(path)
