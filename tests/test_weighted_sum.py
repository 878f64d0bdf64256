"""The one-pass weighted sum (l2o.kernels.weighted_sum_warp) against torch's expression, bit
for bit, NaN and infinite controls and zero weights included."""

from __future__ import annotations

import pytest
import torch

from l2o.kernels import weighted_sum_warp
from l2o.kernels.weighted_sum_warp import WeightedSum, _vector_width
from l2o.updates.mppi import MPPIConfig, MPPIUpdate

pytestmark = pytest.mark.skipif(_vector_width() is None, reason="torch's vector width unknown")


@pytest.fixture(autouse=True)
def one_thread(monkeypatch):
    """One torch thread, and the kernel at every size (it leaves small sums to torch)."""
    monkeypatch.setattr(weighted_sum_warp, "MIN_FLOATS", 0)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def reference(w: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """The expression the kernel replaces: ``where(w != 0, w U, 0).sum(1)``."""
    wb = w.view(*w.shape, *([1] * (u.dim() - 2)))
    return torch.where(wb != 0, wb * u, 0.0).sum(1)


def bits(t: torch.Tensor) -> torch.Tensor:
    return t.contiguous().view(torch.int32)


def data(b, n, rest, seed=0):
    """Controls of widely spread magnitudes per sample (a different summation order changes
    the last bits), a NaN and an infinity among zero-weight and weighted samples."""
    g = torch.Generator().manual_seed(seed)
    u = torch.randn(b, n, *rest, generator=g) * torch.rand(b, n, 1, 1, generator=g).mul(10).exp2()
    w = torch.rand(b, n, generator=g).where(torch.rand(b, n, generator=g) > 0.3, 0.0)
    flat = u.view(b, n, -1)
    flat[0, 0, 1] = torch.inf
    flat[0, 1, 2] = torch.nan
    w[0, 1] = 0.0  # a NaN sample of zero weight adds +0
    return w, u


@pytest.mark.parametrize(
    "b, n, rest",
    [
        (1, 16, (30, 7)),
        (1, 17, (30, 7)),
        (2, 514, (30, 7)),
        (3, 100, (30, 7)),
        (1, 1030, (30, 7)),
        (1, 4098, (30, 7)),
        (128, 66, (30, 7)),
        (1, 3, (30, 7)),
        (2, 2, (30, 7)),
        (2, 258, (30, 1)),
        (3, 66, (64, 1)),
        (2, 40, (10, 9)),
    ],
)
def test_kernel_gives_torch_s_floats(b, n, rest):
    w, u = data(b, n, rest)
    ws = WeightedSum()
    assert ws.fits(w, u)
    got = ws(w, u)
    assert got.shape == (b, *rest)
    assert torch.equal(bits(got), bits(reference(w, u)))


def test_a_weighted_nan_reaches_the_sum():
    w, u = data(2, 20, (30, 7))
    w[0, 1] = 0.5
    got = WeightedSum()(w, u)
    assert torch.isnan(got[0].reshape(-1)[2]) and torch.equal(bits(got), bits(reference(w, u)))


def test_it_leaves_to_torch_what_torch_would_sum_otherwise():
    w, u = data(2, 20, (30, 7))
    ws = WeightedSum()
    assert not ws.fits(w, u.transpose(2, 3))  # not contiguous
    assert not ws.fits(w.double(), u.double())
    assert not ws.fits(w, u.view(2, 20, -1)[..., :4])  # fewer columns than a vector
    assert not ws.fits(w.requires_grad_(), u)
    torch.set_num_threads(2)  # torch's thread pool splits the columns its own way
    assert not WeightedSum().fits(w.detach(), u)
    torch.set_num_threads(1)
    weighted_sum_warp.MIN_FLOATS = 1 << 18  # small sums: torch's two passes cost less
    assert not WeightedSum().fits(w.detach(), u)


def test_mppi_update_is_the_same_with_and_without_the_kernel(monkeypatch):
    """MPPI's new mean from the kernel equals the torch path's (the work buffer's product
    and sum), at a low temperature (few samples weigh) and a high one."""
    g = torch.Generator().manual_seed(3)
    mean, cov = torch.randn(4, 30, 7, generator=g), torch.ones(4, 30, 7)
    samples = mean[:, None] + torch.randn(4, 96, 30, 7, generator=g)
    costs = torch.rand(4, 96, generator=g) * 50
    costs[0, :3] = torch.inf
    for temperature in (0.05, 10.0):
        config = MPPIConfig(temperature=temperature)
        fused = MPPIUpdate(config, 96, 30, 7).update(mean, cov, costs, samples).mean
        monkeypatch.setattr(WeightedSum, "fits", lambda self, w, s: False)
        plain = MPPIUpdate(config, 96, 30, 7).update(mean, cov, costs, samples).mean
        monkeypatch.undo()
        assert torch.equal(bits(fused), bits(plain)), temperature
