"""``l2o eval``: success rate (and cost, time per step) against the number of samples.

For every sample count and every method (tuned MPPI, a learned update, ...), the task's
30 test episodes run as one batch of environments from the task's frozen test seed.

Each method's config at each N is, lowest first: the config (file and defaults), the
tuned per-N values, the method's own ``eval.methods`` entries, and last the user's
``key=value`` overrides (see :mod:`l2o.config`). ``eval.json`` records the values each
row actually ran with, and a task whose parameters differ from the frozen task's as
``<version>+modified`` with the differing keys under ``task_overrides``.
"""

from __future__ import annotations

import logging
import platform
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from l2o.api import (
    ExperimentConfig,
    ResolvedExperiment,
    build_controller,
    check_controller,
    make_task,
    merge,
    resolve_experiment,
)
from l2o.config import ConfigError, apply_overrides, build, load_yaml, to_dict
from l2o.eval.config import SPLITS, EvalConfig, check_split  # noqa: F401 (SPLITS: old path)
from l2o.eval.rollout import run_episodes

logger = logging.getLogger(__name__)


def tuned_overrides(path: str | Path | None, num_samples: int) -> dict[str, Any]:
    """The overrides ``l2o tune`` found best for ``num_samples`` (empty without a file)."""
    if path is None:
        return {}
    data = load_yaml(path)
    per_n = data.get("samples", {})
    if num_samples not in per_n:
        have = ", ".join(str(k) for k in sorted(per_n))
        raise ConfigError(f"{path} has no tuned parameters for {num_samples} samples (has {have})")
    return resolve_file_paths(per_n[num_samples]["config"], Path(path).parent)


#: Config entries that name a file; in a ``tuned`` / ``learned.yaml`` file a relative one is
#: relative to that file, so a run directory can be moved or shared whole.
FILE_KEYS = (("update", "checkpoint"), ("sampler", "checkpoint"))


def resolve_file_paths(overrides: dict[str, Any], base: Path) -> dict[str, Any]:
    """``overrides`` with each relative :data:`FILE_KEYS` entry joined onto ``base``."""
    out = dict(overrides)
    for section, key in FILE_KEYS:
        value = out[section].get(key) if isinstance(out.get(section), dict) else None
        if isinstance(value, str) and not Path(value).is_absolute():
            out[section] = {**out[section], key: str(base / value)}
    return out


def method_config(
    config: ExperimentConfig,
    method: dict,
    num_samples: int,
    base_dir: Path | None,
    overrides=(),
):
    """The full config dict of one method at one sample count: ``config`` < its tuned
    values at ``num_samples`` < the ``method``'s entries < the user's ``overrides``
    (``key=value`` strings, already in ``config``; applied again so that they win)."""
    method = dict(method)
    method.pop("samples", None)  # which counts run is evaluate()'s business
    tuned = method.pop("tuned", build(EvalConfig, config.eval, prefix="eval").tuned)
    raw = to_dict(config)
    if tuned is not None:
        tuned_path = Path(tuned)
        if not tuned_path.is_absolute() and base_dir is not None and not tuned_path.is_file():
            tuned_path = base_dir / tuned_path
        raw = merge(raw, tuned_overrides(tuned_path, num_samples))
    raw = merge(raw, method)
    raw = apply_overrides(raw, list(overrides))
    raw = merge(raw, {"controller": {"num_samples": num_samples}})
    return raw


def _flat(values: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(values, dict):
        out: dict[str, Any] = {}
        for k, v in values.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: values}


def task_provenance(task) -> tuple[str, dict[str, Any]]:
    """``(version, overrides)`` of ``task``: its frozen version and ``{}`` when every
    parameter has its frozen value, else ``"<version>+modified"`` and the differing
    parameters as ``{dotted key: value}``. The task's ``training_only_fields`` (reward
    terms that no evaluation reads) do not count."""
    frozen = _flat(to_dict(type(task.config)()))
    used = _flat(to_dict(task.config))
    ignored = set(task.training_only_fields)
    changed = {k: v for k, v in used.items() if frozen.get(k, object()) != v and k not in ignored}
    if not changed:
        return task.version, {}
    return f"{task.version}+modified", changed


def used_values(cfg: ExperimentConfig | ResolvedExperiment, task) -> dict[str, Any]:
    """The values one (method, N) actually runs with: the whole controller config (task
    defaults included) and the sampler, update rule, dynamics and costs specs in full."""
    resolved = resolve_experiment(cfg, task=task)
    out: dict[str, Any] = {"controller": to_dict(resolved.controller)}
    for section in ("sampler", "update"):
        component = getattr(resolved, section)
        out[section] = {"name": component.name, **to_dict(component.config)}
    if resolved.source.dynamics is not None:
        out["dynamics"] = resolved.source.dynamics
    if resolved.source.costs is not None:
        out["costs"] = resolved.source.costs
    return out


def machine_description() -> str:
    """One line naming the machine, for results tables: the CPU's model, architecture,
    cores, GPU, torch and OS."""
    from l2o.eval.provenance import cpu_model

    cpu = f"{cpu_model()}, {platform.machine()}"
    try:
        import os

        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = torch.get_num_threads()
    gpu = f", {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else ""
    return f"{cpu} ({cores} cores{gpu}, torch {torch.__version__}, {platform.system()})"


def _method_samples(method: str, eval_cfg: EvalConfig) -> list[int]:
    """The sample counts ``method`` runs at: its own ``samples`` list, else all of them."""
    own = eval_cfg.methods[method].get("samples") if eval_cfg.methods[method] else None
    if own is None:
        return list(eval_cfg.samples)
    if not isinstance(own, list) or not all(isinstance(n, int) and n >= 1 for n in own):
        raise ConfigError(f"eval.methods.{method}.samples: expected a list of counts >= 1")
    return own


def split_seed(task, split: str, key: str = "eval.split") -> int:
    """The episode seed of ``split`` (test, validation or generalization) of ``task``."""
    if check_split(split, key) == "generalization":
        seed = getattr(task, "generalization_seed", None)
        if seed is None:
            raise ConfigError(f"{key}: task {task.name!r} has no generalization set")
        return seed
    if split == "mismatch":
        return task.seeds.test
    return getattr(task.seeds, check_split(split, key))


def split_task(task, split: str, key: str = "eval.split"):
    """``(task, seed)`` of ``split``: on the mismatch split the task whose plant runs its
    ``mismatch`` parameters (:meth:`~l2o.tasks.base.Task.mismatched`), else ``task``."""
    seed = split_seed(task, split, key)
    return (task.mismatched() if split == "mismatch" else task), seed


def evaluate(
    config: ExperimentConfig,
    base_dir: Path | None = None,
    show_progress: bool = True,
    command: str = "",
    overrides=(),
    seed: int | None = None,
    record: bool = False,
) -> dict[str, Any]:
    """Run every (method, sample count) pair; return a JSON-ready results dict.

    ``record`` keeps each row's plant states as ``row["states"]``, (E, T + 1, S) on the
    CPU (not JSON: the caller writes them beside the results, for ``l2o viz --replay``).

    ``overrides`` are the user's ``key=value`` strings (already applied to ``config``):
    they win over tuned values and method entries for every method and N. Each (method,
    N) is resolved once (:func:`~l2o.api.resolve_experiment`), and its controller and
    ``eval.json`` row are built from that. ``seed`` runs the episodes of another seed; the
    results then name their split ``"<split>+seed=<seed>"``, so that no report pairs them
    with the frozen split's."""
    from l2o.eval.provenance import provenance

    eval_cfg: EvalConfig = build(EvalConfig, config.eval, prefix="eval")
    task = make_task(config)
    split = eval_cfg.split if seed is None else f"{eval_cfg.split}+seed={seed}"
    task, split_default_seed = split_task(task, eval_cfg.split, "eval.split")
    seed = split_default_seed if seed is None else seed
    pairs = [
        (m, n)
        for m in eval_cfg.methods
        for n in eval_cfg.samples
        if n in _method_samples(m, eval_cfg)
    ]
    # Build (and so validate) every controller before running anything.
    controllers = {}
    for method, n in pairs:
        try:
            raw = method_config(config, eval_cfg.methods[method], n, base_dir, overrides)
            cfg = resolve_experiment(raw, task=task)
            controller = build_controller(cfg, task=task)
            check_controller(
                controller.config, controller.action_dim, eval_cfg.episodes, cfg.device
            )
        except ConfigError as exc:
            raise ConfigError(f"eval.methods.{method} at N={n}: {exc}") from None
        controllers[method, n] = (cfg, controller)
    task_version, task_overrides = task_provenance(task)
    rows = []
    total = len(pairs) * task.episode_length
    with tqdm(total=total, desc="eval", unit="step", disable=not show_progress) as bar:
        for method, n in pairs:
            cfg, controller = controllers[method, n]
            bar.set_postfix_str(f"{method} N={n}")
            start = time.perf_counter()
            episode, timing = run_episodes(
                controller, task, eval_cfg.episodes, seed, cfg.device, progress=bar.update
            )
            success = task.success(episode)
            per_episode = {k: v.float() for k, v in task.metrics(episode).items()}
            metrics = {k: v.mean().item() for k, v in per_episode.items()}
            row = {
                "method": method,
                "num_samples": n,
                "success_rate": success.float().mean().item(),
                "successes": int(success.sum().item()),
                "episodes": eval_cfg.episodes,
                "step_time_ms": 1e3 * timing["step_time_s"],
                "step_time_per_env_ms": 1e3 * timing["step_time_per_env_s"],
                "nonfinite_updates": int(episode.get(("steps", "all_nonfinite")).sum().item()),
                "update_steps": int(episode.get(("steps", "all_nonfinite")).numel()),
                "wall_s": time.perf_counter() - start,
                "success_per_episode": success.tolist(),
                "metrics_per_episode": {k: v.tolist() for k, v in per_episode.items()},
                **metrics,
                "config": used_values(cfg, task),
            }
            if record:
                row["states"] = episode.get("state").float().cpu()
            rows.append(row)
            logger.info("%s N=%d: success %.1f%%", method, n, 100 * row["success_rate"])
    return {
        "task": task.name,
        "task_version": task_version,
        "task_overrides": task_overrides,
        "split": split,
        "seed": seed,
        "command": command,
        "machine": machine_description(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "provenance": provenance(config.device),
        "rows": rows,
    }
