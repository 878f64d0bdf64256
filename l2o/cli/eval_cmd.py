"""``l2o eval CONFIG [--samples 8,4,2] [key=value ...]``."""

from __future__ import annotations

from pathlib import Path

from l2o.config import ConfigError
from l2o.eval.samples import parse_samples

__all__ = ["PRECEDENCE", "add_parser", "config_dir", "parse_samples", "run"]

PRECEDENCE = (
    "Precedence, lowest first: built-in defaults < the config file < its tuned per-N values "
    "(eval.tuned) < a method's eval.methods entries < these key=value overrides, which apply "
    "to every method at every N. Naming a component (update.name=cem) starts it from that "
    "component's defaults (the file's and tuned values for it are dropped)."
)


def config_dir(source: str) -> Path | None:
    """:func:`l2o.api.config_dir` (imported on use: building the parser loads no torch)."""
    from l2o.api import config_dir as folder

    return folder(source)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "eval",
        help="success rate vs number of samples on the test episodes",
        description="Success rate vs number of samples on the test episodes. " + PRECEDENCE,
    )
    p.add_argument("config", help="YAML file or built-in config name (e.g. cartpole)")
    p.add_argument(
        "overrides", nargs="*", help="key=value config overrides (win over tuned values)"
    )
    p.add_argument("--samples", help="comma-separated sample counts (default: eval.samples)")
    p.add_argument("--episodes", type=int, help="episodes per sample count (default 30)")
    p.add_argument("--methods", help="comma-separated subset of eval.methods to run")
    p.add_argument("--out", help="output directory (default: OUTPUT_DIR/eval_<task>)")
    p.add_argument(
        "--seed",
        type=int,
        help="run the episodes of this seed instead of the split's frozen one; the results "
        "name their split '<split>+seed=S', so reports never pair them with the frozen set",
    )
    p.add_argument(
        "--pretrained",
        nargs="?",
        const=True,
        metavar="NAME",
        help="evaluate the learner shipped with l2o for this preset (or for preset NAME) "
        "as the method l2o, instead of a training run's learned.yaml",
    )
    p.add_argument(
        "--record",
        action="store_true",
        help="also write every episode's plant states (eval_states.safetensors), which "
        "l2o viz --replay shows",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def check_out_dir(path: Path, option: str) -> Path:
    """``path`` unless it names something that is not a directory (a ConfigError)."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option}: {path} exists and is not a directory")
    return path


def run(args) -> int:
    from l2o.api import check_device, experiment_config
    from l2o.eval.evaluate import evaluate
    from l2o.eval.report import provenance, table, write_all

    overrides = list(args.overrides)
    if args.samples:
        overrides.append(f"eval.samples=[{','.join(map(str, parse_samples(args.samples)))}]")
    if args.episodes is not None:
        overrides.append(f"eval.episodes={args.episodes}")
    config = experiment_config(args.config, overrides)
    check_device(config.device, available=True)
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed: expected a seed >= 0, got {args.seed}")
    pretrained = None
    if args.pretrained:
        from l2o.pretrained import apply_pretrained, fingerprint

        pretrained = Path(args.config).stem if args.pretrained is True else args.pretrained
        config.eval = apply_pretrained(config.eval, pretrained)
        pretrained = fingerprint(pretrained)
    if args.out:
        check_out_dir(Path(args.out), "--out")
    if args.methods:
        wanted = [m.strip() for m in args.methods.split(",") if m.strip()]
        methods = config.eval.get("methods", {"mppi": {}})
        unknown = [m for m in wanted if m not in methods]
        if unknown:
            raise ConfigError(
                f"--methods: unknown method {unknown[0]!r}; config has {', '.join(methods)}"
            )
        config.eval["methods"] = {m: methods[m] for m in wanted}
    command = args.command_line
    results = evaluate(
        config,
        config_dir(args.config),
        not args.no_progress,
        command,
        list(args.overrides),
        seed=args.seed,
        record=args.record,
    )
    results["config"] = args.config
    if pretrained is not None:
        results["pretrained"] = pretrained
    out = check_out_dir(
        Path(args.out or Path(config.output_dir) / f"eval_{results['task']}"), "--out"
    )
    if args.record:
        from l2o.viz.recorded import write_states

        results["states_file"] = write_states(results["rows"], out).name
    paths = write_all(results, out)
    print(table(results))
    print(provenance(results))
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    if len({r["method"] for r in results["rows"]}) > 1:
        print(f"Table 2 (trajectory statistics): l2o report table2 {out}")
        print(f"Paired comparison (Wilson CIs, McNemar p): l2o report compare {out}")
    return 0
