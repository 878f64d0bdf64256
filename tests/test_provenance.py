"""What eval.json records about the code and machine, and ``l2o eval --seed``."""

from __future__ import annotations

import json
import platform
import shutil
import subprocess
from importlib import metadata
from pathlib import Path

import pytest
import torch

from l2o import __version__
from l2o.cli import main
from l2o.config import ConfigError
from l2o.eval import provenance as prov
from l2o.eval.table2 import merge_results

ROOT = Path(__file__).resolve().parents[1]
#: A short Cartpole eval: 3 episodes at 2 samples.
TINY = ["eval", "cartpole", "--samples", "2", "--episodes", "3", "--no-progress"]


def test_the_numerics_key_names_vendor_instruction_set_and_torch():
    """The key that decides a CPU run's last bits: /proc/cpuinfo's vendor id, torch's CPU
    capability and torch's version, recorded in every provenance."""
    key = prov.numerics_key()
    capability = torch.backends.cpu.get_cpu_capability()
    assert key == f"{prov.cpu_vendor()} {capability} torch {torch.__version__}"
    if Path("/proc/cpuinfo").is_file():
        vendors = {
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("vendor_id")
        }
        assert vendors in ({prov.cpu_vendor()}, set())
    assert prov.provenance("cpu")["numerics"] == key


def test_provenance_names_the_code_and_the_machine():
    record = prov.provenance("cpu")
    assert record["l2o"] == __version__
    assert record["packages"]["torch"] == metadata.version("torch") == torch.__version__
    for name in ("warp-lang", "tensordict", "torchrl"):
        assert record["packages"][name] == metadata.version(name)
    assert record["device"] == "cpu" and record["gpu"] is None
    assert record["threads"] == torch.get_num_threads()
    assert record["python"] == platform.python_version()
    if Path("/proc/cpuinfo").is_file():
        models = [
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ]
        if models:
            assert record["cpu"] == models[0]
    assert record["date"].endswith("Z") and record["date"][:2] == "20"
    json.dumps(record)  # JSON-ready as it is


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_git_commit_is_the_checkout_head_or_none_outside_one(tmp_path):
    commit, dirty = prov.git_commit(ROOT)
    if (ROOT / ".git").exists():
        head = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        assert commit == head and isinstance(dirty, bool)
    assert prov.git_commit(tmp_path) == (None, None)
    assert prov.package_versions(("no-such-distribution-l2o",)) == {
        "no-such-distribution-l2o": None
    }


def _eval(tmp_path: Path, name: str, *extra: str) -> dict:
    out = tmp_path / name
    assert main([*TINY, "--out", str(out), *extra]) == 0
    return json.loads((out / "eval.json").read_text())


def test_eval_json_records_provenance_and_seed_runs_a_modified_split(tmp_path, capsys):
    """``--seed`` equal to the frozen test seed runs the frozen episodes (the same flags),
    yet is named as a modified split, which no report pairs with the frozen test set."""
    frozen = _eval(tmp_path, "frozen")
    assert frozen["split"] == "test" and frozen["seed"] == 1000
    record = frozen["provenance"]
    assert record["l2o"] == __version__ and record["packages"]["torch"] == torch.__version__
    assert record["device"] == "cpu" and record["threads"] >= 1
    assert frozen["rows"][0]["config"]["controller"]["num_samples"] == 2  # the resolved config
    same = _eval(tmp_path, "same", "--seed", "1000")
    assert same["split"] == "test+seed=1000" and same["seed"] == 1000
    assert same["rows"][0]["success_per_episode"] == frozen["rows"][0]["success_per_episode"]
    other = _eval(tmp_path, "other", "--seed", "77")
    assert other["split"] == "test+seed=77" and other["seed"] == 77
    for pair in (("frozen", "same"), ("frozen", "other")):
        with pytest.raises(ConfigError, match="split"):
            merge_results([tmp_path / pair[0], tmp_path / pair[1]])
    assert main(["report", "compare", str(tmp_path / "frozen"), str(tmp_path / "same")]) == 2
    assert "same episodes" in capsys.readouterr().err
    assert main([*TINY, "--seed", "-1"]) == 2
    assert "--seed: expected a seed >= 0, got -1" in capsys.readouterr().err
