"""MPPI as mirror descent (the paper's eq. MPPI_update with weights from eq. sample_weights)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from l2o.config import ConfigError
from l2o.mpc_step import constant, isfinite
from l2o.updates.base import UpdateRule


def softmax_weights(
    costs: torch.Tensor, temperature: float, normalize: Literal["none", "minmax", "std"] = "none"
) -> torch.Tensor:
    """w_i = exp(-C_i / lambda) / sum_j exp(-C_j / lambda), stable for any cost scale.

    Args:
        costs: (B, N); +inf entries get weight exactly 0.
        temperature: lambda > 0, a number or a tensor broadcasting with ``costs``.
        normalize: rescale costs per step first: "minmax" to [0, 1] over the finite costs,
            "std" by their standard deviation, "none" raw.
    Returns:
        weights (B, N), each row summing to 1.
    """
    if normalize != "none":
        finite = isfinite(costs)
        fill = torch.zeros_like(costs)
        big = torch.full_like(costs, torch.inf)
        low = torch.where(finite, costs, big).amin(-1, keepdim=True)
        high = torch.where(finite, costs, -big).amax(-1, keepdim=True)
        if normalize == "minmax":
            scale = (high - low).clamp_min(1e-12)
        else:
            count = finite.sum(-1, keepdim=True).clamp_min(1)
            centred = torch.where(finite, costs - low, fill)
            mean = centred.sum(-1, keepdim=True) / count
            var = torch.where(finite, (centred - mean) ** 2, fill).sum(-1, keepdim=True) / count
            scale = var.sqrt().clamp_min(1e-12)
        costs = torch.where(finite, (costs - low) / scale, costs)
    # softmax subtracts the row max of the logits (log-sum-exp) and maps -inf logits to 0.
    # c / -lambda is -c / lambda exactly (IEEE division is sign-symmetric), one pass fewer
    neg_temperature = constant(-temperature, costs)
    logits = costs / neg_temperature
    # On the CPU, asking the host waits for no device: where the logits' sum is finite so
    # is every logit (one whose sum overflows takes the long way), no row can overflow, so
    # the selection below is a copy of the logits and their softmax is the same, in a few
    # ops where the selection takes a dozen. Autograd keeps the selection (its backward
    # differs in the sign of zero gradients), as for a learned (tensor) temperature.
    tracked = costs.requires_grad or isinstance(temperature, torch.Tensor)
    if costs.is_cpu and not (tracked and torch.is_grad_enabled()):
        if math.isfinite(float(logits.sum())):
            return torch.softmax(logits, dim=-1)
    finite = isfinite(costs)
    inf = constant(torch.inf, costs)
    # A finite cost whose logit overflows (huge costs, tiny temperature) would make a row
    # all -inf and its weights NaN; such a row uses the costs less its minimum finite cost
    # (the best sample's logit is then 0). Selected per row on the device, so other rows
    # keep their exact weights.
    low = torch.where(finite, costs, inf).amin(-1, keepdim=True)
    shifted = (costs - low) / neg_temperature
    # a finite cost's logit is never NaN (temperature > 0), so non-finite means infinite
    overflow = (finite & torch.isinf(logits)).any(-1, keepdim=True)
    return torch.softmax(torch.where(overflow, shifted, logits), dim=-1)


_FUSED: list = []


def _fused_sum():
    """The process's :class:`~l2o.kernels.weighted_sum_warp.WeightedSum`, made on first use
    (imported then: Warp's start-up stays out of ``import l2o``)."""
    if not _FUSED:
        from l2o.kernels.weighted_sum_warp import WeightedSum

        _FUSED.append(WeightedSum())
    return _FUSED[0]


#: ``MPPIUpdate._work_rows`` when every row of the work buffer may hold non-zeros.
_ALL_ROWS = torch.empty(0, dtype=torch.long)


@dataclass
class MPPIConfig:
    """Parameters of :class:`MPPIUpdate`."""

    temperature: float = 1.0
    """lambda in the sample weights; small picks the best sample, large averages them."""
    step_size: float = 1.0
    """gamma_mu, mean step size (1 = classic MPPI)."""
    cov_step_size: float = 0.0
    """gamma_sigma, covariance step size (0 = fixed covariance, as in the paper)."""
    normalize_costs: Literal["none", "minmax", "std"] = "none"
    """Rescale each step's costs before the softmax (makes the temperature scale-free)."""
    min_cov: float = 1e-6
    """Floor on the adapted covariance (only used when cov_step_size > 0)."""

    def __post_init__(self):
        if not self.temperature > 0:  # `not >`: NaN fails too
            raise ConfigError(f"temperature must be > 0, got {self.temperature}")
        for name in ("step_size", "cov_step_size"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {value}")
        if not self.min_cov >= 0:
            raise ConfigError(f"min_cov must be >= 0, got {self.min_cov}")


class MPPIUpdate(UpdateRule):
    """mu = (1 - g_mu) mu~ + g_mu sum_i w_i U_i;
    Sigma = (1 - g_sigma) Sigma~ + g_sigma sum_i w_i (U_i - mu~)^2 (diagonal)."""

    Config = MPPIConfig
    #: The CPU work buffer of :meth:`_masked_product`, (B, N, H, A), kept between steps.
    _work: torch.Tensor | None = None
    #: Rows (indices into the B N rows of ``_work``, or :data:`_ALL_ROWS`) that may hold
    #: non-zeros; every other row of ``_work`` is +0.
    _work_rows: torch.Tensor | None = None

    def _masked_product(
        self, w: torch.Tensor, samples: torch.Tensor, used: torch.Tensor
    ) -> torch.Tensor:
        """``where(used, w * samples, 0)``, (B, N, H, A) from w, used (B, N, 1, 1).

        On the CPU a fresh tensor of this size (tens of MB at B = 128, N = 512) costs more
        in page faults than the arithmetic, so the product goes into a work buffer kept
        between steps (same values, same layout: the sum over N that follows is unchanged).
        Its rows of unused samples are +0; where few samples weigh (a low temperature) only
        their rows are multiplied and the previous step's rows cleared, else the product
        is taken in full and the other rows cleared (``masked_fill`` with a broadcast mask
        is several times slower than either). Elsewhere, or where autograd tracks the
        inputs, it is the plain expression.
        """
        grad = torch.is_grad_enabled() and (w.requires_grad or samples.requires_grad)
        if not samples.is_cpu or grad or not samples.is_contiguous():
            return torch.where(used, w * samples, 0.0)
        dtype = torch.promote_types(w.dtype, samples.dtype)
        buf = self._work
        if buf is None or buf.shape != samples.shape or buf.dtype != dtype:
            buf = self._work = torch.zeros(samples.shape, dtype=dtype)
            self._work_rows = None
        rows_n = samples.shape[0] * samples.shape[1]
        # a count (no host sync on the CPU) spares the row indices where every sample weighs
        count = int(used.count_nonzero())
        if 4 * count > rows_n:
            torch.mul(w, samples, out=buf)
            rows = _ALL_ROWS
            if count < rows_n:
                unused = (~used).reshape(rows_n).nonzero().squeeze(1)
                buf.view(rows_n, -1).index_fill_(0, unused, 0.0)
                rows = used.reshape(rows_n).nonzero().squeeze(1)
        else:
            flat = buf.view(rows_n, -1)
            if self._work_rows is _ALL_ROWS:
                flat.zero_()
            elif self._work_rows is not None:
                flat.index_fill_(0, self._work_rows, 0.0)
            rows = used.reshape(rows_n).nonzero().squeeze(1)
            weights = w.reshape(rows_n, 1)[rows]
            flat.index_copy_(0, rows, torch.mul(weights, samples.reshape(rows_n, -1)[rows]))
        # a plain attribute, set past nn.Module.__setattr__ (whose checks cost more per step
        # than the small products here)
        object.__setattr__(self, "_work_rows", rows)
        return buf

    def weights(self, costs: torch.Tensor) -> torch.Tensor:
        """Sample weights, (B, N)."""
        return softmax_weights(costs, self.config.temperature, self.config.normalize_costs)

    def mean_step(
        self, mean: torch.Tensor, costs: torch.Tensor, samples: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """MPPI's mean step, shared by the rules built on it.

        Args:
            mean: (B, H, A) the shifted mean mu~.
            costs: (B, N), +inf for non-finite samples.
            samples: (B, N, H, A).
        Returns:
            the weights w (B, N, 1, 1), the mask ``used`` (B, N, 1, 1) of samples with
            non-zero weight, and the new mean (1 - g_mu) mu~ + g_mu sum_i w_i U_i (B, H, A).
        """
        w = self.weights(costs)
        w = w.view(*w.shape, 1, 1)  # one view where indexing with None takes two
        # A zero-weight sample (non-finite cost) may hold NaN controls, and 0 * NaN is NaN.
        used = w != constant(0.0, w)  # NaN weights still reach the result (and are flagged)
        if samples.is_cpu and _fused_sum().fits(w, samples):
            # one pass over the candidates, torch's floats (l2o.kernels.weighted_sum_warp)
            weighted_mean = _fused_sum()(w, samples)
        else:
            weighted_mean = self._masked_product(w, samples, used).sum(1)
        gamma = self.config.step_size
        # on the CPU 1 * x is x bit for bit (a NaN's payload included), so a unit step skips
        # that product; CUDA's product returns a canonical NaN, so it keeps it
        unit = gamma == 1.0 and weighted_mean.is_cpu
        step = weighted_mean if unit else weighted_mean * constant(gamma, weighted_mean)
        return w, used, mean * constant(1.0 - gamma, mean) + step

    def _update(self, mean, cov, costs, samples, state):
        w, used, new_mean = self.mean_step(mean, costs, samples)
        if self.config.cov_step_size > 0:
            spread = torch.where(used, w * (samples - mean[:, None]) ** 2, 0.0).sum(1)
            g = self.config.cov_step_size
            cov = ((1.0 - g) * cov + g * spread).clamp_min(self.config.min_cov)
        return new_mean, cov, state
