"""``l2o tune CONFIG [--samples 8,4,2] [--out tuned.yaml] [key=value ...]``."""

from __future__ import annotations

from l2o.cli.eval_cmd import parse_samples


def add_parser(sub) -> None:
    p = sub.add_parser("tune", help="grid-search MPPI per sample count on validation episodes")
    p.add_argument("config", help="YAML file or built-in config name")
    p.add_argument("overrides", nargs="*", help="key=value config overrides")
    p.add_argument("--samples", help="comma-separated sample counts (default: tune.samples)")
    p.add_argument("--episodes", type=int, help="validation episodes per grid point")
    p.add_argument("--out", help="tuned-parameters YAML to write (default: tune.output)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from l2o.api import experiment_config
    from l2o.eval.tune import tune, write_tuned

    overrides = list(args.overrides)
    if args.samples:
        overrides.append(f"tune.samples=[{','.join(map(str, parse_samples(args.samples)))}]")
    if args.episodes is not None:
        overrides.append(f"tune.episodes={args.episodes}")
    if args.out:
        overrides.append(f"tune.output={args.out}")
    config = experiment_config(args.config, overrides)
    command = args.command_line
    result = tune(config, not args.no_progress, command)
    path = write_tuned(result, config.tune.get("output", "tuned.yaml"))
    for n, entry in result["samples"].items():
        print(f"N={n}: {entry['config']}  validation success {100 * entry['success_rate']:.1f}%")
    print(f"wrote {path}")
    return 0
