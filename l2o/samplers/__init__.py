"""Samplers: standard-normal perturbation sets (N, H, A), fixed or fresh each step."""

from l2o.samplers.base import Sampler

__all__ = ["Sampler"]
