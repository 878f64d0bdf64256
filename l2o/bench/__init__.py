"""Benchmarks run by ``l2o bench NAME``: each module has ``add_arguments(parser)`` and
``run(args) -> int``. Results go to the terminal and, with ``--out``, to a JSON file."""

from __future__ import annotations

#: Benchmark name -> module implementing it.
BENCHMARKS: dict[str, str] = {
    "cartpole": "l2o.bench.cartpole",
    "franka": "l2o.bench.franka",
    "collection": "l2o.bench.collection",
}
