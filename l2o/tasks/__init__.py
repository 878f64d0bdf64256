"""Tasks: plant, model, costs, distributions, success criterion, frozen seeds."""

from l2o.tasks.base import Seeds, Task

__all__ = ["Task", "Seeds"]
