"""``l2o bench franka --mode learned_cost``: the cells are the controllers ``l2o eval
TASK_l2o --pretrained`` runs (tuned MPPI at N and 2N, the shipped learner at N in both
layer dtypes), and its results file prints as a table."""

from __future__ import annotations

import json

import pytest
import torch

pytest.importorskip("warp")

from l2o.bench.learned_cost import _cells  # noqa: E402
from l2o.cli import main  # noqa: E402
from l2o.config import load_yaml  # noqa: E402
from l2o.updates.learned.rule import LearnedUpdate  # noqa: E402
from l2o.updates.mppi import MPPIUpdate  # noqa: E402

TUNED = "l2o/configs/tuned/franka_reacher.yaml"


def test_cells_are_the_evals_controllers():
    cells = _cells("franka_reacher", [2], 3, torch.device("cpu"), ("float32", "bfloat16"))
    by_label = {label: (n, c, td) for label, n, c, td in cells}
    assert list(by_label) == ["mppi", "mppi_2n", "learned_float32", "learned_bfloat16"]
    tuned = load_yaml(TUNED)["samples"]
    for label, count in (("mppi", 2), ("mppi_2n", 4)):
        n, controller, td = by_label[label]
        assert n == 2 and controller.config.num_samples == count
        assert isinstance(controller.update_rule, MPPIUpdate)
        want = tuned[count]["config"]
        assert controller.update_rule.config.temperature == want["update"]["temperature"]
        assert controller.config.noise_std == want["controller"]["noise_std"]
        assert td.batch_size == torch.Size([3]) and "goal" in td.keys()
    for dtype in ("float32", "bfloat16"):
        n, controller, _ = by_label[f"learned_{dtype}"]
        rule = controller.update_rule
        assert isinstance(rule, LearnedUpdate) and rule.config.matmul_dtype == dtype
        assert str(rule.config.checkpoint).endswith("franka_reacher_l2o/M2.safetensors")
        assert controller.config.num_samples == 2 and not rule.training


def test_results_file_and_table(tmp_path, capsys):
    out = tmp_path / "cost.json"
    args = ["bench", "franka", "--mode", "learned_cost", "--task", "franka_reacher"]
    args += ["--samples", "2", "--batch", "2", "--reps", "5", "--warmup", "1", "--out", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert result["mode"] == "learned_cost" and result["device"] == "cpu"
    (row,) = result["rows"]
    assert (row["task"], row["B"], row["N"]) == ("franka_reacher", 2, 2)
    for label in ("mppi", "mppi_2n", "learned_float32", "learned_bfloat16"):
        assert row[f"{label}_ms"] > 0 and row[f"{label}_cpu_ms"] > 0
    capsys.readouterr()
    assert main(["bench", "franka", "--table", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| task | B | N | MPPI at N ms | MPPI at 2N ms |")
    f32, bf16 = (row[f"learned_{d}_ms"] / row["mppi_2n_ms"] for d in ("float32", "bfloat16"))
    assert lines[2].startswith("| franka_reacher | 2 | 2 |")
    assert lines[2].endswith(f"| {f32:.2f}, {bf16:.2f} |")
