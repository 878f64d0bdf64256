"""The step's tensor ops against the expressions they replaced, bit for bit.

Each ``ref_*`` below is the previous expression, kept verbatim as the reference: the
optimised functions (cached 0-d operands, ``x * 0 == 0`` for isfinite, one probe sum for the
rule output's finiteness, ``nan_to_num`` before argmin, fewer tail ops in the shift) must give
exactly the same bits, dtypes and shapes, including gradients, on inputs with NaN, +inf and
-inf injected, rows without a finite cost and the overflow path of the softmax weights.
"""

from __future__ import annotations

import math

import pytest
import torch

from l2o.mpc_step import (
    best_index,
    constant,
    finite_argmin,
    isfinite,
    nonfinite,
    row_index,
    uniform_bounds,
)
from l2o.shift import shift, shift_cov
from l2o.updates.base import _nonfinite_rows
from l2o.updates.cem import CEMConfig, CEMUpdate
from l2o.updates.covo import CoVOConfig, CoVOUpdate
from l2o.updates.dial import DIALConfig, DIALUpdate
from l2o.updates.mppi import MPPIConfig, MPPIUpdate, softmax_weights
from l2o.updates.mppi_cov import MPPICovConfig, MPPICovUpdate

H, A = 5, 3
_INT = {torch.float16: torch.int16, torch.float32: torch.int32, torch.float64: torch.int64}


def same(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Equal shapes, dtypes and bits (NaN payloads and the sign of zero included)."""
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype in _INT:
        return torch.equal(a.view(_INT[a.dtype]), b.view(_INT[b.dtype]))
    return torch.equal(a, b)


# -- the previous expressions ----------------------------------------------------------------


def ref_softmax_weights(costs, temperature, normalize="none"):
    finite = torch.isfinite(costs)
    if normalize != "none":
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
    logits = costs / -temperature
    low = torch.where(finite, costs, torch.inf).amin(-1, keepdim=True)
    shifted = (costs - low) / -temperature
    overflow = (finite & torch.isinf(logits)).any(-1, keepdim=True)
    return torch.softmax(torch.where(overflow, shifted, logits), dim=-1)


def ref_update(rule, mean, cov, costs, samples, state=None):
    """The previous ``UpdateRule.update`` around ``rule._update``."""
    finite = torch.isfinite(costs)
    any_finite = finite.any(dim=-1)
    safe_costs = torch.where(finite, costs, torch.full_like(costs, torch.inf))
    safe_costs = torch.where(any_finite[:, None], safe_costs, torch.zeros_like(costs))
    new_mean, new_cov, new_state = rule._update(mean, cov, safe_costs, samples, state)
    usable = (
        any_finite
        & torch.isfinite(new_mean).flatten(1).all(-1)
        & torch.isfinite(new_cov).flatten(1).all(-1)
    )
    keep = ~usable[:, None, None]
    new_mean = torch.where(keep, mean, new_mean)
    new_cov = torch.where(keep, cov, new_cov)
    if state is not None and new_state is not None:
        new_state = new_state.apply(
            lambda new, old: torch.where(usable.reshape(-1, *([1] * (new.dim() - 1))), new, old),
            state,
        )
    return new_mean, new_cov, ~usable, new_state


class RefMPPI(MPPIUpdate):
    """MPPI with its previous weights, mean step and work buffer."""

    def _masked_product(self, w, samples, used):
        grad = torch.is_grad_enabled() and (w.requires_grad or samples.requires_grad)
        if samples.device.type != "cpu" or grad or not samples.is_contiguous():
            return torch.where(used, w * samples, 0.0)
        dtype = torch.promote_types(w.dtype, samples.dtype)
        buf = self._work
        if buf is None or buf.shape != samples.shape or buf.dtype != dtype:
            buf = self._work = torch.zeros(samples.shape, dtype=dtype)
            self._work_rows = None
        rows_n = samples.shape[0] * samples.shape[1]
        flat = buf.view(rows_n, -1)
        rows = used.reshape(rows_n).nonzero().squeeze(1)
        if 4 * rows.numel() > rows_n:
            torch.mul(w, samples, out=buf)
            if rows.numel() < rows_n:
                flat.index_fill_(0, (~used).reshape(rows_n).nonzero().squeeze(1), 0.0)
        else:
            if self._work_rows is not None:
                flat.index_fill_(0, self._work_rows, 0.0)
            weights = w.reshape(rows_n, 1)[rows]
            flat.index_copy_(0, rows, torch.mul(weights, samples.reshape(rows_n, -1)[rows]))
        self._work_rows = rows
        return buf

    def weights(self, costs):
        return ref_softmax_weights(costs, self.config.temperature, self.config.normalize_costs)

    def mean_step(self, mean, costs, samples):
        w = self.weights(costs)[:, :, None, None]
        used = w != 0
        weighted_mean = self._masked_product(w, samples, used).sum(1)
        gamma = self.config.step_size
        return w, used, (1.0 - gamma) * mean + gamma * weighted_mean

    def update(self, mean, cov, costs, samples, state=None):
        return ref_update(self, mean, cov, costs, samples, state)


def ref_finite_argmin(costs):
    return torch.where(torch.isfinite(costs), costs, torch.inf).argmin(-1)


def ref_shift(sequence, tail="repeat", fill=None):
    if tail == "repeat":
        last = sequence[:, -1:]
    elif tail == "zero":
        last = torch.zeros_like(sequence[:, -1:])
    else:
        last = fill.to(sequence).expand(sequence.shape[0], sequence.shape[-1])[:, None]
    return torch.cat([sequence[:, 1:], last], dim=1)


# -- inputs ------------------------------------------------------------------------------------


def spoil(x: torch.Tensor, g: torch.Generator, share: float = 0.15) -> torch.Tensor:
    """``x`` with NaN, +inf and -inf at random entries (about ``share`` of them)."""
    x = x.clone()
    pick = torch.rand(x.shape, generator=g)
    for k, value in enumerate((math.nan, math.inf, -math.inf)):
        lo = share * k / 3
        x[(pick >= lo) & (pick < lo + share / 3)] = value
    return x


def costs_batch(g, b, n, dtype, scale=1.0, spoilt=True):
    """(b, n) costs on ``scale`` with non-finite entries; row 1 has no finite cost, row 2
    only finite ones, one of them huge (its logit overflows at a small temperature), row 3
    only finite ones on ``scale``."""
    costs = scale * (10.0 + 5.0 * torch.randn(b, n, generator=g, dtype=torch.float64))
    if not spoilt:  # every cost finite: the host-side shortcuts' case
        return costs.to(dtype)
    costs = spoil(costs, g).to(dtype)
    if b > 1:
        costs[1] = torch.tensor([math.nan, math.inf, -math.inf], dtype=dtype).repeat(n)[:n]
    if b > 2:
        costs[2] = costs[2].nan_to_num(1.0, 2.0, 3.0)
        costs[2, 0] = torch.finfo(dtype).max / 4
    if b > 3:
        costs[3] = (scale * torch.rand(n, generator=g, dtype=torch.float64)).to(dtype)
    return costs


DTYPES = (torch.float32, torch.float64)


# -- the functions -----------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", (*DTYPES, torch.float16))
def test_isfinite_and_finite_rows_match_torch(dtype):
    g = torch.Generator().manual_seed(1)
    for _ in range(20):
        x = spoil(torch.randn(6, 4, 3, generator=g) * 1e3, g, share=0.05).to(dtype)
        y = spoil(torch.randn(6, 4, 3, generator=g), g, share=0.05).to(dtype)
        x[0, 0, 0] = torch.finfo(dtype).max  # finite, and a sum of such would overflow
        x[1] = torch.finfo(dtype).tiny / 4  # subnormal
        assert same(isfinite(x), torch.isfinite(x))
        assert same(nonfinite(x), ~torch.isfinite(x))
        ref = torch.isfinite(x).flatten(1).all(-1) & torch.isfinite(y).flatten(1).all(-1)
        assert same(_nonfinite_rows(x, y), ~ref)
    y1 = y[:, :1]  # another shape: the previous expression itself
    ref = torch.isfinite(x).flatten(1).all(-1) & torch.isfinite(y1).flatten(1).all(-1)
    assert same(_nonfinite_rows(x, y1), ~ref)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("normalize", ("none", "minmax", "std"))
@pytest.mark.parametrize("temperature", (1.0, 0.3, 1e-38, 7.0))
def test_softmax_weights_match_the_previous_expression(dtype, normalize, temperature):
    g = torch.Generator().manual_seed(2)
    for scale, spoilt in ((1e-3, True), (1.0, True), (1e4, True), (1.0, False), (1e30, False)):
        costs = costs_batch(g, 5, 17, dtype, scale, spoilt)
        got, ref = (
            softmax_weights(costs, temperature, normalize),
            ref_softmax_weights(costs, temperature, normalize),
        )
        assert same(got, ref)
    if temperature == 1e-38 and normalize == "none":  # the overflow path was taken
        assert torch.isfinite(got[2]).all()


@pytest.mark.parametrize("normalize", ("none", "minmax"))
@pytest.mark.parametrize("spoilt", (True, False))
def test_softmax_weights_with_a_learned_temperature(normalize, spoilt):
    """A temperature head's (B, 1) tensor: the same weights and the same gradients."""
    g = torch.Generator().manual_seed(8)
    costs = costs_batch(g, 5, 11, torch.float64, 1.0, spoilt)
    lam = torch.rand(5, 1, generator=g, dtype=torch.float64) + 0.05
    out = []
    for fn in (softmax_weights, ref_softmax_weights):
        leaf = lam.clone().requires_grad_(True)
        w = fn(costs, leaf, normalize)
        weight = torch.linspace(-1.0, 1.0, w.numel(), dtype=torch.float64).view_as(w)
        loss = (w.nan_to_num(0.0) * weight).sum()
        out.append((w, torch.autograd.grad(loss, leaf)[0]))
        with torch.no_grad():
            assert same(fn(costs, lam, normalize), w.detach())
    assert same(out[0][0].detach(), out[1][0].detach()) and same(out[0][1], out[1][1])


@pytest.mark.parametrize("dtype", (*DTYPES, torch.float16))
def test_finite_argmin_and_best_index_match(dtype):
    g = torch.Generator().manual_seed(3)
    for _ in range(20):
        costs = costs_batch(g, 6, 9, dtype)
        assert same(finite_argmin(costs), ref_finite_argmin(costs))
        columns = torch.tensor([0, 2, 3, 8])
        expert = torch.rand(6, generator=g) < 0.5
        own = columns[ref_finite_argmin(costs[:, columns])]
        idx = ref_finite_argmin(costs)
        assert same(best_index(costs, columns, expert), torch.where(expert, idx, own))
        assert same(best_index(costs), idx)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("h", (1, 2, H))
def test_shift_matches_the_previous_expression(dtype, h):
    g = torch.Generator().manual_seed(4)
    seq = spoil(torch.randn(4, h, A, generator=g), g).to(dtype)
    seq[0, -1] = -0.0
    for fill in (torch.randn(A, generator=g), torch.randn(4, A, generator=g, dtype=dtype)):
        for tail in ("repeat", "zero", "init"):
            for source in (seq, seq.transpose(0, 1).contiguous().transpose(0, 1)):
                got, ref = shift(source, tail, fill), ref_shift(source, tail, fill)
                assert same(got, ref) and got.stride() == ref.stride()
            # gradients through the shift (signed zeros included)
            grads = []
            for fn in (shift, ref_shift):
                leaf = seq.detach().clone().requires_grad_(True)
                weight = torch.randn(4, h, A, generator=torch.Generator().manual_seed(7))
                weight[0] = -0.0
                out = fn(leaf, tail, fill)
                grads.append(torch.autograd.grad((out * weight.to(dtype)).sum(), leaf)[0])
            assert same(*grads)
    init_cov = torch.rand(A, generator=g, dtype=dtype)
    assert same(shift_cov(seq, "zero", init_cov), ref_shift(seq, "init", init_cov))
    init_cov.mul_(3.0)  # changed in place: the new last step follows
    assert same(shift_cov(seq, "zero", init_cov), ref_shift(seq, "init", init_cov))


def test_constant_and_row_index():
    x32, x16 = torch.zeros(2), torch.zeros(2, dtype=torch.float16)
    c = constant(0.1, x32)
    assert c.dtype == torch.float32 and c.dim() == 0 and c.item() == torch.tensor(0.1).item()
    assert constant(0.1, x32) is c  # cached
    assert constant(0.1, x16) == 0.1 and isinstance(constant(0.1, x16), float)
    neg_zero = constant(-0.0, x32)
    assert isinstance(neg_zero, float) and math.copysign(1.0, neg_zero) < 0
    assert math.copysign(1.0, constant(0.0, x32).item()) > 0
    assert same(row_index(torch.zeros(5, 2)), torch.arange(5))


def test_uniform_bounds_follow_the_tensors():
    """The previous per-step reading: one value per bound and low <= high, else None."""
    low, high = torch.full((3,), -2.0), torch.full((3,), 5.0)
    assert uniform_bounds(low, high) == (-2.0, 5.0)
    high[1] = 4.0  # changed in place: read again
    assert uniform_bounds(low, high) is None
    high.fill_(-3.0)
    assert uniform_bounds(low, high) is None  # low > high
    assert uniform_bounds(low, torch.full((3,), 1.5)) == (-2.0, 1.5)
    with torch.inference_mode():
        lo, hi = torch.zeros(2), torch.ones(2)
    assert uniform_bounds(lo, hi) == (0.0, 1.0)


# -- whole updates, over several steps ---------------------------------------------------------


RULES = [
    (MPPIUpdate, MPPIConfig()),
    (MPPIUpdate, MPPIConfig(temperature=0.05, step_size=0.5, cov_step_size=0.3)),
    (MPPIUpdate, MPPIConfig(temperature=1e-38)),  # the overflow path
    (MPPIUpdate, MPPIConfig(normalize_costs="std", temperature=0.2)),
    (MPPICovUpdate, MPPICovConfig()),
    (CEMUpdate, CEMConfig()),
    (CoVOUpdate, CoVOConfig()),  # recurrent state
    (DIALUpdate, DIALConfig()),  # recurrent state
]


def _problem(g, b, n, dtype, scale, spoilt=True):
    mean = torch.randn(b, H, A, generator=g, dtype=torch.float64).to(dtype)
    cov = (torch.rand(b, H, A, generator=g, dtype=torch.float64) + 0.1).to(dtype)
    samples = mean[:, None] + cov.sqrt()[:, None] * torch.randn(
        b, n, H, A, generator=g, dtype=torch.float64
    ).to(dtype)
    costs = costs_batch(g, b, n, dtype, scale, spoilt)
    samples[costs.isnan()] = math.nan  # a failed sample's controls may be NaN too
    samples[0, 1, 0, 0] = math.inf  # a finite-cost sample with an infinite control: rule fails
    return mean, cov, costs, samples


@pytest.mark.parametrize("cls,config", RULES, ids=lambda v: getattr(v, "__name__", ""))
@pytest.mark.parametrize("dtype", DTYPES)
def test_update_matches_the_previous_wrapper_and_mean_step(cls, config, dtype):
    b, n = 6, 12
    new = cls(config, n, H, A)
    if cls is MPPIUpdate:
        ref = RefMPPI(config, n, H, A)
        ref_call = ref.update
    else:  # the same rule twice: the wrapper is what is compared
        ref = cls(config, n, H, A)

        def ref_call(*args):
            return ref_update(ref, *args)

    g = torch.Generator().manual_seed(5)
    state_new = new.initial_state(b, "cpu", dtype)
    state_ref = ref.initial_state(b, "cpu", dtype)
    # the cost scale changes how many samples weigh, so the work buffer's dense and sparse
    # paths follow each other in every order
    for step, scale in enumerate((1.0, 1e3, 1e3, 1e-3, 1e3, 1.0, 1e-3, 1.0, 1e3)):
        spoilt = step % 3 != 2
        mean, cov, costs, samples = _problem(g, b, n, dtype, scale, spoilt)
        out = new.update(mean, cov, costs, samples, state_new)
        want = ref_call(mean, cov, costs, samples, state_ref)
        assert same(out.mean, want[0]) and same(out.cov, want[1])
        assert same(out.all_nonfinite, want[2])
        assert not out.all_nonfinite[3] and (out.all_nonfinite[1] or not spoilt)
        if state_new is not None:
            for key in state_new.keys(True, True):
                assert same(out.state.get(key), want[3].get(key))
        state_new, state_ref = out.state, want[3]


@pytest.mark.parametrize("spoilt", (True, False))
def test_gradients_through_the_update_match(spoilt):
    """Learned rules train through the update: the gradients must not change either."""
    g = torch.Generator().manual_seed(6)
    mean, cov, costs, samples = _problem(g, 5, 10, torch.float64, 1.0, spoilt)
    costs[0] = costs[0].nan_to_num(1.0, 2.0, 3.0)  # row 0 gives gradients for every cost
    samples = samples.nan_to_num(0.0, 1.0, -1.0)
    config = MPPIConfig(temperature=0.5, step_size=0.7, cov_step_size=0.2)
    grads = []
    for rule in (MPPIUpdate(config, 10, H, A), RefMPPI(config, 10, H, A)):
        leaves = [t.clone().requires_grad_(True) for t in (mean, cov, costs, samples)]
        out = rule.update(*leaves)
        weight = torch.linspace(-1.0, 2.0, out[0].numel(), dtype=torch.float64)
        loss = (out[0].flatten() * weight).sum() + (out[1].flatten() * weight.flip(0)).sum()
        grads.append(torch.autograd.grad(loss, leaves, allow_unused=True))
    for got, want in zip(*grads):
        assert (got is None) == (want is None)
        if got is not None:
            assert same(got, want)
