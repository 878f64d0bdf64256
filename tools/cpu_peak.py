"""The CPU's measured FP32 peak: MKL's sgemm (torch.mm) on 1 and on all usable threads.

The rollout kernels' GFLOP/s in docs/benchmarks.md are compared with this figure. Writes
``results/bench/cpu_peak.json`` (or ``--out``): per thread count the median GFLOP/s of
``--reps`` products of two 2048 x 2048 float32 matrices (2 n^3 operations each).

Usage: ``python tools/cpu_peak.py [--reps 20] [--out results/bench/cpu_peak.json]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from datetime import datetime, timezone

import torch

from l2o.eval.provenance import cpu_model, numerics_key


def gflops(threads: int, n: int = 2048, reps: int = 20) -> float:
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    out = torch.empty(n, n)
    for _ in range(3):
        torch.mm(a, b, out=out)
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        torch.mm(a, b, out=out)
        times.append(time.perf_counter() - start)
    return 2 * n**3 / statistics.median(times) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20)
    parser.add_argument("--out", default="results/bench/cpu_peak.json")
    args = parser.parse_args()
    cores = len(os.sched_getaffinity(0))
    record = {
        "benchmark": "cpu_peak",
        "what": "median GFLOP/s of torch.mm on two 2048 x 2048 float32 matrices (MKL sgemm)",
        "cpu": cpu_model(),
        "numerics": numerics_key(),
        "cores": cores,
        "load_before": os.getloadavg()[0],
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "gflops": {str(t): round(gflops(t, reps=args.reps), 1) for t in sorted({1, cores})},
    }
    with open(args.out, "w") as f:
        json.dump(record, f, indent=1)
        f.write("\n")
    print(json.dumps(record["gflops"]))


if __name__ == "__main__":
    main()
