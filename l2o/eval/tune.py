"""``l2o tune``: search an update rule's hyperparameters separately for every sample count.

As in the paper, every sample count gets its own best setting, found on the task's
validation episodes (a seed distinct from the test seed). The result is a YAML file that
``l2o eval`` reads (``eval.tuned``): for each N, the winning overrides and every tried
point's scores, with the command, machine and date that produced it.

Search (``tune.search``):

* ``grid``: every combination of ``tune.grid``;
* ``optuna``: ``tune.trials`` points of the same grid per N, proposed by Optuna's TPE
  sampler (seeded by ``tune.search_seed``) in rounds of ``tune.batch`` trials, for grids
  too large to run whole. Needs the ``tune`` extra (``pip install 'l2o[tune]'``). The
  sampler sees the validation success rate; the proposals depend on the batch size, never
  on where the trials ran.

Every rule: ``l2o tune TASK --presets FILE --out DIR`` tunes each entry of a rules presets
file (the format of :mod:`l2o.bench.rules`) that has a ``grid`` of ``update.*`` keys, with
the bench's shared controller and sampler per N, and writes ``DIR/<entry>.yaml`` whose
per-N ``update`` is the entry's whole tuned spec (a bench presets ``tuned:`` file).

Each (N, point) is a cell (:mod:`l2o.eval.cells`): its scores go to their own file under
``tune.cells`` (named by a hash of the cell's full config, episodes and seed), so an
interrupted search resumes without rerunning finished cells, and cells run in parallel on
worker processes or a Ray cluster with the serial run's results.

Selection: highest validation success rate; ties go to the lowest mean episode cost, then
to the first point tried.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import yaml
from tqdm.auto import tqdm

from l2o.api import ExperimentConfig, build_controller, make_task, merge, resolve_experiment
from l2o.config import ConfigError, build, parse_override, to_dict
from l2o.eval.cells import Cell, CellBackend, run_cells
from l2o.eval.evaluate import machine_description, task_provenance
from l2o.eval.rollout import run_episodes

logger = logging.getLogger(__name__)

SEARCHES = ("grid", "optuna")


@dataclass
class TuneConfig:
    """Parameters of ``l2o tune``."""

    samples: list[int] = field(default_factory=lambda: [8, 4, 2])
    """Sample counts N, each tuned separately."""
    grid: dict = field(
        default_factory=lambda: {
            "update.temperature": [0.03, 0.1, 0.3],
            "controller.noise_std": [3.0, 5.0, 8.0],
            "update.step_size": [0.5, 1.0],
        }
    )
    """Dotted config key -> list of values; the search space."""
    episodes: int = 30
    """Validation episodes per point."""
    output: str = "tuned.yaml"
    """Where the tuned parameters go (relative paths: to the current directory)."""
    search: Literal["grid", "optuna"] = "grid"
    """"grid": every combination; "optuna": ``trials`` points per N chosen by Optuna."""
    trials: int = 20
    """Points tried per N by the Optuna search."""
    batch: int = 4
    """Optuna trials proposed at once (and run in parallel) before their scores are told."""
    search_seed: int = 0
    """Seed of the Optuna sampler."""
    cells: str | None = None
    """Folder of the per-cell score files (resume); None: ``<output>_cells`` beside it."""

    def __post_init__(self):
        if not self.samples or any(n < 1 for n in self.samples):
            raise ConfigError(f"tune.samples must be positive sample counts, got {self.samples}")
        if self.episodes < 1:
            raise ConfigError(f"tune.episodes must be >= 1, got {self.episodes}")
        check_grid(self.grid, "tune.grid")
        if self.search not in SEARCHES:
            raise ConfigError(f"tune.search: unknown {self.search!r}; choose one of {SEARCHES}")
        for name in ("trials", "batch"):
            if getattr(self, name) < 1:
                raise ConfigError(f"tune.{name} must be >= 1, got {getattr(self, name)}")


def check_grid(grid: Any, where: str) -> None:
    if not isinstance(grid, dict) or not grid:
        raise ConfigError(f"{where}: expected a mapping of dotted keys to value lists")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}.{key}: expected a non-empty list of values")


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    """{"update.temperature": 0.1} -> {"update": {"temperature": 0.1}}."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        path, _ = parse_override(f"{key}=0")
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = value
    return out


def grid_points(grid: dict[str, list]) -> list[dict[str, Any]]:
    """Every combination of the grid, as flat {dotted key: value} dicts (sorted keys)."""
    keys = sorted(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


def score_point(raw: dict[str, Any], params: dict[str, Any], episodes: int, seed: int) -> dict:
    """One cell: ``episodes`` validation episodes of ``seed`` with the config ``raw``."""
    config = resolve_experiment(raw)
    task = make_task(config)
    controller = build_controller(config, task=task)
    episode, _ = run_episodes(controller, task, episodes, seed, config.device)
    success = task.success(episode).float()
    return {
        "params": params,
        "success_rate": success.mean().item(),
        "mean_cost": episode.get("episode_cost").mean().item(),
        "success_per_episode": [bool(s) for s in success.tolist()],
    }


def _cell_key(raw: dict, episodes: int, seed: int) -> str:
    text = json.dumps({"config": raw, "episodes": episodes, "seed": seed}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass
class Study:
    """The search at one sample count: base config, search space, scores so far."""

    n: int
    base: dict
    grid: dict
    scores: list = field(default_factory=list)

    def raw(self, params: dict) -> dict:
        return merge(self.base, _nest(params))


def _check(studies: list[Study], task, exhaustive: bool) -> None:
    """Resolve (and so validate) the configs before any cell runs: every grid point, or,
    where only some will run, every value of every key on its own."""
    for study in studies:
        if exhaustive:
            points = grid_points(study.grid)
        else:
            points = [{k: v} for k, values in sorted(study.grid.items()) for v in values]
        for point in points:
            resolve_experiment(study.raw(point), task=task)


class _Runner:
    """Runs batches of (study, params) as cells, reusing finished cell files."""

    def __init__(self, cfg: TuneConfig, seed: int, folder: Path, backend, bar):
        self.cfg, self.seed, self.folder, self.backend, self.bar = cfg, seed, folder, backend, bar

    def run(self, batch: list[tuple[Study, dict]]) -> list[dict]:
        scores: list[dict | None] = [None] * len(batch)
        todo: dict[Path, tuple[Cell, list[int]]] = {}
        for i, (study, params) in enumerate(batch):
            raw = study.raw(params)
            key = _cell_key(raw, self.cfg.episodes, self.seed)
            path = self.folder / f"N{study.n}" / f"{key}.json"
            if path.is_file():
                scores[i] = json.loads(path.read_text())
                self.bar.update(1)
            elif path in todo:  # the same point twice in one batch: run it once
                todo[path][1].append(i)
            else:
                args = (raw, params, self.cfg.episodes, self.seed)
                todo[path] = (Cell(path, score_point, args, f"N={study.n} {params}"), [i])
        cells = [cell for cell, _ in todo.values()]
        results = run_cells(cells, self.backend, lambda *_: self.bar.update(1))
        for (_, slots), result in zip(todo.values(), results):
            for i in slots:
                scores[i] = result
        return scores  # type: ignore[return-value]


def _optuna():
    try:
        import optuna
    except ModuleNotFoundError:
        raise ConfigError(
            "tune.search=optuna: optuna is not installed (pip install 'l2o[tune]')"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _search(studies: list[Study], cfg: TuneConfig, runner: _Runner) -> None:
    if cfg.search == "grid":
        batch = [(s, p) for s in studies for p in grid_points(s.grid)]
        for (study, _), score in zip(batch, runner.run(batch)):
            study.scores.append(score)
        return
    optuna = _optuna()
    optimisers = [
        optuna.create_study(
            direction="maximize", sampler=optuna.samplers.TPESampler(seed=cfg.search_seed)
        )
        for _ in studies
    ]
    done = 0
    while done < cfg.trials:
        size = min(cfg.batch, cfg.trials - done)
        asked, batch = [], []
        for study, optimiser in zip(studies, optimisers):
            for _ in range(size):
                trial = optimiser.ask()
                params = {
                    k: trial.suggest_categorical(k, study.grid[k]) for k in sorted(study.grid)
                }
                asked.append((optimiser, trial))
                batch.append((study, params))
        for (optimiser, trial), (study, _), score in zip(asked, batch, runner.run(batch)):
            optimiser.tell(trial, score["success_rate"])
            study.scores.append(score)
        done += size


def _best(study: Study) -> dict:
    # max keeps the first of equal keys: ties beyond the cost go to the first point tried.
    return max(study.scores, key=lambda s: (s["success_rate"], -s["mean_cost"]))


def _header(task, cfg: TuneConfig, command: str) -> dict[str, Any]:
    task_version, task_overrides = task_provenance(task)
    out = {
        "task": task.name,
        "task_version": task_version,
        "task_overrides": task_overrides,
        "split": "validation",
        "seed": task.seeds.validation,
        "episodes": cfg.episodes,
        "search": cfg.search,
        "command": command,
        "machine": machine_description(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }
    if cfg.search == "optuna":
        out.update(trials=cfg.trials, batch=cfg.batch, search_seed=cfg.search_seed)
    return out


def _cells_folder(cfg: TuneConfig, output: Path) -> Path:
    return Path(cfg.cells) if cfg.cells else output.with_name(output.stem + "_cells")


def _run(studies, cfg, task, folder, backend, show_progress) -> float:
    exhaustive = cfg.search == "grid"
    _check(studies, task, exhaustive)
    total = sum(len(grid_points(s.grid)) if exhaustive else cfg.trials for s in studies)
    start = time.perf_counter()
    with tqdm(total=total, desc="tune", unit="cell", disable=not show_progress) as bar:
        _search(studies, cfg, _Runner(cfg, task.seeds.validation, folder, backend, bar))
    return round(time.perf_counter() - start, 1)


def tune(
    config: ExperimentConfig,
    show_progress: bool = True,
    command: str = "",
    backend: CellBackend | None = None,
) -> dict:
    """Search ``tune.grid`` for every sample count; return the tuned-parameters document."""
    cfg: TuneConfig = build(TuneConfig, config.tune, prefix="tune")
    task = make_task(config)
    base = to_dict(config)
    studies = [
        Study(n, merge(base, {"controller": {"num_samples": n}}), cfg.grid) for n in cfg.samples
    ]
    folder = _cells_folder(cfg, Path(cfg.output))
    wall = _run(studies, cfg, task, folder, backend, show_progress)
    result = {**_header(task, cfg, command), "grid": cfg.grid, "samples": {}}
    for study in studies:
        best = _best(study)
        result["samples"][study.n] = {
            "config": _nest(best["params"]),
            "success_rate": best["success_rate"],
            "mean_cost": best["mean_cost"],
            "grid_results": [_summary(s) for s in study.scores],
        }
        logger.info(
            "N=%d: best %s, validation success %.1f%%",
            study.n,
            best["params"],
            100 * best["success_rate"],
        )
    result["wall_s"] = wall
    return result


def _summary(score: dict) -> dict:
    return {k: score[k] for k in ("params", "success_rate", "mean_cost")}


def tune_rules(
    config: ExperimentConfig,
    presets: str | Path,
    names: list[str] | None,
    out: str | Path,
    show_progress: bool = True,
    command: str = "",
    backend: CellBackend | None = None,
) -> dict[str, dict]:
    """Tune every entry of a rules presets file that has a ``grid`` (module docstring);
    return entry name -> its tuned-parameters document (written by the caller)."""
    from types import SimpleNamespace

    from l2o.bench.rules import load_presets, rule_specs

    cfg: TuneConfig = build(TuneConfig, config.tune, prefix="tune")
    doc = load_presets(presets)
    entries = doc.get("rules", {}) or {}
    grids = {k: (e or {}).get("grid") for k, e in entries.items() if (e or {}).get("grid")}
    if names:
        missing = [n for n in names if n not in grids]
        if missing:
            raise ConfigError(
                f"--rules: {missing} have no grid in {presets}; with a grid: {sorted(grids)}"
            )
        grids = {k: grids[k] for k in names}
    if not grids:
        raise ConfigError(f"--presets: no rule entry of {presets} has a grid to tune")
    for name, grid in grids.items():
        check_grid(grid, f"rules.{name}.grid")
        bad = [k for k in grid if not k.startswith("update.")]
        if bad:
            raise ConfigError(
                f"rules.{name}.grid: {bad[0]!r} is not an update.* key (every rule shares "
                "the controller and sampler; set those in `shared`)"
            )
    args = SimpleNamespace(presets=str(presets), rules=",".join(grids), learned=[])
    specs = rule_specs(args, cfg.samples)
    shared = to_dict(config)
    shared_per_n = doc.get("shared", {}) or {}
    task = make_task(config)
    studies: dict[str, list[Study]] = {}
    for name, grid in grids.items():
        studies[name] = []
        for n in cfg.samples:
            base = merge(merge(shared, shared_per_n.get(n) or {}), specs[name][n])
            base = merge(base, {"controller": {"num_samples": n}})
            studies[name].append(Study(n, base, grid))
    every = [s for per_rule in studies.values() for s in per_rule]
    folder = Path(cfg.cells) if cfg.cells else Path(out) / "cells"
    wall = _run(every, cfg, task, folder, backend, show_progress)
    results = {}
    for name, per_rule in studies.items():
        result = {**_header(task, cfg, command), "rule": name, "grid": grids[name]}
        result["samples"] = {}
        for study in per_rule:
            best = _best(study)
            update = study.raw(best["params"])["update"]
            result["samples"][study.n] = {
                "config": {"update": update},
                "params": best["params"],
                "success_rate": best["success_rate"],
                "mean_cost": best["mean_cost"],
                "grid_results": [_summary(s) for s in study.scores],
            }
            logger.info(
                "%s N=%d: best %s, validation success %.1f%%",
                name,
                study.n,
                best["params"],
                100 * best["success_rate"],
            )
        result["wall_s"] = wall
        results[name] = result
    return results


def write_tuned(result: dict, path: str | Path) -> Path:
    """Write the tuned-parameters YAML atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(yaml.safe_dump(result, sort_keys=False))
    tmp.replace(path)
    return path
