"""``l2o viz CONFIG [key=value ...]`` and ``l2o viz --replay eval.json --episode K``."""

from __future__ import annotations

import logging
import time

logger = logging.getLogger(__name__)


def add_parser(sub) -> None:
    p = sub.add_parser("viz", help="live 3D view of a controller (viser), or replay an episode")
    p.add_argument("config", nargs="?", help="YAML file or built-in config name")
    p.add_argument("overrides", nargs="*", help="key=value config overrides")
    p.add_argument("--learned", help="a trainer's learned.yaml: adds its rule to the dropdown")
    p.add_argument(
        "--compare",
        help="split view: a second copy running this update rule (a registered name, or "
        "'learned' for --learned's)",
    )
    p.add_argument("--episode", type=int, default=0, help="episode of the split (default 0)")
    p.add_argument("--split", default="test", choices=["test", "validation"])
    p.add_argument(
        "--rate",
        type=float,
        help="control steps per second (default: the task's real time; 0: as fast as it goes)",
    )
    p.add_argument("--top-k", type=int, default=8, help="rollouts drawn per copy (default 8)")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.add_argument("--replay", help="an eval.json: replay --episode of it")
    p.add_argument(
        "--method",
        help="with --replay: the eval's method, or two comma-separated for a split view "
        "(default: the first two at the sample count)",
    )
    p.add_argument("--samples", type=int, help="with --replay: the row's sample count")
    p.add_argument(
        "--step", type=int, default=0, help="with --replay: the time step shown first (default 0)"
    )
    p.add_argument("--host", default="127.0.0.1", help="loopback address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    p.add_argument("--headless", action="store_true", help="serve without opening a browser")
    p.add_argument(
        "--duration", type=float, default=0.0, help="stop after this many seconds (0: never)"
    )
    p.set_defaults(func=run)


def build_viewer(args):
    """The viewer that ``args`` ask for (not started)."""
    from l2o.config import ConfigError

    try:
        import viser  # noqa: F401
    except ModuleNotFoundError:
        raise ConfigError("l2o viz needs viser: pip install 'l2o-mpc[viz]'") from None
    if args.replay:
        from l2o.viz.replay import ReplayViewer

        methods = [m.strip() for m in args.method.split(",")] if args.method else None
        return ReplayViewer(
            args.replay,
            args.episode,
            methods,
            args.samples,
            args.host,
            args.port,
            args.top_k,
            start_step=args.step,
        )
    if not args.config:
        raise ConfigError("config: give a config (e.g. cartpole) or --replay eval.json")
    from l2o.api import experiment_config
    from l2o.config import to_dict
    from l2o.viz.app import Viewer
    from l2o.viz.runner import Runner, method_from_learned

    base = to_dict(experiment_config(args.config, args.overrides))
    methods = {}
    if args.learned:
        n = base["controller"].get("num_samples")
        methods["learned"] = method_from_learned(base, args.learned, n)
    first = Runner(base, label=base["update"]["name"], split=args.split, episode=args.episode)
    runners = [first]
    if args.compare:
        if args.compare in methods:
            other = methods[args.compare]
        else:
            other = {**base, "update": {"name": args.compare}}
        runners.append(Runner(other, args.compare, args.split, args.episode, task=first.task))
    rate = args.rate if args.rate is not None else real_time_rate(first.task)
    return Viewer(
        runners, args.host, args.port, args.top_k, methods, rate_hz=rate, paused=args.paused
    )


def real_time_rate(task) -> float:
    """Control steps per second of the task's plant (Cartpole 20, the Franka tasks 50)."""
    config = task.config
    dt = getattr(config, "control_dt", None) or getattr(getattr(config, "dynamics", None), "dt", 0)
    return 1.0 / dt if dt else 0.0


def run(args) -> int:
    viewer = build_viewer(args).start()
    url = f"http://{args.host}:{viewer.port}"
    print(f"l2o viz: serving {url}", flush=True)
    if not args.headless:
        import webbrowser

        webbrowser.open(url)
    try:
        end = time.monotonic() + args.duration if args.duration > 0 else None
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0
