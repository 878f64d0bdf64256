"""Plot the step gain of MPPI and of trained learners against the sample count.

Reads the ``--json`` files of ``tools/imitation_probe.py`` (one per learner sample count
M; each holds M-sample MPPI, MPPI with more of the expert's samples, and the learner)
and draws, per task, MPPI's gain at temperature 0.01 as a line over the sample counts
and each learner's gain as a marker at its M. A learner above the line at its M takes
more of the expert's step than MPPI there (README, "What the learned step is made of").

Usage: ``python tools/plot_step_gain.py OUT.png "Franka Obstacles=a.json,b.json" "Franka
Reacher=c.json"``
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MPPI = re.compile(r"MPPI\((\d+)\), T = 0.01$")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("tasks", nargs="+", help='"label=probe.json,probe.json,..."')
    args = parser.parse_args()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for color, spec in zip(("tab:blue", "tab:orange", "tab:green", "tab:red"), args.tasks):
        label, files = spec.split("=", 1)
        mppi, learners = {}, {}
        for f in files.split(","):
            data = json.loads(Path(f).read_text())
            for name, row in data["rules"].items():
                hit = MPPI.match(name)
                if hit:
                    mppi[int(hit.group(1))] = row["gain"]
                elif name == "trained learner":
                    learners[data["m"]] = row["gain"]
        ms = sorted(mppi)
        ax.plot(ms, [mppi[m] for m in ms], "--o", color=color, label=f"{label}: MPPI (T 0.01)")
        lm = sorted(learners)
        ax.plot(
            lm,
            [learners[m] for m in lm],
            "*",
            ms=14,
            color=color,
            label=f"{label}: learner at its M",
        )
    ax.set_xscale("log", base=2)
    ax.set_xlabel("samples M")
    ax.set_ylabel("step gain <s, e> / <e, e>")
    ax.set_title("How much of the 512 / 64-sample expert's step a rule takes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
