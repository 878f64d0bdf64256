"""The Cartpole tables of docs/benchmarks.md are what ``l2o bench cartpole --table`` prints
from the committed results files: no hand-typed figure.

A table is marked by the command that prints it, on the line above it::

    <!-- l2o bench cartpole --table results/bench/cartpole_cpu.json -->
    | B | N | ... |
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
from doc_tables import marked_tables

from l2o.bench.cartpole import markdown_table
from l2o.cli import main

ROOT = Path(__file__).resolve().parents[1]
MARK = re.compile(r"^<!-- (l2o bench cartpole --table \S+) -->$")


def _section() -> list[str]:
    lines = (ROOT / "docs" / "benchmarks.md").read_text().splitlines()
    start = lines.index("## Cartpole (`l2o bench cartpole`)")
    end = next(i for i in range(start + 1, len(lines)) if lines[i].startswith("## "))
    return lines[start:end]


def _tables() -> list[tuple[str | None, list[str]]]:
    """(marking command or None, table lines) of every table in the Cartpole section."""
    return marked_tables(_section(), MARK)


def test_every_cartpole_table_is_marked_and_reads_a_committed_file():
    found = _tables()
    assert [c for c, _ in found if c is None] == []
    files = sorted(shlex.split(c)[-1] for c, _ in found)
    committed = sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("results/bench/cartpole*.json"))
    assert files == committed and "results/bench/cartpole_cpu.json" in files
    for f in files:
        assert json.loads((ROOT / f).read_text())["benchmark"] == "cartpole"


@pytest.mark.parametrize(("command", "block"), [t for t in _tables() if t[0] is not None])
def test_each_cartpole_table_is_what_its_command_prints(command, block, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(shlex.split(command)[1:]) == 0
    assert capsys.readouterr().out.splitlines() == block


def test_table_of_a_record_by_hand():
    """Columns, formats and the bold mark where l2o is the slower, on a made-up record."""
    row = {"B": 2, "N": 8, "l2o_warp_ms": 0.5, "l2o_warp_cpu_ms": 0.25, "pytorch_mppi_ms": 20.0,
           "pytorch_mppi_cpu_ms": 10.0, "pytorch_mppi_compiled_ms": None,
           "pytorch_mppi_compiled_cpu_ms": None}  # fmt: skip
    slow = {**row, "N": 1024, "l2o_warp_ms": 150.0, "l2o_warp_cpu_ms": 120.0}
    assert markdown_table({"rows": [row, slow]}).splitlines() == [
        "| B | N | l2o wall ms | l2o CPU ms | MPPI_Batched wall ms | MPPI_Batched CPU ms "
        "| MPPI_Batched / l2o (CPU) |",
        "|---|---|---|---|---|---|---|",
        "| 2 | 8 | 0.500 | 0.250 | 20.00 | 10.00 | 40.00x |",
        "| 2 | 1024 | 150.0 | 120.0 | 20.00 | 10.00 | **0.08x** |",
    ]


def test_table_with_the_scalar_kernel_column():
    row = {"B": 1, "N": 64, "l2o_warp_ms": 0.8, "l2o_warp_cpu_ms": 0.8, "l2o_warp_scalar_ms": 2.0,
           "l2o_warp_scalar_cpu_ms": 2.0, "pytorch_mppi_ms": None, "pytorch_mppi_cpu_ms": None,
           "pytorch_mppi_compiled_ms": None, "pytorch_mppi_compiled_cpu_ms": None}  # fmt: skip
    assert markdown_table({"rows": [row]}).splitlines()[::2] == [
        "| B | N | l2o wall ms | l2o CPU ms | l2o scalar wall ms | l2o scalar CPU ms "
        "| l2o scalar / l2o (CPU) |",
        "| 1 | 64 | 0.800 | 0.800 | 2.00 | 2.00 | 2.50x |",
    ]


def test_table_of_a_missing_or_foreign_file_is_a_config_error(tmp_path, capsys):
    other = tmp_path / "franka.json"
    other.write_text(json.dumps({"benchmark": "franka", "rows": []}))
    for path in (tmp_path / "none.json", other):
        assert main(["bench", "cartpole", "--table", str(path)]) == 2
        err = capsys.readouterr().err
        assert "--table" in err and str(path) in err and "Traceback" not in err
