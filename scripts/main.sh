#!/usr/bin/env bash
# Fresh-machine main job (the README's first command): install l2o, train the learned
# optimizer for Cartpole with DAgger on the compute-matched default config, then evaluate
# tuned MPPI and the learned optimizer side by side on the 30 test episodes.
# Results: runs/train_cartpole_l2o/ (checkpoints, loss curve) and runs/eval_cartpole/
# (Table 1, plots, and compare_l2o_vs_mppi.md: Wilson intervals and McNemar p per N).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q -c constraints.txt -e ".[franka]"
l2o --threads 2 train cartpole_l2o "$@"
l2o eval cartpole_l2o --methods mppi,l2o
l2o report compare runs/eval_cartpole  # the same episodes, paired: is L2O above MPPI beyond chance?
