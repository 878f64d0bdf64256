"""Closest approach to the goal per episode for tuned MPPI on Franka Reacher.

A calibration aid: prints, per sample count, the sorted per-episode minimum end-effector
distance to the goal (cm) and the success rate it would give at a few thresholds.

usage: python tools/reacher_min_distance.py TUNED_YAML {validation,test} N [N ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from l2o.api import build_controller, experiment_config, load_config, make_task, merge
from l2o.eval.evaluate import tuned_overrides
from l2o.eval.rollout import run_episodes


def main(tuned: str, split: str, sample_counts: list[int]) -> None:
    torch.set_num_threads(1)
    base = load_config("franka_reacher")
    for n in sample_counts:
        raw = merge(
            merge(base, tuned_overrides(Path(tuned), n)), {"controller": {"num_samples": n}}
        )
        cfg = experiment_config(raw)
        task = make_task(cfg)
        episode, _ = run_episodes(
            build_controller(cfg, task=task), task, 30, getattr(task.seeds, split)
        )
        closest = task.distances(episode).min(-1).values  # (B,) metres
        print(f"N={n} closest approach, cm:", sorted(round(float(d) * 100, 2) for d in closest))
        for threshold in (0.02, 0.03, 0.05):
            rate = (closest < threshold).float().mean().item() * 100
            print(f"    success at {threshold * 100:.0f} cm: {rate:.1f} %")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], [int(x) for x in sys.argv[3:]])
