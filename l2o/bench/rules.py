"""Update-rule zoo: every rule x every sample count on the same episodes and sample sets.

``l2o bench rules TASK [--rules a,b] [--samples 8,4,2] [--episodes 30] --out DIR`` runs
each installed update rule (the built-in classical ones, third-party plugins, and the
learned rules of ``--learned`` run directories) with TASK's controller and sampler (and
the presets' per-N ``shared`` overrides), so at each N every rule sees the same sampler,
seed, horizon, noise and extra candidates, and only the update differs. Each (rule, N) cell runs the split's episodes with ``l2o eval``'s
machinery (:func:`l2o.eval.evaluate.evaluate`) and writes ``DIR/<rule>/N<n>/eval.json``;
a cell whose file exists is read, not rerun, so an interrupted bench resumes (unless the
cell's recorded update, controller or sampler, split or episode count differ from the
current ones: then it reruns). The whole
is written as ``DIR/rules.json`` (every cell's rows), ``DIR/rules.md`` (success x N with
Wilson 95 % intervals and ms per step) and two plots, success against samples and
against ms per step.

Rule parameters come from ``--presets FILE`` (default: the rules' defaults)::

    shared:                     # per-N overrides of the shared config, for every rule
      4: {sampler: {num_knots: 6}}
    rules:
      mppi: {temperature: 0.1, normalize_costs: minmax}   # update parameters
      covo: {tuned: tuned_covo.yaml}                      # per-N, from `l2o tune`
      stein: {temperature: 0.1, samples: {2: {stein_step_size: 1.0}}}  # per-N overrides
      stein-small: {name: stein, stein_step_size: 0.1}    # a second entry of one rule

An entry's parameters are merged onto the shared config's ``update`` when it names the
same rule (so MPPI keeps the task's cost normalisation) and replace it otherwise.

A ``tuned`` file (relative to the presets file) gives per-N parameters in ``l2o tune``'s
format (e.g. ``l2o tune TASK --presets`` output); only its ``update`` entries are used,
since the controller and sampler are the task's for every rule. An entry's ``grid`` is
``l2o tune``'s and is ignored here.

A learned run's ``learned.yaml`` runs at the sample counts it was trained for, with the
controller and sampler it was trained with (its ``controller``, ``sampler`` and ``update``
entries over the shared config): a learned update is fitted to its training sampler's
sample distribution, so its rows compare the learned rule in its own sampler with the
classical rules in the task's.

Cells run in this process, in ``--workers W`` worker processes, or on the Ray cluster at
``--ray-address`` (:mod:`l2o.eval.cells`); each cell seeds its own episodes, so the files
and the table's success columns are those of a serial run.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from l2o.config import ConfigError, load_yaml

logger = logging.getLogger(__name__)


def add_arguments(p) -> None:
    p.add_argument("task", help="config name or YAML shared by every rule (e.g. cartpole)")
    p.add_argument("overrides", nargs="*", help="key=value overrides of the shared config")
    p.add_argument(
        "--rules",
        help="comma-separated rule names (default: every installed rule that "
        "accepts any number of samples)",
    )
    p.add_argument("--presets", help="YAML of per-rule update parameters (module docstring)")
    p.add_argument(
        "--learned",
        action="append",
        default=[],
        metavar="LEARNED_YAML",
        help="a trained run's learned.yaml (repeatable); runs as learned-<run folder>",
    )
    p.add_argument("--samples", default="8,4,2", help="comma-separated sample counts N")
    p.add_argument("--episodes", type=int, default=30, help="episodes per cell")
    p.add_argument("--split", default="test", help="test, validation or generalization")
    p.add_argument("--out", required=True, help="output directory (cells are resumed)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument(
        "--table-only",
        action="store_true",
        help="run no cell: tabulate the finished ones (a missing cell shows as -)",
    )
    add_backend_arguments(p)


def add_backend_arguments(p) -> None:
    """``--workers`` and ``--ray-address`` (shared with ``l2o tune``)."""
    p.add_argument("--workers", type=int, default=1, help="worker processes running cells at once")
    p.add_argument(
        "--ray-address",
        help="run the cells on this existing Ray cluster (e.g. auto, ray://host:10001)",
    )


def backend_of(args):
    """The :class:`~l2o.eval.cells.CellBackend` of ``--workers`` / ``--ray-address``."""
    from l2o.eval.cells import CellBackend

    workers = getattr(args, "workers", None)
    return CellBackend(1 if workers is None else workers, getattr(args, "ray_address", None))


def classical_rules() -> list[str]:
    """Installed update rules that accept any sample count (learned ones need a run)."""
    from l2o import registry

    names = []
    for name in registry.available("updates"):
        try:
            cls = registry.load("updates", name)
        except registry.PluginLoadError as exc:
            logger.warning("skipping update rule %s: %s", name, exc)
            continue
        if getattr(cls, "any_num_samples", True):
            names.append(name)
    return names


def _config_of(
    entry: dict[str, Any], source: Path, n: int, keys: tuple[str, ...] = ("update",)
) -> dict[str, Any]:
    """The ``keys`` sections at N = n of a tune-format file's ``samples`` entry."""
    from l2o.eval.evaluate import resolve_file_paths

    per_n = entry.get("samples", {})
    if n not in per_n:
        have = ", ".join(str(k) for k in sorted(per_n))
        raise ConfigError(f"{source} has no parameters for {n} samples (has {have})")
    config = resolve_file_paths(per_n[n].get("config", {}), source.parent)
    ignored = sorted(k for k in config if k not in keys)
    if ignored:
        logger.info("%s N=%d: using only its %s entries (ignoring %s)", source, n, keys, ignored)
    return {k: dict(config[k]) for k in keys if k in config}


def _update_of(entry: dict[str, Any], source: Path, n: int) -> dict[str, Any]:
    """The ``update`` spec at N = n of a tune-format file's ``samples`` entry."""
    return _config_of(entry, source, n).get("update", {})


#: The sections of a learned run's ``learned.yaml`` its cells take.
LEARNED_KEYS = ("controller", "sampler", "update")


def load_presets(path: str | Path | None) -> dict[str, Any]:
    """The presets file as a dict (empty without one)."""
    return (load_yaml(path) or {}) if path else {}


def rule_specs(args, samples: list[int]) -> dict[str, dict[int, dict[str, Any]]]:
    """Rule name -> N -> that cell's config sections over the shared config: ``update``
    (the full spec) and, for a learned run, its ``controller`` and ``sampler``."""
    presets: dict[str, Any] = {}
    base = Path(".")
    if args.presets:
        base = Path(args.presets).parent
        presets = load_presets(args.presets).get("rules", {}) or {}
    # Every installed rule runs: through its preset entries when it has any, else at its
    # defaults.
    covered = {(p or {}).get("name", key) for key, p in presets.items()}
    names = ([r.strip() for r in args.rules.split(",") if r.strip()] if args.rules else None) or [
        *presets,
        *(r for r in classical_rules() if r not in covered),
    ]
    specs: dict[str, dict[int, dict[str, Any]]] = {}
    from l2o import registry

    installed = registry.available("updates")
    for name in names:
        params = dict(presets.get(name) or {})
        rule = params.pop("name", name)
        if rule not in installed:
            raise ConfigError(
                f"--rules: unknown update rule {rule!r}; installed: {', '.join(installed)}"
            )
        tuned = params.pop("tuned", None)
        params.pop("grid", None)  # l2o tune's search space, not a parameter
        per_n = params.pop("samples", None) or {}
        specs[name] = {}
        for n in samples:
            spec = {"name": rule, **params, **(per_n.get(n) or {})}
            if tuned is not None:
                path = Path(tuned) if Path(tuned).is_absolute() else base / tuned
                spec = {**spec, **_update_of(load_yaml(path), path, n)}
            specs[name][n] = {"update": spec}
    for learned in args.learned:
        path = Path(learned)
        data = load_yaml(path)
        name = f"learned-{path.resolve().parent.name}"
        trained = [n for n in samples if n in data.get("samples", {})]
        if not trained:
            raise ConfigError(f"--learned: {path} has none of the sample counts {samples}")
        specs[name] = {n: _config_of(data, path, n, LEARNED_KEYS) for n in trained}
    return specs


def cell_config(
    shared: dict[str, Any], name: str, sections: dict, n: int, episodes: int, split: str
) -> dict[str, Any]:
    """The raw config of one cell: the shared config with this rule's ``sections`` (see
    :func:`rule_specs`), as a one-method eval."""
    from l2o.api import merge

    # Merged as l2o merges configs: the shared update's parameters stay when the rule is
    # the same one (e.g. MPPI's cost normalisation), and are dropped when it is another.
    raw = merge(shared, sections)
    raw["eval"] = {
        "samples": [n],
        "episodes": episodes,
        "split": split,
        "methods": {name: {"tuned": None}},
        "tuned": None,
    }
    return raw


#: The parts of a cell's config its eval.json records, so a changed preset reruns it.
CELL_KEYS = ("update", "controller", "sampler")


def stale_keys(stored: dict, raw: dict, episodes: int, split: str) -> list[str]:
    """What of a stored cell differs from the cell about to run (empty: reuse it). Keys a
    cell file does not record are not compared."""
    stale = [k for k in CELL_KEYS if k in stored and stored[k] != raw.get(k)]
    if stored.get("split") != split:
        stale.append("split")
    if any(r.get("episodes") != episodes for r in stored.get("rows", [])):
        stale.append("episodes")
    return stale


def run_cell(raw: dict[str, Any], name: str, show_progress: bool, command: str) -> dict:
    """One cell's eval.json (its rows plus the :data:`CELL_KEYS` it ran with)."""
    from l2o.api import experiment_config
    from l2o.eval.evaluate import evaluate

    results = evaluate(experiment_config(raw), None, show_progress, command)
    for key in CELL_KEYS:
        results[key] = raw.get(key)
    return results


def combine(cells: list[dict], command: str = "") -> dict[str, Any]:
    """One results dict holding every cell's rows (the first cell's task, split and machine;
    ``command``, the bench's; each cell's eval.json keeps its own command and date)."""
    first = cells[0]
    keys = ("task", "task_version", "split", "seed", "machine", "date")
    return {
        **{k: first.get(k) for k in keys},
        "command": command,
        "rows": [row for cell in cells for row in cell["rows"]],
        "updates": {
            f"{cell['rows'][0]['method']}@{cell['rows'][0]['num_samples']}": cell.get("update")
            for cell in cells
        },
    }


def rules_table(results: dict[str, Any]) -> str:
    """Markdown: one row per rule, one column per N: success % [Wilson 95 %], ms/step."""
    from l2o.eval.significance import wilson_interval

    rows = results["rows"]
    rules = list(dict.fromkeys(r["method"] for r in rows))
    samples = sorted({r["num_samples"] for r in rows}, reverse=True)
    cell = {(r["method"], r["num_samples"]): r for r in rows}
    header = ["rule"] + [f"N={n}: success % [95 % CI], ms/step" for n in samples]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for rule in rules:
        out = [rule]
        for n in samples:
            r = cell.get((rule, n))
            if r is None:
                out.append("-")
                continue
            low, high = wilson_interval(int(r["successes"]), int(r["episodes"]))
            out.append(
                f"{100 * r['success_rate']:.1f} [{100 * low:.1f}, {100 * high:.1f}], "
                f"{r['step_time_ms']:.2f}"
            )
        lines.append("| " + " | ".join(out) + " |")
    return "\n".join(lines)


def run(args) -> int:
    from l2o.api import load_config, merge
    from l2o.eval.cells import Cell, run_cells
    from l2o.eval.report import plot
    from l2o.eval.samples import parse_samples

    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    backend = backend_of(args)
    samples = parse_samples(args.samples)
    shared = load_config(args.task, list(args.overrides))
    shared_per_n = load_presets(args.presets).get("shared", {}) or {}
    specs = rule_specs(args, samples)
    out = Path(args.out)
    command = getattr(args, "command_line", "")
    # Progress bars of parallel cells would interleave: only a serial run shows one.
    progress = not args.no_progress and not backend.parallel
    cells: list[dict | None] = []
    pending: list[Cell] = []
    slots: list[int] = []  # pending[i]'s place in cells
    sizes: list[int] = []  # pending[i]'s N
    for name, per_n in specs.items():
        for n, sections in per_n.items():
            path = out / name / f"N{n}" / "eval.json"
            per_n_shared = merge(shared, shared_per_n.get(n) or {})
            raw = cell_config(per_n_shared, name, sections, n, args.episodes, args.split)
            if path.is_file():
                stored = json.loads(path.read_text())
                stale = stale_keys(stored, raw, args.episodes, args.split)
                if not stale:
                    logger.info("%s N=%d: reading %s", name, n, path)
                    cells.append(stored)
                    continue
                logger.warning("%s N=%d: rerunning %s (its %s differ)", name, n, path, stale)
            slots.append(len(cells))
            sizes.append(n)
            cells.append(None)
            pending.append(Cell(path, run_cell, (raw, name, progress, command), f"{name} N={n}"))

    def report(cell: Cell, result: dict) -> None:
        row = result["rows"][0]
        print(
            f"{cell.label}: success {100 * row['success_rate']:.1f}% "
            f"({row['successes']}/{row['episodes']}), {row['step_time_ms']:.2f} ms/step",
            flush=True,
        )

    # Cheapest (fewest samples) first, so an interrupted run leaves whole columns; the
    # table keeps the rules' order.
    order = sorted(range(len(pending)), key=lambda i: sizes[i])
    if getattr(args, "table_only", False):
        for i in order:
            logger.warning("%s: not run (--table-only)", pending[i].label)
        order = []
    done = run_cells([pending[i] for i in order], backend, report)
    for i, result in zip(order, done):
        cells[slots[i]] = result
    cells = [c for c in cells if c is not None]
    if not cells:
        raise ConfigError(f"--table-only: no finished cell under {out}")
    results = combine(cells, command)
    out.mkdir(parents=True, exist_ok=True)
    (out / "rules.json").write_text(json.dumps(results, indent=2))
    table = rules_table(results)
    note = (
        f"Task `{results['task_version']}`, {results['split']} seed {results['seed']}, "
        f"{cells[0]['rows'][0]['episodes']} episodes per cell, the same sampler and "
        f"seed for every classical rule at each N (a learned rule: its own trained "
        f"sampler). Command: `{command}`. Machine: {results['machine']}."
    )
    (out / "rules.md").write_text(table + "\n\n" + note + "\n")
    plot(results, out / "rules_success_vs_samples.png")
    plot(results, out / "rules_success_vs_time.png", x="step_time_ms")
    print(table)
    print(note)
    print(f"wrote {out / 'rules.md'}, {out / 'rules.json'} and two plots")
    return 0
