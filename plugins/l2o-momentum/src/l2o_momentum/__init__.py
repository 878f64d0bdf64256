"""MPPI with first-order momentum: heavy-ball and Adam moments on the MPPI gradient.

The paper reads MPPI as mirror descent: with sample weights ``w = softmax(-C / lambda)``
(B, N), one MPPI step is ``mu = mu~ - gamma * g`` with the *MPPI gradient*

    g = mu~ - sum_i w_i U_i                                   (B, H, A)

Hand-designed first-order methods reuse past gradients instead of only the current one:

* ``mppi_momentum`` (heavy ball): ``v = beta v + g``, ``mu = mu~ - lr v``.
  With ``beta = 0`` and ``lr = gamma`` it is exactly MPPI.
* ``mppi_adam`` (Adam): ``m = b1 m + (1 - b1) g``, ``s = b2 s + (1 - b2) g^2``,
  ``mu = mu~ - lr m_hat / (sqrt(s_hat) + eps)`` with bias-corrected moments.

The moments are the rule's recurrent state (:meth:`UpdateRule.initial_state`, the
``state`` argument): a TensorDict of batch (B,) with ``m``/``v`` (B, H, A) and the step
count ``t`` (B,). The controller shifts its mean by one step after every control step,
so the moments are shifted the same way on the next update (``shift_state``): the moment
of planned step h+1 becomes that of step h, and the new last step starts at zero.

The covariance is left as given (these rules move the mean only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase

from l2o.config import ConfigError
from l2o.shift import shift
from l2o.updates.base import UpdateRule
from l2o.updates.mppi import softmax_weights

__all__ = ["MomentumConfig", "MomentumMPPIUpdate", "AdamConfig", "AdamMPPIUpdate", "mppi_gradient"]
__version__ = "0.1.0"


def mppi_gradient(
    mean: torch.Tensor,
    costs: torch.Tensor,
    samples: torch.Tensor,
    temperature: float,
    normalize: Literal["none", "minmax", "std"] = "none",
) -> torch.Tensor:
    """g = mu~ - sum_i w_i U_i: mean (B, H, A), costs (B, N), samples (B, N, H, A) -> (B, H, A).

    +inf costs (how the base class passes NaN/inf ones) get weight exactly 0.
    """
    w = softmax_weights(costs, temperature, normalize)[:, :, None, None]
    return mean - (w * samples).sum(1)


@dataclass
class MomentumConfig:
    """Parameters of :class:`MomentumMPPIUpdate`."""

    temperature: float = 1.0
    """lambda of the MPPI sample weights."""
    normalize_costs: Literal["none", "minmax", "std"] = "none"
    """Rescale each step's costs before the softmax, as in the built-in MPPI."""
    lr: float = 1.0
    """Step size on the velocity (gamma of MPPI when momentum is 0)."""
    momentum: float = 0.5
    """beta, the fraction of the previous velocity kept (0: plain MPPI)."""
    nesterov: bool = False
    """Step along ``g + beta v`` (Nesterov's look-ahead form) instead of ``v``."""
    shift_state: bool = True
    """Shift the velocity with the controller's warm start (see the module docstring)."""

    def __post_init__(self):
        if self.temperature <= 0:
            raise ConfigError(f"temperature must be > 0, got {self.temperature}")
        if self.lr <= 0:
            raise ConfigError(f"lr must be > 0, got {self.lr}")
        if not 0.0 <= self.momentum < 1.0:
            raise ConfigError(f"momentum must be in [0, 1), got {self.momentum}")


class _MomentBase(UpdateRule):
    """Shared state handling: zero moments at an episode's start, shifted every step."""

    moment_keys: tuple[str, ...] = ()

    def initial_state(self, batch_size: int, device, dtype) -> TensorDictBase:
        shape = (batch_size, self.horizon, self.action_dim)
        moments = {k: torch.zeros(shape, device=device, dtype=dtype) for k in self.moment_keys}
        moments["t"] = torch.zeros(batch_size, device=device, dtype=dtype)
        return TensorDict(moments, batch_size=[batch_size], device=device)

    def _state(self, state, mean: torch.Tensor) -> TensorDictBase:
        b = mean.shape[0]
        if state is None:  # called outside a controller: start from zero moments
            return self.initial_state(b, mean.device, mean.dtype)
        if not self.config.shift_state:
            return state
        # tail="zero": the plan's new last step has no history yet.
        shifted = {k: shift(state.get(k), "zero") for k in self.moment_keys}
        shifted["t"] = state.get("t")
        return TensorDict(shifted, batch_size=[b], device=mean.device)

    def _gradient(self, mean, costs, samples):
        return mppi_gradient(
            mean, costs, samples, self.config.temperature, self.config.normalize_costs
        )


class MomentumMPPIUpdate(_MomentBase):
    """Heavy-ball MPPI: ``v = beta v + g``, ``mu = mu~ - lr v``. Shapes as in UpdateRule."""

    Config = MomentumConfig
    moment_keys = ("v",)

    def _update(self, mean, cov, costs, samples, state):
        state = self._state(state, mean)
        g = self._gradient(mean, costs, samples)
        beta = self.config.momentum
        v = beta * state.get("v") + g
        step = g + beta * v if self.config.nesterov else v
        new_state = TensorDict({"v": v, "t": state.get("t") + 1}, batch_size=state.batch_size)
        return mean - self.config.lr * step, cov, new_state


@dataclass
class AdamConfig:
    """Parameters of :class:`AdamMPPIUpdate`."""

    temperature: float = 1.0
    """lambda of the MPPI sample weights."""
    normalize_costs: Literal["none", "minmax", "std"] = "none"
    """Rescale each step's costs before the softmax, as in the built-in MPPI."""
    lr: float = 0.5
    """Step size, in action units (Adam's steps are about lr per coordinate)."""
    beta1: float = 0.9
    """Decay of the first moment (mean of g)."""
    beta2: float = 0.999
    """Decay of the second moment (mean of g^2)."""
    eps: float = 1e-8
    """Added to sqrt(s_hat) so a zero gradient gives a zero step."""
    shift_state: bool = True
    """Shift the moments with the controller's warm start (see the module docstring)."""

    def __post_init__(self):
        if self.temperature <= 0:
            raise ConfigError(f"temperature must be > 0, got {self.temperature}")
        if self.lr <= 0 or self.eps <= 0:
            raise ConfigError(f"lr and eps must be > 0, got {self.lr}, {self.eps}")
        for name in ("beta1", "beta2"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ConfigError(f"{name} must be in [0, 1), got {getattr(self, name)}")


class AdamMPPIUpdate(_MomentBase):
    """Adam on the MPPI gradient, per planned step and control. Shapes as in UpdateRule."""

    Config = AdamConfig
    moment_keys = ("m", "v")

    def _update(self, mean, cov, costs, samples, state):
        c = self.config
        state = self._state(state, mean)
        g = self._gradient(mean, costs, samples)
        t = state.get("t") + 1  # (B,)
        m = c.beta1 * state.get("m") + (1 - c.beta1) * g
        v = c.beta2 * state.get("v") + (1 - c.beta2) * g**2
        # Bias correction per environment: each env's count starts at its own reset.
        m_hat = m / (1 - c.beta1**t)[:, None, None]
        v_hat = v / (1 - c.beta2**t)[:, None, None]
        new_mean = mean - c.lr * m_hat / (v_hat.sqrt() + c.eps)
        new_state = TensorDict({"m": m, "v": v, "t": t}, batch_size=state.batch_size)
        return new_mean, cov, new_state
