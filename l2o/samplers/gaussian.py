"""Pseudo-random Gaussian perturbations (plain MPPI's sampler)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from l2o.samplers.base import Sampler


@dataclass
class GaussianConfig:
    """Parameters of :class:`GaussianSampler`."""

    fixed: bool = False
    """Draw once and reuse the set every step (True), or draw afresh each step (False)."""


class GaussianSampler(Sampler):
    """I.i.d. standard-normal perturbations from ``torch.randn``, (N, H, A)."""

    Config = GaussianConfig

    def __init__(self, config: GaussianConfig, num_samples, horizon, action_dim, seed=0):
        super().__init__(config, num_samples, horizon, action_dim, seed)
        self.fixed = config.fixed  # instance attribute shadows the class default

    def _generate(self, generator: torch.Generator) -> torch.Tensor:
        shape = (self.num_samples, self.horizon, self.action_dim)
        return torch.randn(shape, generator=generator, dtype=torch.float64)
