"""Behaviour cloning: fit the learned update to expert-only data (the paper's first try).

The same pipeline as :mod:`l2o.trainers.dagger` with no DAgger iterations: the expert
alone drives ``bootstrap_episodes`` episodes, and the network is fitted once on their rows.
The learner then acts on states its own mistakes lead to, which the expert never visited
(covariate shift) -- what the paper reports as the reason to use DAgger. Give it as many
episodes as the DAgger run collects in all (bootstrap + K * R) for a data-matched contrast.
"""

from __future__ import annotations

from dataclasses import dataclass

from l2o.trainers.dagger import DAggerTrainer, ImitationConfig


@dataclass
class BCConfig(ImitationConfig):
    """Parameters of :class:`BCTrainer` (those of :class:`ImitationConfig`)."""


class BCTrainer(DAggerTrainer):
    """Expert data only: bootstrap, then one fit (iteration 0 of DAgger)."""

    Config = BCConfig
    label = "bc"

    def iteration_episodes(self) -> list[int]:
        return []
