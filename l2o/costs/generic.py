"""Task-independent cost terms."""

from __future__ import annotations

from dataclasses import dataclass

from l2o.costs.base import Cost


@dataclass
class ControlEffortConfig:
    """Parameters of :class:`ControlEffortCost`."""

    smoothness: float = 0.0
    """Weight of squared differences between consecutive actions (on top of the effort)."""


class ControlEffortCost(Cost):
    """Squared action magnitude per step, plus optional squared action differences."""

    Config = ControlEffortConfig

    def running(self, states, actions, context):
        effort = actions.pow(2).sum(-1)  # (B, N, H)
        if self.config.smoothness:
            diff = actions.diff(dim=2).pow(2).sum(-1)
            effort[:, :, 1:] += self.config.smoothness * diff
        return effort
