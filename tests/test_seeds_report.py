"""``l2o report seeds``: several training seeds against one baseline, on hand-counted episodes."""

from __future__ import annotations

import json

import pytest
from eval_rows import eval_row

from l2o.cli import main
from l2o.config import ConfigError
from l2o.eval.seeds import seed_table
from l2o.eval.significance import mcnemar_exact

T, F = True, False


_row = eval_row


def _write(folder, rows, seed=7):
    folder.mkdir()
    res = {
        "task_version": "toy-v0",
        "split": "test",
        "seed": seed,
        "command": f"l2o eval toy --out {folder.name}",
        "machine": "test machine",
        "date": "2026-12-14 00:00 UTC",
        "rows": rows,
    }
    (folder / "eval.json").write_text(json.dumps(res))
    return str(folder)


@pytest.fixture
def evals(tmp_path):
    """Baseline at N = 8 (6 episodes) and N = 4 (4 episodes, another file); three seeds."""
    base8 = _write(tmp_path / "b8", [_row("mppi", 8, [T, F, F, T, F, F])])
    # The N = 4 baseline file also holds an l2o row, which must not count as a seed.
    base4 = _write(tmp_path / "b4", [_row("mppi", 4, [T, F, F, F]), _row("l2o", 4, [T] * 4)])
    # Seed a: N = 8 solves {0, 1, 2} (a only {1, 2}, mppi only {3}); N = 4 solves {0, 1}.
    a8 = _write(tmp_path / "a8", [_row("l2o", 8, [T, T, T, F, F, F])])
    a4 = _write(tmp_path / "a4", [_row("l2o", 4, [T, T, F, F])])
    # Seed b: one file with both N; N = 8 solves {3} (mppi only {0}); also an mppi row that
    # must not replace the baseline's.
    b = _write(
        tmp_path / "b",
        [
            _row("l2o", 8, [F, F, F, T, F, F]),
            _row("l2o", 4, [T, F, F, F]),
            _row("mppi", 8, [F] * 6),
        ],
    )
    # Seed c: only N = 8, the baseline's own successes.
    c8 = _write(tmp_path / "c8", [_row("l2o", 8, [T, F, F, T, F, F])])
    return [base8, base4], [[a8, a4], [b], [c8]]


def test_per_seed_pairs_and_summaries_are_hand_counted(evals):
    baseline, seeds = evals
    rows = seed_table(baseline, seeds)
    assert [r["num_samples"] for r in rows] == [8, 4]
    eight, four = rows
    assert eight["baseline_rate"] == pytest.approx(2 / 6) and eight["episodes"] == 6
    a, b, c = eight["seeds"]
    assert (a["learned_only"], a["baseline_only"]) == (2, 1)
    assert a["p_value"] == pytest.approx(mcnemar_exact(2, 1))
    assert (b["learned_only"], b["baseline_only"], b["learned_rate"]) == (
        0,
        1,
        pytest.approx(1 / 6),
    )
    assert (c["learned_only"], c["baseline_only"], c["p_value"]) == (0, 0, 1.0)
    assert eight["mean"] == pytest.approx((3 + 1 + 2) / 18)
    assert (eight["min"], eight["max"]) == (pytest.approx(1 / 6), pytest.approx(3 / 6))
    assert (eight["ran"], eight["above"], eight["at_or_above"], eight["above_significant"]) == (
        3,
        1,
        2,
        0,
    )
    # N = 4: seed c did not run it; baseline 1 / 4 (the baseline file's l2o row is ignored).
    assert four["seeds"][2] is None and four["ran"] == 2
    assert four["baseline_rate"] == pytest.approx(0.25)
    assert [s["learned_rate"] for s in four["seeds"][:2]] == [0.5, 0.25]
    assert (four["above"], four["at_or_above"]) == (1, 2)


def test_beyond_chance_counts_only_seeds_above_with_small_p(tmp_path):
    base = _write(tmp_path / "base", [_row("mppi", 8, [F] * 10)])
    good = _write(tmp_path / "good", [_row("l2o", 8, [T] * 8 + [F] * 2)])  # 8 / 0: p 0.0078
    worse = _write(tmp_path / "worse", [_row("l2o", 8, [F] * 10)])
    (row,) = seed_table([base], [[good], [worse]])
    assert row["above_significant"] == 1 and row["above"] == 1 and row["at_or_above"] == 2
    (row,) = seed_table([base], [[good]], alpha=0.005)
    assert row["above_significant"] == 0


def test_bad_inputs_name_the_file_and_the_fix(evals, tmp_path):
    baseline, seeds = evals
    with pytest.raises(ConfigError, match="no rows of method 'bc' \\(has l2o\\)"):
        seed_table(baseline, seeds, learned="bc")
    other = _write(tmp_path / "other", [_row("l2o", 8, [T] * 6)], seed=8)
    with pytest.raises(ConfigError, match="other.*: seed = 8, but .*b8.* has 7; .*same episodes"):
        seed_table(baseline, [[other]])
    short = _write(tmp_path / "short", [_row("l2o", 8, [T, F])])
    with pytest.raises(ConfigError, match="short.*the same episodes"):
        seed_table(baseline, [[short]])
    with pytest.raises(ConfigError, match="no seed results"):
        seed_table(baseline, [])


def test_cli_writes_markdown_and_plot(evals, tmp_path, capsys):
    baseline, seeds = evals
    out, png = tmp_path / "seeds.md", tmp_path / "seeds.png"
    args = ["report", "seeds", "--baseline-results", *baseline]
    for files in seeds:
        args += ["--seed", *files]
    assert main([*args, "--labels", "a,b,c", "--out", str(out), "--plot", str(png)]) == 0
    text = out.read_text()
    assert "| 8 | 6 | 33.33 | 50.00 (2 / 1, p 1.000) | 16.67 (0 / 1, p 1.000) |" in text
    assert "| 4 | 4 | 25.00 | 50.00 (1 / 0, p 1.000) | 25.00 (0 / 0, p 1.000) | - |" in text
    assert "1 of 3 (0)" in text and "test seed 7; 6 evals" in text
    assert png.stat().st_size > 0
    assert main([*args, "--labels", "a,b"]) == 2
    assert "--labels names 2 seeds, but --seed was given 3 times" in capsys.readouterr().err
