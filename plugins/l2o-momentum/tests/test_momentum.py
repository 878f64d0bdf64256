"""Tests of the l2o-momentum plugin against independent truths (MPPI, hand-computed steps)."""

from __future__ import annotations

import math

import pytest
import torch
from l2o_momentum import AdamConfig, AdamMPPIUpdate, MomentumConfig, MomentumMPPIUpdate

from l2o import registry
from l2o.api import build_controller
from l2o.contract import check_plugin
from l2o.updates.mppi import MPPIConfig, MPPIUpdate

B, N, H, A = 3, 6, 5, 2


def inputs(seed=0):
    g = torch.Generator().manual_seed(seed)
    mean = torch.randn(B, H, A, generator=g, dtype=torch.float64)
    cov = torch.ones(B, H, A, dtype=torch.float64)
    samples = mean[:, None] + torch.randn(B, N, H, A, generator=g, dtype=torch.float64)
    costs = samples.pow(2).sum((-1, -2))
    return mean, cov, costs, samples


def test_registered_through_entry_points_only():
    infos = {i.name: i for i in registry.plugins("updates")}
    assert infos["mppi_momentum"].distribution == "l2o-momentum"
    assert infos["mppi_adam"].distribution == "l2o-momentum"
    assert registry.load("updates", "mppi_adam") is AdamMPPIUpdate


@pytest.mark.parametrize("name", ["mppi_momentum", "mppi_adam"])
def test_contract(name):
    failures = [str(r) for r in check_plugin("updates", name) if not r.passed]
    assert failures == []


@pytest.mark.parametrize("gamma", [1.0, 0.3])
def test_zero_momentum_is_mppi(gamma):
    # beta = 0, lr = gamma: the velocity is the current gradient, i.e. one MPPI step.
    mean, cov, costs, samples = inputs()
    rule = MomentumMPPIUpdate(MomentumConfig(temperature=0.7, lr=gamma, momentum=0.0), N, H, A)
    mppi = MPPIUpdate(MPPIConfig(temperature=0.7, step_size=gamma), N, H, A)
    state = rule.initial_state(B, "cpu", torch.float64)
    got = rule.update(mean, cov, costs, samples, state)
    want = mppi.update(mean, cov, costs, samples)
    torch.testing.assert_close(got.mean, want.mean)
    torch.testing.assert_close(got.cov, cov)


def test_heavy_ball_accumulates_a_constant_gradient():
    # One sample, zero costs: w = 1 and g = mu~ - U. Keep g constant = 1 by moving U with mu:
    # after k steps v_k = sum_{j<k} beta^j = (1 - beta^k) / (1 - beta).
    beta, lr = 0.6, 0.1
    rule = MomentumMPPIUpdate(MomentumConfig(lr=lr, momentum=beta, shift_state=False), 1, H, A)
    mean = torch.zeros(B, H, A, dtype=torch.float64)
    state = rule.initial_state(B, "cpu", torch.float64)
    for k in range(1, 6):
        samples = (mean - 1.0)[:, None]
        result = rule.update(
            mean, torch.ones_like(mean), torch.zeros(B, 1, dtype=torch.float64), samples, state
        )
        velocity = (1 - beta**k) / (1 - beta)
        torch.testing.assert_close(result.state["v"], torch.full_like(mean, velocity))
        torch.testing.assert_close(result.mean, mean - lr * velocity)
        mean, state = result.mean, result.state
    assert torch.equal(state["t"], torch.full((B,), 5.0, dtype=torch.float64))


def test_adam_first_step_has_size_lr_along_minus_sign_of_gradient():
    # Bias correction makes m_hat = g and v_hat = g^2 at t = 1: the step is lr * sign(g).
    mean, cov, costs, samples = inputs()
    lr = 0.25
    rule = AdamMPPIUpdate(AdamConfig(lr=lr, eps=1e-12), N, H, A)
    g = mean - (torch.softmax(-costs, -1)[:, :, None, None] * samples).sum(1)
    result = rule.update(mean, cov, costs, samples, rule.initial_state(B, "cpu", torch.float64))
    torch.testing.assert_close(result.mean, mean - lr * torch.sign(g))
    torch.testing.assert_close(result.state["m"], 0.1 * g)
    torch.testing.assert_close(result.state["v"], 0.001 * g**2)


def test_adam_second_step_matches_hand_computation():
    b1, b2, lr = 0.8, 0.9, 0.1
    rule = AdamMPPIUpdate(
        AdamConfig(lr=lr, beta1=b1, beta2=b2, eps=1e-12, shift_state=False), 1, 1, 1
    )
    mu0 = torch.zeros(1, 1, 1, dtype=torch.float64)
    zero = torch.zeros(1, 1, dtype=torch.float64)
    one = torch.ones_like(mu0)
    # g1 = mu0 - U1 = 2, g2 = mu1 - U2 = -1
    r1 = rule.update(
        mu0, one, zero, (mu0 - 2.0)[:, None], rule.initial_state(1, "cpu", torch.float64)
    )
    r2 = rule.update(r1.mean, one, zero, (r1.mean + 1.0)[:, None], r1.state)
    m = b1 * (1 - b1) * 2 + (1 - b1) * (-1)
    v = b2 * (1 - b2) * 4 + (1 - b2) * 1
    step = lr * (m / (1 - b1**2)) / math.sqrt(v / (1 - b2**2))
    assert r1.mean.item() == pytest.approx(-lr)
    assert r2.mean.item() == pytest.approx(-lr - step)


def test_state_is_shifted_with_the_warm_start():
    rule = MomentumMPPIUpdate(MomentumConfig(momentum=0.5), 1, 4, 1)
    v = torch.arange(1.0, 5.0, dtype=torch.float64).reshape(1, 4, 1)
    state = rule.initial_state(1, "cpu", torch.float64)
    state["v"] = v
    mean = torch.zeros(1, 4, 1, dtype=torch.float64)
    # g = 0 (the only sample is the mean): the new velocity is beta * shifted old velocity.
    result = rule.update(
        mean, torch.ones_like(mean), torch.zeros(1, 1, dtype=torch.float64), mean[:, None], state
    )
    assert result.state["v"].flatten().tolist() == [1.0, 1.5, 2.0, 0.0]


@pytest.mark.parametrize("name", ["mppi_momentum", "mppi_adam"])
def test_runs_in_the_cartpole_controller_from_a_config(name):
    ctrl = build_controller(
        {"task": {"name": "cartpole"}, "update": {"name": name}, "sampler": {"name": "halton"}},
        num_samples=8,
        horizon=10,
    )
    td = ctrl.reset(batch_size=2)
    td["state"] = torch.tensor([[0.0, 0.0, math.pi, 0.0]] * 2)
    for _ in range(3):
        td = ctrl(td)
        assert torch.isfinite(td["action"]).all()
    # The recurrent state travels in the TensorDict and counts the steps.
    assert td["mpc", "update_state", "t"].tolist() == [3.0, 3.0]
