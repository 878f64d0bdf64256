"""Mixing components in configs: any sampler with any update rule and task; an
incompatible pair fails before anything runs, naming the dimension that disagrees."""

from __future__ import annotations

import math
import time

import pytest
import torch

from l2o import registry
from l2o.api import build_controller
from l2o.cli import main as l2o_main
from l2o.config import ConfigError
from l2o.controller import MPCConfig, MPCController
from l2o.costs.cartpole import CartpoleSwingupConfig, CartpoleSwingupCost
from l2o.dynamics.cartpole import CartpoleDynamics
from l2o.samplers.gaussian import GaussianConfig, GaussianSampler
from l2o.updates.mppi import MPPIConfig, MPPIUpdate

HANGING = torch.tensor([[0.0, 0.0, math.pi, 0.0], [0.3, 0.0, 3.0, 0.0]])


def step_twice(ctrl):
    td = ctrl.reset(batch_size=2)
    td["state"] = HANGING.clone()
    for _ in range(2):
        td = ctrl(td)
    return td


SAMPLERS = [
    {"name": "gaussian"},
    {"name": "halton"},
    {"name": "sobol"},
    {"name": "bspline", "base": {"name": "sobol"}},
    {"name": "bspline", "num_knots": 4, "base": {"name": "gaussian", "fixed": True}},
]


@pytest.mark.parametrize("sampler", SAMPLERS, ids=lambda s: s["name"] + str(len(s)))
@pytest.mark.parametrize("update", [{"name": "mppi"}, {"name": "cem", "elite_fraction": 0.3}])
def test_any_builtin_sampler_with_any_builtin_update_on_cartpole(sampler, update):
    ctrl = build_controller(
        {"task": {"name": "cartpole"}, "sampler": sampler, "update": update},
        num_samples=6,
        horizon=8,
    )
    td = step_twice(ctrl)
    assert td["action"].shape == (2, 1)
    assert torch.isfinite(td["action"]).all()
    assert td["mpc", "costs"].shape == (2, 6)


def objects(n=8, h=10, a_sampler=1, update_h=None, update_n=None):
    dyn = CartpoleDynamics()
    return dict(
        config=MPCConfig(num_samples=n, horizon=h),
        sampler=GaussianSampler(GaussianConfig(), n, h, a_sampler),
        dynamics=dyn,
        cost=CartpoleSwingupCost(CartpoleSwingupConfig()),
        update=MPPIUpdate(MPPIConfig(), update_n or n, update_h or h, 1),
    )


def test_controller_from_objects_steps():
    td = step_twice(MPCController(**objects()))
    assert torch.isfinite(td["action"]).all()


def test_sampler_with_another_sample_count_or_horizon_fails():
    parts = objects()
    parts["sampler"] = GaussianSampler(GaussianConfig(), 4, 10, 1)
    with pytest.raises(ConfigError, match=r"sampler is \(4 samples, horizon 10\).*\(8, 10\)"):
        MPCController(**parts)
    parts["sampler"] = GaussianSampler(GaussianConfig(), 8, 12, 1)
    with pytest.raises(ConfigError, match=r"horizon 12"):
        MPCController(**parts)


def test_sampler_with_another_control_dimension_fails():
    with pytest.raises(ConfigError, match=r"sampler action_dim 2 != dynamics action_dim 1"):
        MPCController(**objects(a_sampler=2))


def test_update_built_for_another_horizon_fails_naming_only_the_horizon():
    with pytest.raises(ConfigError, match=r"horizon 20.*controller has horizon 10") as exc:
        MPCController(**objects(update_h=20))
    assert "action_dim" not in str(exc.value)


def test_update_built_for_another_control_dimension_fails_naming_it():
    parts = objects()
    parts["update"] = MPPIUpdate(MPPIConfig(), 8, 10, 3)
    with pytest.raises(ConfigError, match=r"action_dim 3.*controller has action_dim 1") as exc:
        MPCController(**parts)
    assert "horizon" not in str(exc.value)


def test_update_that_refuses_another_sample_count_fails_naming_it():
    class FixedN(MPPIUpdate):
        any_num_samples = False

    parts = objects()
    parts["update"] = FixedN(MPPIConfig(), 6, 10, 1)
    with pytest.raises(ConfigError, match=r"update: FixedN was built for 6 samples, got 8"):
        MPCController(**parts)


def test_swapping_in_an_update_object_with_the_wrong_horizon_fails_in_build_controller():
    wrong = MPPIUpdate(MPPIConfig(), 8, 20, 1)
    with pytest.raises(ConfigError, match="horizon 20"):
        build_controller({"task": {"name": "cartpole"}}, update=wrong, num_samples=8, horizon=30)
    right = MPPIUpdate(MPPIConfig(temperature=0.5), 8, 30, 1)
    ctrl = build_controller({"task": {"name": "cartpole"}}, update=right, num_samples=8, horizon=30)
    assert ctrl.update_rule is right


# -- a learned update trained for other dimensions (only once it exists) ------------------
@pytest.fixture
def learned_checkpoint(tmp_path):
    if "learned" not in registry.available("updates"):
        pytest.skip("l2o's learned update is not installed")
    learned = registry.load("updates", "learned")
    # A small untrained network "trained for" N=8, H=30, A=1: only its dimensions matter.
    rule = learned(learned.make_config({"hidden": 8}), 8, 30, 1)
    return rule.save(tmp_path / "n8.pt")


BASE = {"task": {"name": "cartpole"}, "sampler": {"name": "halton"}}


def with_checkpoint(path):
    return {**BASE, "update": {"name": "learned", "checkpoint": str(path)}}


def test_learned_update_at_its_dimensions_runs(learned_checkpoint):
    ctrl = build_controller(with_checkpoint(learned_checkpoint), num_samples=8, horizon=30)
    assert torch.isfinite(step_twice(ctrl)["action"]).all()


@pytest.mark.parametrize(
    "overrides,dimension,theirs,mine",
    [
        ({"num_samples": 4, "horizon": 30}, "num_samples (N)", 8, 4),
        ({"num_samples": 8, "horizon": 20}, "horizon (H)", 30, 20),
        # The extra candidates count too: 8 samples + the mean = 9 inputs.
        ({"num_samples": 8, "horizon": 30, "include_mean": True}, "num_samples (N)", 8, 9),
    ],
)
def test_learned_update_for_other_dimensions_fails_naming_the_dimension(
    learned_checkpoint, overrides, dimension, theirs, mine
):
    with pytest.raises(ConfigError) as exc:
        build_controller(with_checkpoint(learned_checkpoint), **overrides)
    message = str(exc.value)
    assert f"{dimension} = {theirs}" in message and f"{dimension} = {mine}" in message
    others = {"num_samples (N)", "horizon (H)", "action_dim (A)"} - {dimension}
    assert not any(o in message for o in others)


def test_learned_update_for_another_control_dimension_fails(tmp_path):
    if "learned" not in registry.available("updates"):
        pytest.skip("l2o's learned update is not installed")
    learned = registry.load("updates", "learned")
    path = learned(learned.make_config({"hidden": 8}), 8, 30, 2).save(tmp_path / "a2.pt")
    with pytest.raises(ConfigError, match=r"action_dim \(A\) = 2.*action_dim \(A\) = 1"):
        build_controller(with_checkpoint(path), num_samples=8, horizon=30)


def test_l2o_eval_refuses_before_running_any_episode(learned_checkpoint, tmp_path, capsys):
    # 8 matches the checkpoint, 4 does not: the error must come before the 8-sample run.
    config = tmp_path / "mixed.yaml"
    config.write_text(
        "task: {name: cartpole}\n"
        "controller: {horizon: 30}\n"
        "sampler: {name: halton}\n"
        f"update: {{name: learned, checkpoint: {learned_checkpoint}}}\n"
        "eval: {samples: [8, 4], episodes: 30}\n"
    )
    out = tmp_path / "out"
    start = time.perf_counter()
    rc = l2o_main(["eval", str(config), "--no-progress", "--out", str(out)])
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    assert rc == 2
    assert "num_samples (N) = 8" in err and "num_samples (N) = 4" in err
    assert not (out / "eval.json").exists()
    assert elapsed < 20  # 30 Cartpole episodes at N=8 would take far longer
