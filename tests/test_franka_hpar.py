"""The horizon-parallel Franka rollout (``rollout: horizon``) against the serial kernel and
the torch reference, on Warp's CPU device, and on CUDA (``gpu`` marker) against the CPU."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("warp")
from tensordict import TensorDict  # noqa: E402

from l2o.config import ConfigError, build  # noqa: E402
from l2o.costs.base import WeightedSum  # noqa: E402
from l2o.costs.franka import (  # noqa: E402
    FrankaGoalConfig,
    FrankaGoalCost,
    FrankaJointLimitCost,
    FrankaSmoothnessConfig,
    FrankaSmoothnessCost,
    FrankaStopCost,
    FrankaVelocityLimitCost,
    default_reacher_cost,
)
from l2o.costs.generic import ControlEffortCost  # noqa: E402
from l2o.dynamics.franka import FrankaConfig, FrankaDynamics, FrankaTorchDynamics  # noqa: E402


def _problem(b: int, n: int, h: int, seed: int = 0):
    """Start states near and beyond the joint limits, actions beyond the bounds (clamped)."""
    g = torch.Generator().manual_seed(seed)
    r = FrankaTorchDynamics().robot
    lo, hi = torch.tensor(r.q_min).float(), torch.tensor(r.q_max).float()
    state = torch.zeros(b, 22)
    state[:, :7] = lo + (hi - lo) * torch.rand(b, 7, generator=g) * 1.1 - 0.05 * (hi - lo)
    state[:, 7:14] = 2.0 * torch.randn(b, 7, generator=g)
    state[:, 21] = torch.rand(b, generator=g)
    actions = 6.0 * torch.randn(b, n, h, 7, generator=g)
    goal = torch.tensor([0.5, 0.1, 0.4]) + 0.2 * torch.randn(b, 3, generator=g)
    goal_quat = torch.nn.functional.normalize(torch.randn(b, 4, generator=g), dim=-1)
    context = TensorDict({"goal": goal, "goal_quat": goal_quat}, batch_size=[b])
    return state, actions, context


def _with_orientation():
    return WeightedSum(
        [
            FrankaGoalCost(FrankaGoalConfig(orientation=2.0, orientation_terminal=5.0)),
            FrankaJointLimitCost(),
            FrankaVelocityLimitCost(),
            FrankaStopCost(),
            FrankaSmoothnessCost(FrankaSmoothnessConfig(effort=0.1)),
        ],
        [1.0, 2.0, 0.5, 3.0, 1.5],
    )


COSTS = {
    "reacher": default_reacher_cost,
    "orientation": _with_orientation,
    "goal_only": lambda: FrankaGoalCost(),
}
SCHEDULES = ["storm", "uniform"]


@pytest.fixture(scope="module")
def models():
    return {
        (rollout, schedule): FrankaDynamics(FrankaConfig(rollout=rollout, schedule=schedule))
        for rollout in ("serial", "horizon")
        for schedule in SCHEDULES
    }


@pytest.mark.parametrize("cost_name", sorted(COSTS))
@pytest.mark.parametrize("schedule", SCHEDULES)
@pytest.mark.parametrize(("b", "n", "h"), [(1, 16, 30), (3, 40, 30), (2, 7, 1), (4, 5, 45)])
def test_costs_match_the_serial_kernel_through_the_model(models, cost_name, schedule, b, n, h):
    state, actions, context = _problem(b, n, h, seed=b * 100 + h)
    cost = COSTS[cost_name]()
    want = models["serial", schedule].rollout_cost(state, actions, cost, context)
    got = models["horizon", schedule].rollout_cost(state, actions, cost, context)
    assert got.shape == (b, n)
    # the only difference: sin/cos per step instead of the serial kernel's incremental rotation
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize(("b", "n", "h"), [(1, 16, 30), (3, 40, 30), (2, 7, 1)])
def test_states_equal_the_serial_kernel_exactly(models, b, n, h):
    """Same recurrence in the same float32 order: bit-identical states."""
    state, actions, _ = _problem(b, n, h, seed=7)
    want = models["serial", "storm"].rollout(state, actions)
    got = models["horizon", "storm"].rollout(state, actions)
    assert torch.equal(got, want)


def _direct(model, state, actions, context, cost, steps, with_states=False):
    """``launch`` with an explicit step count per thread: cost (B, N) and states."""
    from l2o.costs.franka import fused_params
    from l2o.kernels.franka_warp_hpar import launch

    b, n, h, _ = actions.shape
    params, use_rot = fused_params(cost)
    out = torch.empty(b, n, device=actions.device)
    states = torch.empty(b, n, h, 22, device=actions.device) if with_states else None
    goal_quat = context["goal_quat"] if use_rot else None
    params = params.to(actions.device)
    launch(model, state, actions, context["goal"], goal_quat, params, states, out, steps=steps)
    return out, states


@pytest.mark.parametrize("cost_name", sorted(COSTS))
@pytest.mark.parametrize(("h", "steps"), [(30, 1), (30, 4), (30, 7), (30, 29), (30, 30), (5, 2)])
def test_every_split_of_the_horizon_matches_the_serial_kernel(models, cost_name, h, steps):
    """L steps per thread (the GPU's choice depends on its size, the CPU's is L = H): costs
    as the serial kernel's, states bit-identical, for splits with and without a remainder."""
    state, actions, context = _problem(3, 11, h, seed=steps)
    cost = COSTS[cost_name]()
    want = models["serial", "storm"].rollout_cost(state, actions, cost, context)
    got, states = _direct(models["horizon", "storm"], state, actions, context, cost, steps, True)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-4)
    assert torch.equal(states, models["serial", "storm"].rollout(state, actions))


def test_the_cpu_walks_the_whole_horizon_per_thread():
    """Warp's CPU threads run one after another: splitting would only re-run steps."""
    from l2o.kernels.franka_warp_hpar import steps_per_thread

    assert steps_per_thread(1, 512, 30, torch.device("cpu")) == 30


def test_costs_match_the_torch_reference(models):
    """Against an independent implementation: torch loop over H, pytorch-kinematics FK."""
    pytest.importorskip("pytorch_kinematics")
    state, actions, context = _problem(3, 40, 30)
    cost = _with_orientation()
    want = FrankaTorchDynamics().rollout_cost(state, actions, cost, context)
    got = models["horizon", "storm"].rollout_cost(state, actions, cost, context)
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-2)


def test_foreign_cost_takes_the_generic_path(models):
    """A non-Franka term: states from the horizon-parallel kernel, cost in torch."""
    state, actions, context = _problem(2, 9, 30)
    cost = WeightedSum(
        [FrankaJointLimitCost(), ControlEffortCost(ControlEffortCost.Config())], [1.0, 0.3]
    )
    want = models["serial", "storm"].rollout_cost(state, actions, cost, context)
    got = models["horizon", "storm"].rollout_cost(state, actions, cost, context)
    torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)


def test_new_inputs_give_new_results(models):
    """The per-shape scratch of the split kernels is reused: each call still reads its own
    inputs."""
    state, actions, context = _problem(2, 9, 30)
    cost = default_reacher_cost()
    for scale in (1.0, 0.3, -0.7):
        want = models["serial", "storm"].rollout_cost(state, scale * actions, cost, context)
        for steps in (1, 30):
            model = models["horizon", "storm"]
            got, _ = _direct(model, state, scale * actions, context, cost, steps)
            torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-4)


def test_bad_rollout_is_a_config_error():
    with pytest.raises(ConfigError, match="rollout.*'serial', 'horizon'"):
        build(FrankaConfig, {"rollout": "parallel"})


@pytest.mark.gpu
def test_cuda_matches_cpu(models):
    """CUDA, graphed (first call captures, later ones replay) and inside a caller's torch
    CUDA graph capture, against the CPU serial kernel."""
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    from l2o.kernels.franka_warp_hpar import steps_per_thread

    dev = torch.device("cuda")
    # one step per thread until the threads would exceed the resident slots, then more
    assert steps_per_thread(1, 512, 30, dev) == 1
    assert steps_per_thread(4096, 4096, 30, dev) == 30
    state, actions, context = _problem(3, 11, 30)
    cost = _with_orientation()
    want = models["serial", "storm"].rollout_cost(state, actions, cost, context)
    model = FrankaDynamics(FrankaConfig(rollout="horizon"))
    for steps in (1, 7, 30):
        got, _ = _direct(model, state.to(dev), actions.to(dev), context.to(dev), cost, steps)
        torch.testing.assert_close(got.cpu(), want, rtol=1e-4, atol=1e-2)
    for b, n, h in [(1, 512, 30), (4, 64, 30), (2, 7, 45)]:
        state, actions, context = _problem(b, n, h, seed=b + n)
        cost = _with_orientation()
        want = models["serial", "storm"].rollout_cost(state, actions, cost, context)
        model = FrankaDynamics(FrankaConfig(rollout="horizon"))
        ctx = context.to(dev)
        for scale in (1.0, 1.0, 1.0, 0.5):
            got = model.rollout_cost(state.to(dev), (scale * actions).to(dev), cost, ctx)
        want2 = models["serial", "storm"].rollout_cost(state, 0.5 * actions, cost, context)
        torch.testing.assert_close(got.cpu(), want2, rtol=1e-4, atol=1e-2)
        states = model.rollout(state.to(dev), actions.to(dev))
        torch.testing.assert_close(
            states.cpu(), models["serial", "storm"].rollout(state, actions), atol=1e-4, rtol=1e-4
        )
        # launched inside a torch CUDA graph (as l2o.cuda_graph does)
        eager = FrankaDynamics(FrankaConfig(rollout="horizon", cuda_graph=False))
        s, a = state.to(dev), actions.to(dev)
        eager.rollout_cost(s, a, cost, ctx)  # loads the module and allocates outside
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph):
            out = eager.rollout_cost(s, a, cost, ctx)
        graph.replay()
        torch.cuda.synchronize()
        torch.testing.assert_close(out.cpu(), want, rtol=1e-4, atol=1e-2)


def test_nearest_rank_percentiles():
    from l2o.bench.franka_gpu import _p50_p99_ms

    times = [i / 1000 for i in range(100, 0, -1)]  # 1..100 ms, unsorted
    assert _p50_p99_ms(times) == pytest.approx((50.0, 99.0))
    assert _p50_p99_ms([0.002]) == pytest.approx((2.0, 2.0))


def test_learned_bench_mode_times_the_obstacles_learner(tmp_path):
    """``--mode learned`` on the CPU: the eager step of the Obstacles controller with the
    learned_residual rule of the preset's width, its collision cost on the rolled-out
    states, with the horizon-parallel rollout; the JSON says the weights are untrained."""
    import json

    from l2o.bench.franka import main
    from l2o.bench.franka_gpu import _learned_controller

    controller, td = _learned_controller(4, 1, 30, torch.device("cpu"), "horizon", None, 1024)
    assert controller.update_rule.net.spec.hidden == 1024
    assert controller.dynamics.config.rollout == "horizon"
    assert {type(t).__name__ for t in controller.cost.terms} >= {"SphereCollisionCost"}
    out = tmp_path / "learned.json"
    argv = ["--mode", "learned", "--samples", "4", "--batch", "1", "--reps", "3"]
    assert main([*argv, "--warmup", "1", "--rollout", "horizon", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["rollout"] == "horizon" and "random initial weights" in row["weights"]
    assert 0 < row["eager_p50_ms"] <= row["eager_p99_ms"]


def test_split_bench_mode_times_every_split_up_to_the_horizon(tmp_path):
    import json

    from l2o.bench.franka import main

    out = tmp_path / "split.json"
    argv = ["--mode", "split", "--samples", "4", "--batch", "1", "--horizon", "6"]
    assert main([*argv, "--reps", "2", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert {k for k in row if k.endswith("_ms")} == {
        "serial_ms",
        "L1_ms",
        "L2_ms",
        "L3_ms",
        "L5_ms",
    }
    assert row["auto_L"] == 6 and row["clock"] == "process CPU time"
