"""Trainers: DAgger, behaviour cloning, RL, ... (each an ``l2o.trainers`` plugin)."""

from l2o.trainers.base import Trainer

__all__ = ["Trainer"]
