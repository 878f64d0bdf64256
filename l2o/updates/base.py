"""The UpdateRule interface: (shifted distribution, sample costs, samples) -> new distribution.

The control distribution is a diagonal Gaussian per time step: ``mean`` and ``cov`` (the
per-step variances) of shape (B, H, A). Every rule is a TensorDict module; its tensor-level
:meth:`UpdateRule.update` is also public, for hot loops.

Safety is shared by all rules (built-ins and plugins alike): a sample whose cost is NaN or
infinite is passed to :meth:`UpdateRule._update` with cost +inf (it must get zero weight,
and its controls, which may be NaN, must not reach the result);
an environment with no finite sample, or whose rule output has a non-finite entry, keeps
its shifted distribution (and recurrent state), and the event is reported in
``all_nonfinite`` (counted by ``l2o eval``), so no update ever emits a NaN action and no
fallback goes unreported.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import ClassVar, NamedTuple

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from l2o.component import Component
from l2o.mpc_step import constant, nonfinite


def _nonfinite_rows(mean: torch.Tensor, cov: torch.Tensor) -> torch.Tensor:
    """(B,) bool: ``mean`` or ``cov`` (each (B, ...)) has a non-finite entry in that row.

    On the CPU (same shape and float32/float64 dtype) from one sum per row of
    ``mean * 0 + cov * 0``: each term is +-0 where finite and NaN elsewhere, so the sum is
    +-0 exactly when all are finite (no overflow is possible), in four ops where the two
    ``isfinite(...).all`` take a dozen.
    """
    zero = constant(0.0, mean)
    if (
        not isinstance(zero, torch.Tensor)
        or mean.shape != cov.shape
        or mean.dtype != cov.dtype
        or mean.dim() < 2
    ):
        return ~(torch.isfinite(mean).flatten(1).all(-1) & torch.isfinite(cov).flatten(1).all(-1))
    probe = torch.addcmul(torch.mul(mean, zero), cov, zero)
    return probe.sum(tuple(range(1, mean.dim()))) != zero


class UpdateResult(NamedTuple):
    """What an update returns. Shapes: B envs, H horizon, A action dim."""

    mean: torch.Tensor
    """New mean, (B, H, A)."""
    cov: torch.Tensor
    """New diagonal covariance, (B, H, A)."""
    all_nonfinite: torch.Tensor
    """(B,) bool: no sample had a finite cost, or the rule's new mean or covariance had a
    non-finite entry, so the shifted distribution was kept."""
    state: TensorDictBase | None = None
    """The rule's own recurrent state (e.g. momentum), batch (B,), or None."""


class UpdateRule(Component, TensorDictModuleBase):
    """Base of update rules.

    Args:
        config: the subclass's ``Config`` instance, a mapping of its fields, or None (the
            defaults); subclasses always receive the instance (:class:`l2o.component.Component`).
        num_samples: N, the number of candidate samples the rule will receive (a learned
            rule is trained for one N; hand-designed rules accept any N).
        horizon: H.
        action_dim: A.

    TensorDict keys (configurable through ``in_keys``/``out_keys`` order):
        in: ``shifted_mean`` (B, H, A), ``shifted_cov`` (B, H, A), ``costs`` (B, N),
        ``samples`` (B, N, H, A), and ``update_state`` when the rule is recurrent;
        out: ``mean``, ``cov``, ``all_nonfinite`` (B,), and ``update_state``.
    """

    kind: ClassVar[str] = "updates"
    #: True for rules that accept any number of samples (False: trained for ``num_samples``).
    any_num_samples: ClassVar[bool] = True
    #: True when ``_update`` makes no host synchronisation (no ``.item()``, no Python
    #: branch on tensor values), so :class:`l2o.cuda_graph.CudaGraphController` can capture
    #: it in a CUDA graph; a plugin rule that syncs sets this to False.
    capturable: ClassVar[bool] = True

    def __init__(self, config, num_samples: int, horizon: int, action_dim: int):
        TensorDictModuleBase.__init__(self)
        self.config = config
        self.num_samples = num_samples
        self.horizon = horizon
        self.action_dim = action_dim
        self.in_keys = ["shifted_mean", "shifted_cov", "costs", "samples"]
        self.out_keys = ["mean", "cov", "all_nonfinite"]

    def initial_state(self, batch_size: int, device, dtype) -> TensorDictBase | None:
        """The rule's recurrent state at the start of an episode (None: stateless)."""
        return None

    @abstractmethod
    def _update(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        samples: torch.Tensor,
        state: TensorDictBase | None,
    ) -> tuple[torch.Tensor, torch.Tensor, TensorDictBase | None]:
        """The rule itself. Non-finite costs arrive as +inf; at least one is finite per env.

        Args:
            mean: shifted mean, (B, H, A).
            cov: shifted diagonal covariance, (B, H, A).
            costs: total cost per sample, (B, N).
            samples: the control sequences those costs belong to, (B, N, H, A).
            state: recurrent state or None.
        Returns:
            new mean (B, H, A), new covariance (B, H, A), new state (or None).
        """

    def update(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        samples: torch.Tensor,
        state: TensorDictBase | None = None,
    ) -> UpdateResult:
        """Safe update: see the module docstring. Shapes as in :meth:`_update`."""
        none_finite = None
        if (
            costs.is_cpu
            and costs.numel()
            and not (costs.requires_grad and torch.is_grad_enabled())
            and math.isfinite(float(costs.sum()))
        ):
            # Every cost is finite (a sum is finite only then, and asking the host waits for
            # no device on the CPU; one that overflows takes the long way): the selections
            # below would copy the costs, in six ops where this is two.
            safe_costs = costs.clone()
        else:
            inf, zero = constant(torch.inf, costs), constant(0.0, costs)
            # the masks of what fails rather than of what holds: no negation is needed
            failing = nonfinite(costs)
            none_finite = failing.all(dim=-1)  # (B,)
            safe_costs = torch.where(failing, inf, costs)
            # An env without a finite sample gets zero costs so the rule's maths stays
            # finite; its result is discarded below.
            safe_costs = torch.where(none_finite[:, None], zero, safe_costs)
        new_mean, new_cov, new_state = self._update(mean, cov, safe_costs, samples, state)
        # Per env, on the device (no host sync): a rule that produced any non-finite entry
        # failed for that env as a whole, so it keeps the whole shifted distribution.
        failed = _nonfinite_rows(new_mean, new_cov)
        if none_finite is not None:
            failed = none_finite | failed
        keep = failed.view(failed.shape[0], 1, 1)
        new_mean = torch.where(keep, mean, new_mean)
        new_cov = torch.where(keep, cov, new_cov)
        if state is not None and new_state is not None:
            # An environment that kept its distribution keeps its recurrent state too
            # (e.g. momentum must not absorb a gradient computed from placeholder costs).
            usable = ~failed
            new_state = new_state.apply(
                lambda new, old: torch.where(
                    usable.reshape(-1, *([1] * (new.dim() - 1))), new, old
                ),
                state,
            )
        return UpdateResult(new_mean, new_cov, failed, new_state)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        mean_key, cov_key, costs_key, samples_key = self.in_keys[:4]
        out_mean, out_cov, out_flag = self.out_keys[:3]
        result = self.update(
            tensordict.get(mean_key),
            tensordict.get(cov_key),
            tensordict.get(costs_key),
            tensordict.get(samples_key),
            tensordict.get("update_state", None),
        )
        tensordict.set(out_mean, result.mean)
        tensordict.set(out_cov, result.cov)
        tensordict.set(out_flag, result.all_nonfinite)
        if result.state is not None:
            tensordict.set("update_state", result.state)
        return tensordict

    def check_num_samples(self, num_samples: int) -> None:
        """Raise ValueError when a rule trained for N samples is given another count."""
        if not self.any_num_samples and num_samples != self.num_samples:
            raise ValueError(
                f"{type(self).__name__} was built for {self.num_samples} samples, got {num_samples}"
            )
