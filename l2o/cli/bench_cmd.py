"""``l2o bench NAME [...]``: runs a benchmark module from :data:`l2o.bench.BENCHMARKS`."""

from __future__ import annotations

import importlib


def add_parser(sub) -> None:
    from l2o.bench import BENCHMARKS

    p = sub.add_parser("bench", help="time the MPC step (see docs/benchmarks.md)")
    bench_sub = p.add_subparsers(dest="benchmark", metavar="NAME")
    for name, module_name in BENCHMARKS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue
            raise
        bp = bench_sub.add_parser(name, help=(module.__doc__ or "").strip().splitlines()[0])
        module.add_arguments(bp)
        bp.set_defaults(func=module.run)
    p.set_defaults(func=lambda args: p.print_help() or 2)
