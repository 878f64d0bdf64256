"""Update rules: how the control distribution moves given the sampled costs."""

from l2o.updates.base import UpdateResult, UpdateRule

__all__ = ["UpdateRule", "UpdateResult"]
