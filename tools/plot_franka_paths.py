"""Plot end-effector paths of a few Franka Reacher episodes in 3D (start, goal, path).

Usage: ``python tools/plot_franka_paths.py --samples 64 --episodes 4 --out franka_paths.png``
(MPPI from the built-in franka_reacher config, against the MuJoCo plant).
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from l2o.api import build_controller  # noqa: E402
from l2o.eval.rollout import run_episodes  # noqa: E402
from l2o.registry import load  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=None, help="episode seed (default: test seed)")
    p.add_argument("--out", default="franka_paths.png")
    args = p.parse_args(argv)
    cls = load("tasks", "franka_reacher")
    task = cls(cls.make_config({"episode_length": args.steps}))
    ctrl = build_controller("franka_reacher", num_samples=args.samples)  # the built-in config
    seed = task.seeds.test if args.seed is None else args.seed
    episode, _ = run_episodes(ctrl, task, args.episodes, seed, record=("ee_pos", "goal"))
    ee = episode["record"]["ee_pos"]  # (B, T + 1, 3)
    goal = episode["record"]["goal"][:, 0]
    success = task.success(episode)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for i in range(ee.shape[0]):
        path = ee[i].numpy()
        (line,) = ax.plot(
            *path.T, lw=1.5, label=f"episode {i} ({'reached' if success[i] else 'missed'})"
        )
        ax.scatter(*goal[i].numpy(), marker="*", s=120, color=line.get_color())
    ax.scatter(*ee[0, 0].numpy(), marker="o", s=60, color="k", label="start")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{task.version}: MPPI, N = {args.samples} (stars: goals)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}; final distances (m): {task.final_distance(episode).numpy().round(3)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
