"""Infeasible fraction of a Franka Obstacles split: IK lower bound and RRT-Connect bounds."""

import json
import sys

import torch

from l2o.tasks.franka_obstacles import FrankaObstaclesTask, feasibility_bounds, infeasible_fraction

torch.set_num_threads(1)
split, out = sys.argv[1], sys.argv[2]
task = FrankaObstaclesTask()
seed = task.generalization_seed if split == "generalization" else getattr(task.seeds, split)
frac, flags = infeasible_fraction(task, seed, 30)
doc = {"task_version": task.version, "split": split, "seed": seed}
doc.update(infeasible_fraction_ik=frac, flags=flags)
print(json.dumps(doc), flush=True)
with open(out, "w") as f:
    json.dump(doc, f, indent=1)
bounds = feasibility_bounds(task, seed, 30)
doc.update(bounds_lower=bounds.lower, bounds_upper=bounds.upper, status=bounds.status)
print(json.dumps(doc), flush=True)
with open(out, "w") as f:
    json.dump(doc, f, indent=1)
