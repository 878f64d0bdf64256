"""``l2o tune`` and ``l2o bench rules`` over cells: parallel runs give the serial results,
a resumed run reads finished cells instead of rerunning them, and every rule can be tuned."""

from __future__ import annotations

import json
import re
import sys

import pytest
import yaml

from l2o.cli import main

#: A short Cartpole: 20 steps, horizon 8, so each cell takes a fraction of a second.
TINY = {
    "task": {"name": "cartpole", "episode_length": 20},
    "controller": {"horizon": 8, "noise_std": 5.0, "include_mean": True},
    "sampler": {"name": "halton", "scramble": False},
    "update": {"name": "mppi", "temperature": 0.1, "normalize_costs": "minmax"},
    "tune": {"samples": [4, 2], "episodes": 3, "grid": {"update.temperature": [0.03, 1.0]}},
}


def _config(tmp_path, **tune):
    cfg = {**TINY, "tune": {**TINY["tune"], **tune}}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def _tune(config, out, *extra):
    assert main(["tune", config, "--out", str(out), "--no-progress", *extra]) == 0
    return yaml.safe_load(out.read_text())


def _no_times(table: str) -> str:
    """The rules table without its ms/step figures (wall-clock, not results)."""
    return re.sub(r"\], [0-9.]+", "]", table)


def test_parallel_tune_and_bench_match_serial_and_resume_reads_cells(tmp_path):
    config = _config(tmp_path)
    serial = _tune(config, tmp_path / "serial.yaml")
    parallel = _tune(config, tmp_path / "parallel.yaml", "--workers", "2")
    assert parallel["samples"] == serial["samples"]
    assert len(serial["samples"][4]["grid_results"]) == 2
    # Resume: a finished cell is read, not rerun. Doctor the losing point's stored score at
    # N=2 and delete the other cell; the rerun picks the doctored point and rewrites only
    # the deleted cell.
    cells = sorted((tmp_path / "serial_cells" / "N2").glob("*.json"))
    assert len(cells) == 2
    best = serial["samples"][2]["config"]["update"]["temperature"]
    stored = {c: json.loads(c.read_text()) for c in cells}
    loser = next(c for c, s in stored.items() if s["params"]["update.temperature"] != best)
    winner = next(c for c in cells if c != loser)
    doctored = {**stored[loser], "success_rate": 2.0}
    loser.write_text(json.dumps(doctored))
    winner.unlink()
    resumed = _tune(config, tmp_path / "serial.yaml")
    assert resumed["samples"][2]["success_rate"] == 2.0
    assert resumed["samples"][2]["config"]["update"]["temperature"] != best
    assert json.loads(winner.read_text()) == stored[winner]  # rerun: the same score
    assert resumed["samples"][4] == serial["samples"][4]

    # bench rules: the same cells and table (times aside) over 2 workers.
    bench = ["bench", "rules", str(config), "--rules", "mppi,predictive_sampling"]
    bench += ["--samples", "2", "--episodes", "3", "--no-progress"]
    assert main([*bench, "--out", str(tmp_path / "b1")]) == 0
    assert main([*bench, "--out", str(tmp_path / "b2"), "--workers", "2"]) == 0
    one, two = (json.loads((tmp_path / b / "rules.json").read_text()) for b in ("b1", "b2"))
    strip = ("step_time_ms", "step_time_per_env_ms", "wall_s")
    assert [{k: v for k, v in r.items() if k not in strip} for r in one["rows"]] == [
        {k: v for k, v in r.items() if k not in strip} for r in two["rows"]
    ]
    tables = [(tmp_path / b / "rules.md").read_text().split("\n\n")[0] for b in ("b1", "b2")]
    assert _no_times(tables[0]) == _no_times(tables[1])
    # --table-only runs nothing: it tabulates the finished cells.
    (tmp_path / "b2" / "mppi" / "N2" / "eval.json").unlink()
    assert main([*bench, "--out", str(tmp_path / "b2"), "--table-only"]) == 0
    assert not (tmp_path / "b2" / "mppi" / "N2" / "eval.json").exists()
    rows = [r.split(" |")[0] for r in (tmp_path / "b2" / "rules.md").read_text().splitlines()]
    assert "| predictive_sampling" in rows and "| mppi" not in rows


def test_tune_every_rule_of_a_presets_file(tmp_path, capsys):
    config = _config(tmp_path, samples=[2])
    presets = tmp_path / "rules.yaml"
    presets.write_text(
        yaml.safe_dump(
            {
                "rules": {
                    "cem": {"step_size": 0.5, "grid": {"update.elite_fraction": [0.25, 1.0]}},
                    "predictive_sampling": {},
                }
            }
        )
    )
    out = tmp_path / "tuned"
    assert (
        main(["tune", config, "--presets", str(presets), "--out", str(out), "--no-progress"]) == 0
    )
    assert sorted(p.name for p in out.glob("*.yaml")) == ["cem.yaml"]  # only entries with a grid
    doc = yaml.safe_load((out / "cem.yaml").read_text())
    entry = doc["samples"][2]
    scores = {r["params"]["update.elite_fraction"]: r for r in entry["grid_results"]}
    assert sorted(scores) == [0.25, 1.0]
    best = max(scores.values(), key=lambda s: (s["success_rate"], -s["mean_cost"]))
    # The whole tuned spec: the entry's fixed parameter and the winning point.
    assert entry["config"]["update"] == {
        "name": "cem",
        "step_size": 0.5,
        "elite_fraction": best["params"]["update.elite_fraction"],
    }
    # A cem cell scores what `l2o bench rules` measures for the same spec on validation.
    tuned = tmp_path / "bench.yaml"
    tuned.write_text(yaml.safe_dump({"rules": {"cem": {"tuned": "tuned/cem.yaml"}}}))
    bench = ["bench", "rules", config, "--presets", str(tuned), "--rules", "cem"]
    bench += ["--samples", "2", "--episodes", "3", "--split", "validation", "--no-progress"]
    assert main([*bench, "--out", str(tmp_path / "b")]) == 0
    row = json.loads((tmp_path / "b" / "cem" / "N2" / "eval.json").read_text())["rows"][0]
    assert row["success_rate"] == pytest.approx(entry["success_rate"])
    bad = {"rules": {"cem": {"grid": {"controller.noise_std": [1.0]}}}}
    presets.write_text(yaml.safe_dump(bad))
    assert main(["tune", config, "--presets", str(presets), "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "rules.cem.grid: 'controller.noise_std' is not an update.* key" in err


def test_optuna_search_is_seeded_and_worker_independent(tmp_path):
    pytest.importorskip("optuna")
    grid = {"update.temperature": [0.01, 0.03, 0.1, 0.3, 1.0], "update.step_size": [0.5, 1.0]}
    config = _config(tmp_path, samples=[2], search="optuna", trials=3, batch=2, grid=grid)
    serial = _tune(config, tmp_path / "a.yaml")
    parallel = _tune(config, tmp_path / "b.yaml", "--workers", "2")
    assert parallel["samples"] == serial["samples"]
    tried = serial["samples"][2]["grid_results"]
    assert len(tried) == 3
    assert all(r["params"]["update.temperature"] in grid["update.temperature"] for r in tried)


def test_optuna_missing_is_a_one_line_config_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna -> ModuleNotFoundError
    config = _config(tmp_path, samples=[2], search="optuna", trials=1)
    assert main(["tune", config, "--out", str(tmp_path / "t.yaml"), "--no-progress"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "l2o tune: error: tune.search=optuna: optuna is not installed (pip install 'l2o[tune]')"
    ]


@pytest.mark.parametrize(
    "extra, key",
    [
        (["--workers", "0"], "--workers"),
        (["tune.search=bogus"], "tune.search"),
        (["tune.trials=0"], "tune.trials"),
        (["--rules", "cem"], "--rules"),
    ],
)
def test_bad_tune_options_are_one_line_errors(tmp_path, capsys, extra, key):
    config = _config(tmp_path)
    assert main(["tune", config, "--out", str(tmp_path / "t.yaml"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0], err
    assert not (tmp_path / "t_cells").exists()  # nothing ran
