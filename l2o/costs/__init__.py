"""Cost terms, combined by weights into the total cost of each sample."""

from l2o.costs.base import Cost, WeightedSum

__all__ = ["Cost", "WeightedSum"]
