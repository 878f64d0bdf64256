"""``l2o tune CONFIG [--samples 8,4,2] [--out tuned.yaml] [--workers W] [key=value ...]``
and ``l2o tune TASK --presets RULES.yaml --out DIR`` (every rule with a grid)."""

from __future__ import annotations

from pathlib import Path

from l2o.cli.eval_cmd import parse_samples
from l2o.config import ConfigError


def add_parser(sub) -> None:
    from l2o.bench.rules import add_backend_arguments

    p = sub.add_parser("tune", help="search a rule's parameters per sample count on validation")
    p.add_argument("config", help="YAML file or built-in config name")
    p.add_argument("overrides", nargs="*", help="key=value config overrides")
    p.add_argument("--samples", help="comma-separated sample counts (default: tune.samples)")
    p.add_argument("--episodes", type=int, help="validation episodes per point")
    p.add_argument(
        "--out",
        help="tuned-parameters YAML to write (default: tune.output); with --presets, the "
        "folder that gets one YAML per rule",
    )
    p.add_argument(
        "--presets", help="rules presets YAML: tune each entry with a grid (l2o.eval.tune)"
    )
    p.add_argument("--rules", help="with --presets: comma-separated entries to tune")
    p.add_argument("--search", choices=["grid", "optuna"], help="default: tune.search")
    p.add_argument("--trials", type=int, help="points per N of an optuna search")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_backend_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from l2o.api import check_device, experiment_config
    from l2o.bench.rules import backend_of
    from l2o.eval.tune import tune, tune_rules, write_tuned

    backend = backend_of(args)
    overrides = list(args.overrides)
    if args.samples:
        overrides.append(f"tune.samples=[{','.join(map(str, parse_samples(args.samples)))}]")
    for key in ("episodes", "search", "trials"):
        if getattr(args, key) is not None:
            overrides.append(f"tune.{key}={getattr(args, key)}")
    if args.rules and not args.presets:
        raise ConfigError("--rules: names entries of a --presets file; pass --presets too")
    if args.out and not args.presets:
        overrides.append(f"tune.output={args.out}")
    config = experiment_config(args.config, overrides)
    grid = config.tune.get("grid") or {}
    for text in args.overrides:
        key = text.split("=", 1)[0]
        if key in grid and not args.presets:
            raise ConfigError(
                f"{key}: set by the override {text!r} and searched by tune.grid.{key}; "
                f"drop one (e.g. tune.grid.{key}=[value])"
            )
    check_device(config.device, available=True)
    command = args.command_line
    if args.presets:
        if not args.out:
            raise ConfigError("--out: with --presets, name the folder for the per-rule YAMLs")
        out = Path(args.out)
        if out.is_file():
            raise ConfigError(f"--out: {out} is a file; with --presets name a folder")
        names = [r.strip() for r in args.rules.split(",") if r.strip()] if args.rules else None
        results = tune_rules(
            config, args.presets, names, out, not args.no_progress, command, backend
        )
        for name, result in results.items():
            path = write_tuned(result, out / f"{name}.yaml")
            for n, entry in result["samples"].items():
                print(
                    f"{name} N={n}: {entry['params']}  validation success "
                    f"{100 * entry['success_rate']:.1f}%"
                )
            print(f"wrote {path}")
        return 0
    output = Path(config.tune.get("output", "tuned.yaml"))
    if output.is_dir():
        raise ConfigError(f"tune.output: {output} is a directory; name the YAML file to write")
    result = tune(config, not args.no_progress, command, backend)
    path = write_tuned(result, output)
    for n, entry in result["samples"].items():
        print(f"N={n}: {entry['config']}  validation success {100 * entry['success_rate']:.1f}%")
    print(f"wrote {path}")
    return 0
