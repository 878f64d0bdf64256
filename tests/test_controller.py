"""The MPC controller: shapes, determinism, the distribution in the TensorDict, NaN safety."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from l2o.api import build_controller
from l2o.controller import MPCConfig, MPCController
from l2o.costs.base import Cost
from l2o.dynamics.base import Dynamics
from l2o.samplers.qmc import HaltonConfig, HaltonSampler
from l2o.shift import shift
from l2o.tasks.cartpole import CartpoleTask
from l2o.updates.cem import CEMConfig, CEMUpdate
from l2o.updates.mppi import MPPIConfig, MPPIUpdate

TASK = CartpoleTask()


def controller(num_samples=8, horizon=10, sampler=None, update=None, **mpc):
    config = {
        "controller": {"num_samples": num_samples, "horizon": horizon, **mpc},
        "sampler": sampler or {"name": "bspline", "num_knots": 4, "base": {"name": "halton"}},
        "update": update or {"name": "mppi", "temperature": 1.0},
    }
    return build_controller(config, task=TASK)


def states(batch_size, seed=0):
    g = torch.Generator().manual_seed(seed)
    s = torch.rand(batch_size, 4, generator=g) - 0.5
    s[:, 2] += 3.0
    return s


def run(ctrl, state, steps):
    """``steps`` controller steps from a fixed state (no plant): the actions, (T, B, A)."""
    td = ctrl.reset(TensorDict({"state": state.clone()}, batch_size=[state.shape[0]]))
    actions = []
    for _ in range(steps):
        td = ctrl(td)
        actions.append(td["action"].clone())
    return torch.stack(actions), td


@pytest.mark.parametrize("batch_size", [1, 3])
@pytest.mark.parametrize("num_samples,horizon", [(1, 1), (4, 5), (16, 12)])
@pytest.mark.parametrize("extra", [False, True])
def test_output_shapes(batch_size, num_samples, horizon, extra):
    ctrl = controller(
        num_samples, horizon, include_mean=extra, include_best=extra, record_samples=True
    )
    td = ctrl.reset(batch_size=batch_size)
    td["state"] = states(batch_size)
    for _ in range(2):
        td = ctrl(td)
    n = num_samples + 2 * extra
    b, h = batch_size, horizon
    assert td["action"].shape == (b, 1)
    mpc = td["mpc"]
    assert mpc.batch_size == (b,)
    for key in ("mean", "cov", "best", "plan"):
        assert mpc[key].shape == (b, h, 1), key
    assert mpc["costs"].shape == (b, n)
    assert mpc["samples"].shape == (b, n, h, 1)
    assert mpc["all_nonfinite"].shape == (b,)
    assert torch.isfinite(td["action"]).all()
    assert (td["action"].abs() <= 10.0).all()


def test_extra_candidates_are_the_mean_and_previous_best():
    ctrl = controller(4, 6, include_mean=True, include_best=True, record_samples=True)
    td = ctrl.reset(batch_size=2)
    td["state"] = states(2)
    td = ctrl(td)
    mean, best = td["mpc", "mean"].clone(), td["mpc", "best"].clone()
    td = ctrl(td)
    samples = td["mpc", "samples"]
    torch.testing.assert_close(samples[:, 4], mean)
    torch.testing.assert_close(samples[:, 5], best)


@pytest.mark.parametrize("action", ["mean", "sample", "best"])
@pytest.mark.parametrize(
    "sampler", [{"name": "gaussian"}, {"name": "bspline", "base": {"name": "gaussian"}}]
)
def test_deterministic_under_a_seed(action, sampler):
    a1, _ = run(controller(8, 10, sampler=sampler, action=action, seed=4), states(3), 5)
    a2, _ = run(controller(8, 10, sampler=sampler, action=action, seed=4), states(3), 5)
    torch.testing.assert_close(a1, a2, rtol=0, atol=0)
    # reset() restarts the streams: the same controller replays the same actions.
    ctrl = controller(8, 10, sampler=sampler, action=action, seed=4)
    first, _ = run(ctrl, states(3), 5)
    again, _ = run(ctrl, states(3), 5)
    torch.testing.assert_close(first, again, rtol=0, atol=0)
    other, _ = run(controller(8, 10, sampler=sampler, action=action, seed=5), states(3), 5)
    assert not torch.equal(a1, other)


def test_distribution_travels_in_the_tensordict():
    ctrl = controller(8, 10, tail="repeat")
    s_a, s_b = states(2, seed=1), states(2, seed=2)
    td_a = ctrl.reset(TensorDict({"state": s_a}, batch_size=[2]))
    td_b = ctrl.reset(TensorDict({"state": s_b}, batch_size=[2]))
    # Interleaving two sets of episodes on one controller ...
    td_a = ctrl(td_a)
    td_b = ctrl(td_b)
    td_a = ctrl(td_a)
    # ... gives what each gets alone: the controller keeps no hidden per-episode state.
    alone, td_alone = run(ctrl, s_a, 2)
    torch.testing.assert_close(td_a["action"], alone[-1])
    torch.testing.assert_close(td_a["mpc", "mean"], td_alone["mpc", "mean"])
    # The stored warm start is the shifted plan, and the mean action is the plan's first.
    mpc = td_a["mpc"]
    torch.testing.assert_close(mpc["mean"], shift(mpc["plan"], "repeat"))
    torch.testing.assert_close(td_a["action"], mpc["plan"][:, 0])
    # Editing the entry changes the next step: the controller reads it.
    edited = td_a.clone()
    edited["mpc", "mean"] = torch.full_like(mpc["mean"], 7.0)
    assert not torch.allclose(ctrl(edited)["mpc", "plan"], ctrl(td_a.clone())["mpc", "plan"])


def test_zero_tail_resets_the_covariance_tail():
    ctrl = controller(8, 6, tail="zero", update={"name": "mppi", "cov_step_size": 0.5})
    _, td = run(ctrl, states(2), 2)
    mpc = td["mpc"]
    assert (mpc["mean"][:, -1] == 0).all()
    torch.testing.assert_close(mpc["mean"][:, :-1], mpc["plan"][:, 1:])
    noise_std = ctrl.config.noise_std
    torch.testing.assert_close(mpc["cov"][:, -1], torch.full((2, 1), noise_std**2))


def test_best_action_is_the_cheapest_candidate():
    ctrl = controller(8, 6, action="best", record_samples=True)
    td = ctrl.reset(batch_size=3)
    td["state"] = states(3)
    td = ctrl(td)
    costs, samples = td["mpc", "costs"], td["mpc", "samples"]
    best = samples[torch.arange(3), costs.argmin(-1), 0]
    torch.testing.assert_close(td["action"], best)
    torch.testing.assert_close(
        td["mpc", "best"][:, :-1], samples[torch.arange(3), costs.argmin(-1), 1:]
    )


def test_first_step_initialises_a_missing_distribution():
    ctrl = controller(4, 5)
    td = TensorDict({"state": states(2)}, batch_size=[2])
    td = ctrl(td)  # no reset: the controller starts the episode itself
    assert "mpc" in td.keys() and td["action"].shape == (2, 1)


class NaNCost(Cost):
    """A cost that is ``value`` (NaN) for the samples in ``bad`` (all when None), else finite."""

    def __init__(self, bad=None, value=torch.nan):
        super().__init__(None)
        self.bad, self.value = bad, value

    def total(self, states, actions, context=None):
        cost = states[..., 0].pow(2).sum(-1) + actions[..., 0].pow(2).sum(-1)
        if self.bad is None:
            return torch.full_like(cost, self.value)
        cost = cost.clone()
        cost[:, self.bad] = self.value
        return cost


@pytest.mark.parametrize("update", [{"name": "mppi"}, {"name": "cem", "elite_fraction": 0.5}])
def test_no_nan_action_when_costs_are_nan(update):
    ctrl = controller(8, 6, update=update, include_mean=True)
    ctrl.cost = NaNCost()
    actions, td = run(ctrl, states(2), 3)
    assert torch.isfinite(actions).all()
    assert td["mpc", "all_nonfinite"].all()
    # With every cost NaN the plan stays the warm start (the initial mean of zeros).
    assert (actions == 0).all()
    assert torch.isfinite(td["mpc", "mean"]).all() and torch.isfinite(td["mpc", "cov"]).all()
    # Some NaN costs: those samples are ignored and the others still update.
    ctrl.cost = NaNCost(bad=[0, 2, 5])
    actions, td = run(ctrl, states(2), 3)
    assert torch.isfinite(actions).all()
    assert not td["mpc", "all_nonfinite"].any()
    assert (actions != 0).any()


def test_no_nan_action_from_a_nan_state():
    ctrl = controller(8, 6, include_best=True)
    state = states(2)
    state[0] = torch.nan  # env 0's rollout diverges; env 1 is healthy
    actions, td = run(ctrl, state, 3)
    assert torch.isfinite(actions).all()
    assert td["mpc", "all_nonfinite"].tolist() == [True, False]
    assert torch.isfinite(td["mpc", "mean"]).all()
    assert torch.isfinite(td["mpc", "best"]).all()


def test_init_tail_appends_the_initial_mean():
    ctrl = controller(8, 6, tail="init", init_mean=2.5)
    _, td = run(ctrl, states(2), 2)
    mpc = td["mpc"]
    torch.testing.assert_close(mpc["mean"][:, -1], torch.full((2, 1), 2.5))
    torch.testing.assert_close(mpc["mean"][:, :-1], mpc["plan"][:, 1:])
    torch.testing.assert_close(mpc["best"][:, -1], torch.full((2, 1), 2.5))


@pytest.mark.parametrize("value", [torch.nan, -torch.inf])
def test_best_action_ignores_nonfinite_costs(value):
    ctrl = controller(8, 6, action="best", record_samples=True)
    ctrl.cost = NaNCost(bad=[1, 4, 6], value=value)
    td = ctrl.reset(batch_size=2)
    td["state"] = states(2)
    td = ctrl(td)
    costs, samples = td["mpc", "costs"], td["mpc", "samples"]
    assert not costs[:, [1, 4, 6]].isfinite().any()
    cheapest = torch.where(costs.isfinite(), costs, torch.inf).argmin(-1)
    torch.testing.assert_close(td["action"], samples[torch.arange(2), cheapest, 0])
    torch.testing.assert_close(td["mpc", "best"][:, :-1], samples[torch.arange(2), cheapest, 1:])


class Integrator(Dynamics):
    """x_{t+1} = x_t + u_t, unbounded."""

    state_dim = 2
    action_dim = 2

    def __init__(self):
        super().__init__(None)

    def step(self, state, action):
        return state + action


class Quadratic(Cost):
    """C = sum_t |x_t - goal|^2: for one step the optimum is u = goal - x_0."""

    def __init__(self, goal):
        super().__init__(None)
        self.goal = goal

    def running(self, states, actions, context):
        return (states - self.goal).pow(2).sum(-1)


@pytest.mark.parametrize(
    "update",
    [
        MPPIConfig(temperature=0.1, normalize_costs="minmax", cov_step_size=0.5),
        CEMConfig(elite_fraction=0.1, cov_step_size=0.5),
    ],
)
def test_repeated_steps_converge_to_the_analytic_optimum(update):
    """On x' = x + u with a quadratic cost the one-step optimum is u = goal - x0; warm
    starting from the same state, the controller's plan must converge to it."""
    n, h, a = 64, 1, 2
    sampler = HaltonSampler(HaltonConfig(), n, h, a)
    rule_cls = MPPIUpdate if isinstance(update, MPPIConfig) else CEMUpdate
    goal = torch.tensor([0.3, -1.2])
    ctrl = MPCController(
        MPCConfig(num_samples=n, horizon=h, noise_std=1.0, tail="repeat"),
        sampler,
        Integrator(),
        Quadratic(goal),
        rule_cls(update, n, h, a),
    )
    x0 = torch.tensor([[0.5, 0.4], [-1.0, 2.0]])
    td = ctrl.reset(TensorDict({"state": x0}, batch_size=[2]))
    for _ in range(15):
        td = ctrl(td)
    torch.testing.assert_close(td["action"], goal - x0, atol=0.02, rtol=0)
    assert (td["mpc", "cov"] < 0.1).all()  # the adapted covariance has shrunk


def test_is_init_restarts_only_its_rows():
    """``is_init`` (TorchRL's InitTracker) restarts the flagged rows from the initial
    distribution; the other rows keep their plan, exactly as without the flag."""
    ctrl = controller(8, 6, include_best=True)
    state = states(3)
    _, td = run(ctrl, state, 3)
    flagged = td.clone()
    flagged["is_init"] = torch.tensor([[False], [True], [False]])
    flagged = ctrl(flagged)
    plain = ctrl(td.clone())
    fresh_action, fresh = run(controller(8, 6, include_best=True), state[1:2], 1)
    assert torch.equal(flagged["action"][1:2], fresh_action[0])
    assert torch.equal(flagged["mpc", "mean"][1:2], fresh["mpc", "mean"])
    for row in (0, 2):
        assert torch.equal(flagged["action"][row], plain["action"][row])
        assert torch.equal(flagged["mpc", "best"][row], plain["mpc", "best"][row])
    assert not torch.equal(flagged["action"][1], plain["action"][1])


@pytest.mark.parametrize("strided", [True, False])
@pytest.mark.parametrize("fixed", [True, False])
def test_one_pass_cpu_sampling_gives_torch_s_floats(fixed, strided):
    """The candidates written in one pass (the CPU's Warp kernel, with and without the
    clip, shared or per-environment strided perturbations, into the candidate buffer's
    strided rows) equal ``clip(mean + sqrt(cov) eps)`` of plain torch bit for bit, NaN where it
    has NaN (whose bit patterns differ between torch's own kernels)."""
    g = torch.Generator().manual_seed(3)
    b, n, h, a = 3, 9, 10, 1
    mean = 3.0 * torch.randn(b, h, a, generator=g)
    mean[1, 2, 0] = torch.nan
    cov = torch.rand(b, h, a, generator=g) + 0.1
    eps = torch.randn(*(() if fixed else (b,)), h, n, a, generator=g).transpose(-3, -2)
    if not strided:
        eps = eps.contiguous()
    for clip in (True, False):
        ctrl = controller(num_samples=n, horizon=h, clip_samples=clip)
        low, high = ctrl._bounds(mean)
        want = mean[:, None] + cov.sqrt()[:, None] * eps
        if clip:
            want = torch.maximum(torch.minimum(want, high), low)
        out = torch.full((b, n + 2, h, a), 7.0)
        ctrl._sample_into(out[:, :n], mean, cov, eps, (low, high))
        assert ctrl._fused_sampler is not None  # the kernel ran
        got = out[:, :n]
        assert torch.equal(got.isnan(), want.isnan()) and want.isnan().any()
        bits = torch.where(want.isnan(), 0, got.view(torch.int32))
        assert torch.equal(bits, torch.where(want.isnan(), 0, want.view(torch.int32)))
        assert torch.equal(out[:, n:], torch.full((b, 2, h, a), 7.0))
        with torch.inference_mode():  # inference tensors have no version counter
            again = torch.zeros_like(out)
            ctrl._sample_into(again[:, :n], mean, cov, eps.clone(), (low, high))
        assert torch.equal(torch.where(want.isnan(), 0, again[:, :n].view(torch.int32)), bits)
