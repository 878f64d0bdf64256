"""Plot end-effector paths of a few Franka episodes in 3D: a thin wrapper around
``l2o plot paths`` (:mod:`l2o.eval.paths`), kept for old instructions.

Usage: ``python tools/plot_franka_paths.py --samples 64 --episodes 4 --out franka_paths.png``
runs ``l2o plot paths franka_reacher --methods mppi@64 --episodes 0,1,2,3 --out ...``
(tuned MPPI from the built-in config, against the MuJoCo plant). For several methods in
the same episodes use the command itself, e.g.
``l2o plot paths franka_reacher_l2o --methods mppi@64,mppi@16,l2o@16 --episodes 0,1,2``.
"""

from __future__ import annotations

import argparse

from l2o.cli import main as l2o_main


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="franka_reacher")
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--out", default="franka_paths.png")
    args = p.parse_args(argv)
    return l2o_main(
        [
            "plot",
            "paths",
            args.config,
            "--methods",
            f"mppi@{args.samples}",
            "--episodes",
            ",".join(str(k) for k in range(args.episodes)),
            "--out",
            args.out,
        ]
    )


if __name__ == "__main__":
    raise SystemExit(main())
