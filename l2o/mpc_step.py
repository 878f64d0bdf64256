"""The tensors of one MPC step, and the rules every caller of the step shares.

:class:`~l2o.controller.MPCController` runs the step in stages (``propose`` -> ``evaluate``
-> the update rule -> ``conclude``), and every loop that drives a controller calls the
same stages: the controller's ``forward``, the CUDA-graph controller, DAgger's mixed
expert/learner collection and :class:`~l2o.envs.update_env.UpdateEnv` (where an RL policy
is the update). This module holds what those stages exchange -- :class:`Distribution` in,
:class:`StepResult` out -- and the pure tensor rules among them: which candidate is the
"best" (:func:`best_index`) and how a new episode's rows are reset (:func:`reset_rows`),
and the small helpers that keep the step's CPU ops few (:func:`constant`, :func:`isfinite`,
:func:`nonfinite`, :func:`row_index`, :func:`uniform_bounds`): at a small N each op's
dispatch costs more than its arithmetic.

Shapes: B environments, N samples, N' candidates (N plus the optional shifted mean and
previous best, :attr:`MPCConfig.num_candidates <l2o.controller.MPCConfig.num_candidates>`),
H horizon, A action dim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase


@dataclass
class Distribution:
    """The warm start of one step (already shifted), as stored under ``"mpc"``."""

    mean: torch.Tensor
    """(B, H, A) sampling mean."""
    cov: torch.Tensor
    """(B, H, A) diagonal sampling covariance."""
    best: torch.Tensor
    """(B, H, A) the previous step's cheapest candidate, shifted."""
    update_state: TensorDictBase | None = None
    """The update rule's (B,) recurrent state, or None for a stateless rule."""

    @classmethod
    def from_mpc(cls, mpc: TensorDictBase) -> Distribution:
        """Read it from a controller's ``"mpc"`` entry."""
        return cls(mpc.get("mean"), mpc.get("cov"), mpc.get("best"), mpc.get("update_state", None))


@dataclass
class StepResult:
    """What one MPC step produced (:meth:`MPCController.step`)."""

    action: torch.Tensor
    """(B, A) the applied action."""
    next: Distribution
    """The warm start of the next step: the new mean and covariance and this step's best
    candidate, shifted, and the rule's new state."""
    plan: torch.Tensor
    """(B, H, A) the new mean before shifting (the solution of this step)."""
    costs: torch.Tensor
    """(B, N') every candidate's cost."""
    candidates: torch.Tensor
    """(B, N', H, A) the evaluated control sequences (samples, then the extra ones)."""
    all_nonfinite: torch.Tensor
    """(B,) bool: no candidate had a finite cost (the update kept the warm start)."""
    best_index: torch.Tensor
    """(B,) index among the N' candidates of the "best" one (see :func:`best_index`)."""

    def outputs(self, record_samples: bool = False) -> dict:
        """``action`` and the new ``"mpc"`` entries, as the controller stores them:
        ``mean``, ``cov``, ``best``, ``plan``, ``costs``, ``all_nonfinite``, and
        ``update_state`` / ``samples`` (the candidates) when present/asked for."""
        out = {
            "action": self.action,
            "mean": self.next.mean,
            "cov": self.next.cov,
            "best": self.next.best,
            "plan": self.plan,
            "costs": self.costs,
            "all_nonfinite": self.all_nonfinite,
        }
        if self.next.update_state is not None:
            out["update_state"] = self.next.update_state
        if record_samples:
            out["samples"] = self.candidates
        return out


#: Cached operands per dtype: the dtypes whose CPU kernels read a 0-d operand exactly as
#: they read a Python number (float16/bfloat16 kernels read the number before it is
#: rounded to the dtype, so they keep the number).
_CONSTANTS: dict[torch.dtype, dict[float, torch.Tensor]] = {torch.float32: {}, torch.float64: {}}


def constant(value: float, like: torch.Tensor) -> torch.Tensor | float:
    """``value`` as the scalar operand of an op on ``like``: on the CPU in float32/float64 a
    cached 0-d CPU tensor of ``like``'s dtype, elsewhere the Python number itself (and a
    tensor ``value``, e.g. a learned temperature, as it is).

    ATen wraps a Python number into a tensor and converts it to the op's dtype on every
    call, which costs more than a small op's arithmetic; the cached tensor holds the same
    converted value, so results are bitwise the same. CUDA (graph capture included) and
    reduced precisions keep the Python number, so their kernels see exactly what they saw.
    """
    table = _CONSTANTS.get(like.dtype) if like.is_cpu and type(value) is float else None
    if table is None or (value == 0.0 and math.copysign(1.0, value) < 0.0):
        return value  # -0.0 is not cached: as a dictionary key it is +0.0
    cached = table.get(value)
    if cached is None:
        cached = table[value] = torch.tensor(value, dtype=like.dtype)
    return cached


def isfinite(x: torch.Tensor) -> torch.Tensor:
    """``torch.isfinite(x)``, any shape: on the CPU (float32/float64) as ``x * 0 == 0``,
    which holds exactly where x is finite (inf * 0 and NaN * 0 are NaN) in two elementwise
    ops, where ``torch.isfinite`` is a composite of several."""
    zero = constant(0.0, x)
    if not isinstance(zero, torch.Tensor):
        return torch.isfinite(x)
    return torch.mul(x, zero) == zero


def nonfinite(x: torch.Tensor) -> torch.Tensor:
    """``~torch.isfinite(x)``, any shape, as :func:`isfinite` computes it (``x * 0 != 0`` on
    the CPU): the mask of what fails, with no negation op."""
    zero = constant(0.0, x)
    if not isinstance(zero, torch.Tensor):
        return ~torch.isfinite(x)
    return torch.mul(x, zero) != zero


#: (low, high, their in-place versions, the result) of the last :func:`uniform_bounds`
_BOUNDS: list = [None]


def uniform_bounds(low: torch.Tensor, high: torch.Tensor) -> tuple[float, float] | None:
    """(low, high) as two floats where every control has the same bounds and low <= high,
    else None; from ``low``, ``high`` (A,) on the CPU. Read once per pair of tensors (and
    in-place version) rather than per step, as each read is a host copy."""
    tag = None if low.is_inference() or high.is_inference() else (low._version, high._version)
    memo = _BOUNDS[0]
    if tag is None or memo is None or memo[0] is not low or memo[1] is not high or memo[2] != tag:
        lo, hi = set(low.tolist()), set(high.tolist())
        one = len(lo) == 1 and len(hi) == 1 and min(lo) <= min(hi)
        memo = _BOUNDS[0] = (low, high, tag, (min(lo), min(hi)) if one else None)
    return memo[3]


_ROWS: dict[int, torch.Tensor] = {}


def row_index(like: torch.Tensor) -> torch.Tensor:
    """``arange(B)`` on the device of ``like`` (B, ...), to pick one entry per row: cached
    on the CPU, where making it costs a dispatch per step; made anew elsewhere (a CUDA
    graph must not hold on to a cached one)."""
    b = like.shape[0]
    if not like.is_cpu:
        return torch.arange(b, device=like.device)
    rows = _ROWS.get(b)
    if rows is None:
        rows = _ROWS[b] = torch.arange(b)
    return rows


def finite_argmin(costs: torch.Tensor) -> torch.Tensor:
    """Index of the cheapest finite cost per row, (B,) from (B, N); NaN and +-inf never win
    (argmin alone would pick a NaN). A row without a finite cost gives 0."""
    # nan_to_num maps exactly the non-finite entries to +inf: one op for isfinite + where
    return costs.nan_to_num(torch.inf, torch.inf, torch.inf).argmin(-1)


def best_index(
    costs: torch.Tensor,
    columns: torch.Tensor | None = None,
    use_expert: torch.Tensor | None = None,
) -> torch.Tensor:
    """The candidate an optimizer keeps as its "best", (B,) indices among the N'.

    The cheapest finite candidate, except that an optimizer which saw only some candidates
    (a learner reading ``columns`` of the expert's set) keeps the cheapest of those it saw:
    its controller at test time never sees the others.

    Args:
        costs: (B, N') every candidate's cost.
        columns: (M',) the learner's candidates among the N' (None: it saw them all).
        use_expert: (B,) bool, rows where the expert (who saw all N') acted; None with
            ``columns``: the learner acted everywhere.
    """
    idx = finite_argmin(costs)
    if columns is None:
        return idx
    own = columns[finite_argmin(costs[:, columns])]
    return own if use_expert is None else torch.where(use_expert, idx, own)


def _rows(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """(B,) mask viewed to broadcast over ``like`` (B, ...)."""
    return mask.reshape(mask.shape[0], *([1] * (like.dim() - 1)))


def reset_rows(mask: torch.Tensor, fresh: Distribution, current: Distribution) -> Distribution:
    """``fresh`` where ``mask`` (B,) bool is set, ``current`` elsewhere: the rows that start
    a new episode get the initial warm start (and rule state), the others keep theirs.
    Elementwise, so no host synchronisation."""

    def pick(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return torch.where(_rows(mask, a).to(a.device), a, b)

    state = current.update_state
    if fresh.update_state is not None:
        if state is None:
            state = fresh.update_state
        else:
            state = fresh.update_state.apply(pick, state)
    return Distribution(
        pick(fresh.mean, current.mean),
        pick(fresh.cov, current.cov),
        pick(fresh.best, current.best),
        state,
    )
