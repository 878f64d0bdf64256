"""Tests of the l2o-colored-noise plugin: its spectrum, variance, and use in configs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from l2o_colored_noise import ColoredNoiseConfig, ColoredNoiseSampler

from l2o import registry
from l2o.api import build_controller, experiment_config
from l2o.config import ConfigError
from l2o.contract import check_plugin


def draw(beta, n=4000, h=32, a=1, **kw):
    cfg = ColoredNoiseConfig(beta=beta, **kw)
    return ColoredNoiseSampler(cfg, n, h, a, seed=1).sample(dtype=torch.float64)


def test_registered_through_entry_points_only():
    (info,) = [i for i in registry.plugins("samplers") if i.name == "colored_noise"]
    assert info.distribution == "l2o-colored-noise"
    assert registry.load("samplers", "colored_noise") is ColoredNoiseSampler


def test_contract():
    failures = [str(r) for r in check_plugin("samplers", "colored_noise") if not r.passed]
    assert failures == []


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0, 3.0])
def test_every_step_has_unit_variance(beta):
    eps = draw(beta, n=8000)
    per_step = eps[..., 0].var(dim=0)  # (H,) over samples
    # 8000 draws: the std error of a variance estimate is sqrt(2/8000) ~ 0.016.
    assert per_step.sub(1).abs().max() < 0.08
    assert eps.mean().abs() < 0.05


def lag1(eps):
    x = eps[..., 0]
    return float((x[:, 1:] * x[:, :-1]).mean() / x.var())


def test_white_is_uncorrelated_and_red_is_smooth():
    assert abs(lag1(draw(0.0))) < 0.03
    assert lag1(draw(2.0)) > 0.8
    assert lag1(draw(0.0)) < lag1(draw(1.0)) < lag1(draw(2.0))


@pytest.mark.parametrize("beta", [0.5, 1.0, 2.0])
def test_power_spectrum_slope_is_minus_beta(beta):
    # oversample=1: the generated period is the horizon itself, so its periodogram is
    # E|X_k|^2 ~ f^-beta exactly (up to sampling noise) for k >= 1.
    h = 64
    eps = draw(beta, n=4000, h=h, oversample=1)[..., 0].numpy()
    power = (np.abs(np.fft.rfft(eps, axis=-1)) ** 2).mean(0)
    freqs = np.fft.rfftfreq(h)
    k = slice(1, h // 2)  # skip DC (flattened) and Nyquist (real only, different variance)
    slope = np.polyfit(np.log(freqs[k]), np.log(power[k]), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.1)


def test_seed_determinism_and_fixed_set():
    cfg = ColoredNoiseConfig(beta=2.0, fixed=True)
    a = ColoredNoiseSampler(cfg, 8, 10, 2, seed=5)
    b = ColoredNoiseSampler(cfg, 8, 10, 2, seed=5)
    c = ColoredNoiseSampler(cfg, 8, 10, 2, seed=6)
    assert torch.equal(a.sample(), b.sample())
    assert torch.equal(a.sample(), a.sample())
    assert not torch.equal(a.sample(), c.sample())


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match="beta"):
        experiment_config({"sampler": {"name": "colored_noise", "beta": -1.0}})
    with pytest.raises(ConfigError, match="oversampl"):
        experiment_config({"sampler": {"name": "colored_noise", "oversampl": 2}})


def cartpole_steps(config, steps=3):
    ctrl = build_controller(config, num_samples=8, horizon=12)
    td = ctrl.reset(batch_size=2)
    td["state"] = torch.tensor([[0.0, 0.0, math.pi, 0.0]] * 2)
    for _ in range(steps):
        td = ctrl(td)
        assert torch.isfinite(td["action"]).all()
    return ctrl, td


def test_mixes_with_the_cartpole_task_and_any_update():
    for update in ({"name": "mppi", "temperature": 0.5}, {"name": "cem"}):
        ctrl, _ = cartpole_steps(
            {
                "task": {"name": "cartpole"},
                "sampler": {"name": "colored_noise", "beta": 2.0},
                "update": update,
            }
        )
        assert isinstance(ctrl.sampler, ColoredNoiseSampler)


def test_is_a_valid_base_of_the_builtin_bspline_sampler():
    ctrl, _ = cartpole_steps(
        {
            "task": {"name": "cartpole"},
            "sampler": {
                "name": "bspline",
                "num_knots": 5,
                "base": {"name": "colored_noise", "beta": 1.0},
            },
        }
    )
    assert isinstance(ctrl.sampler.base, ColoredNoiseSampler)


def test_mixes_with_the_learned_update_when_installed():
    if "learned" not in registry.available("updates"):
        pytest.skip("l2o's learned update is not installed")
    ctrl, td = cartpole_steps(
        {
            "task": {"name": "cartpole"},
            "sampler": {"name": "colored_noise", "fixed": True},
            "update": {"name": "learned"},
        }
    )
    assert type(ctrl.update_rule).__name__ == "LearnedUpdate"
