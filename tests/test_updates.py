"""Update rules (MPPI, CEM), their shared NaN safety, and the shift operator."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from l2o.shift import shift
from l2o.updates.cem import CEMConfig, CEMUpdate
from l2o.updates.mppi import MPPIConfig, MPPIUpdate, softmax_weights

B, N, H, A = 3, 16, 6, 2


def mppi(**params) -> MPPIUpdate:
    return MPPIUpdate(MPPIConfig(**params), N, H, A)


def cem(**params) -> CEMUpdate:
    return CEMUpdate(CEMConfig(**params), N, H, A)


@pytest.fixture
def problem():
    g = torch.Generator().manual_seed(0)
    mean = torch.randn(B, H, A, generator=g, dtype=torch.float64)
    cov = torch.rand(B, H, A, generator=g, dtype=torch.float64) + 0.5
    samples = mean[:, None] + cov.sqrt()[:, None] * torch.randn(
        B, N, H, A, generator=g, dtype=torch.float64
    )
    # Distinct costs with clear gaps, on an awkward scale.
    costs = 1e3 + 10.0 * torch.randperm(N, generator=g).to(torch.float64).expand(B, N).clone()
    costs[1] = costs[1].flip(0)
    return mean, cov, costs, samples


def reference_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """exp(-C / lambda) normalised, in float64 numpy with the minimum subtracted."""
    z = -(costs - costs.min(-1, keepdims=True)) / temperature
    w = np.exp(z)
    return w / w.sum(-1, keepdims=True)


# -- MPPI --------------------------------------------------------------------------------


def test_tiny_temperature_returns_the_best_sample(problem):
    mean, cov, costs, samples = problem
    out = mppi(temperature=1e-8).update(mean, cov, costs, samples)
    best = samples[torch.arange(B), costs.argmin(-1)]
    torch.testing.assert_close(out.mean, best, rtol=0, atol=1e-12)
    torch.testing.assert_close(out.cov, cov)  # no adaptation by default
    assert not out.all_nonfinite.any()


def test_huge_temperature_returns_the_plain_average(problem):
    mean, cov, costs, samples = problem
    out = mppi(temperature=1e12).update(mean, cov, costs, samples)
    torch.testing.assert_close(out.mean, samples.mean(1), rtol=0, atol=1e-8)


@pytest.mark.parametrize("temperature", [0.3, 5.0, 40.0])
def test_weights_match_the_softmax_formula(problem, temperature):
    _, _, costs, _ = problem
    w = softmax_weights(costs, temperature)
    expected = reference_weights(costs.numpy(), temperature)
    np.testing.assert_allclose(w.numpy(), expected, rtol=1e-10, atol=1e-300)
    torch.testing.assert_close(w.sum(-1), torch.ones(B, dtype=torch.float64))


def test_weights_are_stable_for_extreme_cost_scales():
    # exp(-1e6 / 1e-3) underflows naively; the log-sum-exp form must still pick the best.
    costs = torch.tensor([[1e6 + 3.0, 1e6, 1e6 + 1.0], [1e300, 1e299, 1e300]], dtype=torch.float64)
    w = softmax_weights(costs, 1e-3)
    assert torch.isfinite(w).all()
    torch.testing.assert_close(
        w, torch.tensor([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]], dtype=torch.float64)
    )


@pytest.mark.parametrize("normalize", ["minmax", "std"])
def test_normalised_weights_are_invariant_to_affine_costs(problem, normalize):
    _, _, costs, _ = problem
    w = softmax_weights(costs, 0.5, normalize)
    w_affine = softmax_weights(7.0 * costs - 123.0, 0.5, normalize)
    torch.testing.assert_close(w, w_affine)
    torch.testing.assert_close(w.sum(-1), torch.ones(B, dtype=torch.float64))
    if normalize == "minmax":  # costs mapped to [0, 1]: best/worst weight ratio = e^(1/lambda)
        ratio = w.max(-1).values / w.min(-1).values
        torch.testing.assert_close(ratio, torch.full((B,), math.exp(1 / 0.5), dtype=torch.float64))


@pytest.mark.parametrize("gamma", [0.0, 0.25, 0.7, 1.0])
def test_step_size_interpolates(problem, gamma):
    mean, cov, costs, samples = problem
    full = mppi(temperature=20.0).update(mean, cov, costs, samples).mean
    out = mppi(temperature=20.0, step_size=gamma).update(mean, cov, costs, samples).mean
    torch.testing.assert_close(out, (1 - gamma) * mean + gamma * full)
    # And the full step is the weighted mean of the formula.
    w = torch.from_numpy(reference_weights(costs.numpy(), 20.0))
    torch.testing.assert_close(full, torch.einsum("bn,bnha->bha", w, samples))


@pytest.mark.parametrize("g_sigma", [0.3, 1.0])
def test_covariance_adaptation_formula(problem, g_sigma):
    mean, cov, costs, samples = problem
    out = mppi(temperature=20.0, cov_step_size=g_sigma).update(mean, cov, costs, samples)
    w = torch.from_numpy(reference_weights(costs.numpy(), 20.0))
    spread = torch.einsum("bn,bnha->bha", w, (samples - mean[:, None]) ** 2)
    torch.testing.assert_close(out.cov, (1 - g_sigma) * cov + g_sigma * spread)
    # The floor applies when every sample sits on the mean.
    flat = mean[:, None].expand(B, N, H, A)
    floored = mppi(cov_step_size=1.0, min_cov=1e-3).update(mean, cov, costs, flat)
    torch.testing.assert_close(floored.cov, torch.full_like(cov, 1e-3))


def test_config_checks():
    from l2o.config import ConfigError

    for bad in [
        {"temperature": 0.0},
        {"temperature": -1.0},
        {"step_size": 1.5},
        {"cov_step_size": -0.1},
    ]:
        with pytest.raises(ConfigError, match=next(iter(bad))):
            MPPIConfig(**bad)
    for bad in [{"elite_fraction": 0.0}, {"elite_fraction": 1.2}, {"step_size": 2.0}]:
        with pytest.raises(ConfigError, match=next(iter(bad))):
            CEMConfig(**bad)


# -- shared safety: NaN and inf costs ---------------------------------------------------


def rules():
    return [
        mppi(temperature=10.0),
        mppi(temperature=10.0, cov_step_size=0.5, step_size=0.8),
        mppi(temperature=0.1, normalize_costs="minmax"),
        mppi(temperature=0.1, normalize_costs="std"),
        cem(elite_fraction=0.25, cov_step_size=0.5),
    ]


@pytest.mark.parametrize("rule", rules(), ids=lambda r: f"{type(r).__name__}")
def test_nonfinite_costs_get_zero_weight(problem, rule):
    mean, cov, costs, samples = problem
    bad = torch.tensor([0, 3, 4, 9])
    poisoned = costs.clone()
    poisoned[:, bad[0]] = torch.nan
    poisoned[:, bad[1]] = torch.inf
    poisoned[:, bad[2]] = -torch.inf
    poisoned[:, bad[3]] = torch.nan
    poisoned_samples = samples.clone()
    poisoned_samples[:, bad] = 1e6  # anything: they must not count
    keep = torch.tensor([i for i in range(N) if i not in bad.tolist()])
    out = rule.update(mean, cov, poisoned, poisoned_samples)
    if isinstance(rule, CEMUpdate):
        # The elite count comes from N; the elites are the k cheapest finite samples.
        k = math.ceil(rule.config.elite_fraction * N)
        for b in range(B):
            order = keep[torch.from_numpy(np.argsort(costs[b, keep].numpy(), kind="stable")[:k])]
            torch.testing.assert_close(out.mean[b], samples[b, order].mean(0))
    else:
        ref = type(rule)(rule.config, len(keep), H, A).update(
            mean, cov, costs[:, keep], samples[:, keep]
        )
        torch.testing.assert_close(out.mean, ref.mean)
        torch.testing.assert_close(out.cov, ref.cov)
    assert not out.all_nonfinite.any()


@pytest.mark.parametrize("rule", rules(), ids=lambda r: f"{type(r).__name__}")
def test_all_nonfinite_keeps_the_shifted_distribution_and_is_flagged(problem, rule):
    mean, cov, costs, samples = problem
    costs = costs.clone()
    costs[0] = torch.nan  # env 0: nothing finite
    costs[2, ::2] = torch.inf  # env 2: only odd samples finite
    costs[2, 1::2] = torch.nan
    out = rule.update(mean, cov, costs, samples)
    assert out.all_nonfinite.tolist() == [True, False, True]
    for b in (0, 2):
        torch.testing.assert_close(out.mean[b], mean[b], rtol=0, atol=0)
        torch.testing.assert_close(out.cov[b], cov[b], rtol=0, atol=0)
    # Env 1 is updated as if alone.
    alone = rule.update(mean[1:2], cov[1:2], costs[1:2], samples[1:2])
    torch.testing.assert_close(out.mean[1:2], alone.mean)
    assert not torch.equal(out.mean[1], mean[1])


@pytest.mark.parametrize("rule", rules(), ids=lambda r: f"{type(r).__name__}")
def test_no_nan_is_ever_emitted(problem, rule):
    mean, cov, costs, samples = problem
    g = torch.Generator().manual_seed(1)
    for trial in range(20):
        c = costs.clone()
        s = samples.clone()
        mask = torch.rand(B, N, generator=g) < trial / 20
        c[mask] = torch.tensor([torch.nan, torch.inf, -torch.inf])[trial % 3]
        s[mask] = torch.nan  # a rollout that diverged may also have NaN controls
        out = rule.update(mean, cov, c, s)
        assert torch.isfinite(out.mean).all(), trial
        assert torch.isfinite(out.cov).all(), trial
        assert out.all_nonfinite.tolist() == (~torch.isfinite(c)).all(-1).tolist()


def test_update_rule_as_tensordict_module(problem):
    mean, cov, costs, samples = problem
    rule = mppi(temperature=3.0)
    td = TensorDict(
        {"shifted_mean": mean, "shifted_cov": cov, "costs": costs, "samples": samples},
        batch_size=[B],
    )
    out = rule(td)
    direct = rule.update(mean, cov, costs, samples)
    torch.testing.assert_close(out["mean"], direct.mean)
    torch.testing.assert_close(out["cov"], direct.cov)
    assert out["all_nonfinite"].shape == (B,)


# -- CEM ---------------------------------------------------------------------------------


@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.5, 1.0])
def test_cem_returns_the_elite_mean(problem, fraction):
    mean, cov, costs, samples = problem
    out = cem(elite_fraction=fraction, cov_step_size=1.0, min_cov=1e-12).update(
        mean, cov, costs, samples
    )
    k = max(1, math.ceil(fraction * N))
    for b in range(B):
        order = np.argsort(costs[b].numpy(), kind="stable")[:k]
        elites = samples[b, torch.from_numpy(order)]
        torch.testing.assert_close(out.mean[b], elites.mean(0))
        torch.testing.assert_close(out.cov[b], elites.var(0, unbiased=False))


def test_cem_step_size_smooths_the_refit(problem):
    mean, cov, costs, samples = problem
    full = cem(elite_fraction=0.25).update(mean, cov, costs, samples)
    half = cem(elite_fraction=0.25, step_size=0.5).update(mean, cov, costs, samples)
    torch.testing.assert_close(half.mean, 0.5 * mean + 0.5 * full.mean)
    torch.testing.assert_close(full.cov, cov)  # cov_step_size=0 keeps it


def test_cem_with_fewer_finite_samples_than_elites(problem):
    mean, cov, costs, samples = problem
    costs = costs.clone()
    costs[:, 2:] = torch.nan  # 2 finite samples, k = 8
    out = cem(elite_fraction=0.5).update(mean, cov, costs, samples)
    torch.testing.assert_close(out.mean, samples[:, :2].mean(1))


# -- shift operator ----------------------------------------------------------------------


@pytest.fixture
def plan():
    # (B=2, H=4, A=3) with values that identify (env, step, control).
    b, h, a = torch.meshgrid(torch.arange(2), torch.arange(4), torch.arange(3), indexing="ij")
    return (100 * b + 10 * h + a).to(torch.float32)


def test_shift_repeat(plan):
    out = shift(plan, "repeat")
    assert out.shape == plan.shape
    torch.testing.assert_close(out[:, :3], plan[:, 1:])
    torch.testing.assert_close(out[:, 3], plan[:, 3])


def test_shift_zero(plan):
    out = shift(plan, "zero")
    torch.testing.assert_close(out[:, :3], plan[:, 1:])
    assert (out[:, 3] == 0).all()


def test_shift_init(plan):
    fill = torch.tensor([7.0, 8.0, 9.0])
    out = shift(plan, "init", fill)
    torch.testing.assert_close(out[:, :3], plan[:, 1:])
    torch.testing.assert_close(out[:, 3], fill.expand(2, 3))
    per_env = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    torch.testing.assert_close(shift(plan, "init", per_env)[:, 3], per_env)


def test_shift_horizon_one_and_errors(plan):
    single = plan[:, :1]
    torch.testing.assert_close(shift(single, "repeat"), single)
    assert (shift(single, "zero") == 0).all()
    with pytest.raises(ValueError, match="fill"):
        shift(plan, "init")
    with pytest.raises(ValueError, match="unknown tail"):
        shift(plan, "wrap")  # type: ignore[arg-type]
    # The input is left untouched.
    torch.testing.assert_close(plan[1, 2], torch.tensor([120.0, 121.0, 122.0]))


def test_an_env_without_finite_costs_keeps_its_recurrent_state():
    from tensordict import TensorDict

    from l2o.updates.base import UpdateRule

    class Counter(UpdateRule):
        """Counts its calls in its state; moves the mean by one."""

        def _update(self, mean, cov, costs, samples, state):
            return mean + 1, cov, state.apply(lambda c: c + 1)

    rule = Counter(None, num_samples=3, horizon=2, action_dim=1)
    mean, cov = torch.zeros(2, 2, 1), torch.ones(2, 2, 1)
    costs = torch.tensor([[float("nan")] * 3, [1.0, 2.0, 3.0]])
    state = TensorDict({"count": torch.zeros(2, 4)}, batch_size=[2])
    out = rule.update(mean, cov, costs, torch.zeros(2, 3, 2, 1), state)
    assert out.all_nonfinite.tolist() == [True, False]
    assert out.state["count"][0].eq(0).all() and out.state["count"][1].eq(1).all()
    assert out.mean[0].eq(0).all() and out.mean[1].eq(1).all()


def test_kept_work_buffer_gives_the_plain_masked_product_step_after_step():
    """The CPU work buffer (rows of unused samples cleared, few weighing samples multiplied
    alone) holds ``where(used, w * U, 0)`` bit for bit, +0 included, over steps whose sets
    of weighing samples shrink, grow and hold NaN controls."""
    g = torch.Generator().manual_seed(1)
    rule = mppi()
    samples = torch.randn(B, N, H, A, generator=g)
    samples[0, 3, 1, 0] = torch.nan
    for used_count in (N, 2, 5, N - 1, 0, 1):
        w = torch.rand(B, N, 1, 1, generator=g)
        w[:, used_count:] = 0.0
        w[1, 0] = torch.nan if used_count else 0.0
        used = w != 0
        want = torch.where(used, w * samples, 0.0)
        got = rule._masked_product(w, samples, used)
        assert torch.equal(got.view(torch.int32), want.view(torch.int32))
