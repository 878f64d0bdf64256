"""The Warp rollout and its fused costs against the torch reference (pytorch-kinematics FK),
on CPU, and on CUDA (``gpu`` marker) against the CPU results."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("warp")
from tensordict import TensorDict  # noqa: E402

from l2o.costs.base import WeightedSum  # noqa: E402
from l2o.costs.franka import (  # noqa: E402
    FrankaGoalConfig,
    FrankaGoalCost,
    FrankaJointLimitConfig,
    FrankaJointLimitCost,
    FrankaSmoothnessConfig,
    FrankaSmoothnessCost,
    FrankaStopCost,
    FrankaVelocityLimitCost,
    fused_params,
)
from l2o.costs.generic import ControlEffortCost  # noqa: E402
from l2o.dynamics.franka import (  # noqa: E402
    FrankaConfig,
    FrankaDynamics,
    FrankaTorchDynamics,
    time_steps,
)

B, N, H = 3, 40, 30


@pytest.fixture(scope="module")
def warp_model():
    return FrankaDynamics()


@pytest.fixture(scope="module")
def torch_model():
    return FrankaTorchDynamics()


@pytest.fixture(scope="module")
def problem(warp_model):
    return _problem_of(N)


def _problem_of(n: int):
    """Start states (B, 22), actions (B, n, H, 7) and goals, seeded."""
    from l2o.robots.panda import load_panda

    g = torch.Generator().manual_seed(0)
    r = load_panda()
    lo, hi = torch.tensor(r.q_min).float(), torch.tensor(r.q_max).float()
    state = torch.zeros(B, 22)
    # near and beyond the limits, so the limit terms are active for some samples
    state[:, :7] = lo + (hi - lo) * torch.rand(B, 7, generator=g) * 1.1 - 0.05 * (hi - lo)
    state[:, 7:14] = 2.0 * torch.randn(B, 7, generator=g)
    state[:, 21] = torch.rand(B, generator=g)
    actions = 6.0 * torch.randn(B, n, H, 7, generator=g)  # beyond the +-5 bound: clamped
    goal = torch.tensor([0.5, 0.1, 0.4]) + 0.2 * torch.randn(B, 3, generator=g)
    goal_quat = torch.nn.functional.normalize(torch.randn(B, 4, generator=g), dim=-1)
    context = TensorDict({"goal": goal, "goal_quat": goal_quat}, batch_size=[B])
    return state, actions, context


def all_terms():
    return [
        FrankaGoalCost(FrankaGoalConfig(orientation=2.0, orientation_terminal=5.0)),
        FrankaJointLimitCost(),
        FrankaVelocityLimitCost(),
        FrankaStopCost(),
        FrankaSmoothnessCost(FrankaSmoothnessConfig(effort=0.1)),
    ]


def test_storm_schedule():
    dts = time_steps(FrankaConfig(), 30)
    assert torch.allclose(dts[:15], torch.full((15,), 0.02, dtype=torch.float64))
    assert dts[-1] == pytest.approx(0.2)
    assert dts.sum().item() == pytest.approx(1.95)
    assert torch.all(dts[15:].diff() > 0)
    assert torch.allclose(
        time_steps(FrankaConfig(schedule="uniform"), 7), torch.full((7,), 0.02, dtype=torch.float64)
    )


def test_rollout_matches_torch_reference(warp_model, torch_model, problem):
    state, actions, _ = problem
    mine = warp_model.rollout(state, actions)
    ref = torch_model.rollout(state, actions)
    assert mine.shape == (B, N, H, 22)
    torch.testing.assert_close(mine, ref, atol=2e-5, rtol=1e-5)
    assert mine[..., 14:21].abs().max() <= 5.0  # accelerations clamped to the bound


def test_uniform_rollout_matches_step(problem):
    state, actions, _ = problem
    model = FrankaDynamics(FrankaConfig(schedule="uniform"))
    states = model.rollout(state, actions[:, :2, :5])
    x = state[:, None].expand(B, 2, 22)
    for t in range(5):
        x = model.step(x, actions[:, :2, t])
        torch.testing.assert_close(states[:, :, t], x, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("index", range(5))
def test_each_cost_term_matches_torch_reference(warp_model, torch_model, problem, index):
    state, actions, context = problem
    term = all_terms()[index]
    mine = warp_model.rollout_cost(state, actions, term, context)
    ref = torch_model.rollout_cost(state, actions, term, context)
    assert mine.shape == (B, N)
    assert ref.abs().max() > 0  # the term is active in this problem
    torch.testing.assert_close(mine, ref, rtol=1e-4, atol=1e-3)


def test_weighted_sum_is_fused_and_matches(warp_model, torch_model, problem):
    state, actions, context = problem
    cost = WeightedSum(all_terms(), [1.0, 2.0, 0.5, 3.0, 1.5])
    assert fused_params(cost) is not None
    mine = warp_model.rollout_cost(state, actions, cost, context)
    ref = torch_model.rollout_cost(state, actions, cost, context)
    torch.testing.assert_close(mine, ref, rtol=1e-4, atol=1e-2)
    # and equals the weighted sum of the single terms
    singles = sum(w * warp_model.rollout_cost(state, actions, t, context)
                  for t, w in zip(cost.terms, cost.weights))  # fmt: skip
    torch.testing.assert_close(mine, singles, rtol=1e-4, atol=1e-2)


def test_foreign_cost_takes_the_generic_path(warp_model, torch_model, problem):
    state, actions, context = problem
    cost = WeightedSum(
        [FrankaJointLimitCost(), ControlEffortCost(ControlEffortCost.Config())], [1.0, 0.3]
    )
    assert fused_params(cost) is None
    mine = warp_model.rollout_cost(state, actions, cost, context)
    ref = torch_model.rollout_cost(state, actions, cost, context)
    torch.testing.assert_close(mine, ref, rtol=1e-4, atol=1e-3)


def test_duplicate_terms_are_not_fused():
    cost = WeightedSum(
        [FrankaJointLimitCost(FrankaJointLimitConfig(margin=0.1)), FrankaJointLimitCost()],
        [1.0, 1.0],
    )
    assert fused_params(cost) is None


def test_goal_cost_prefers_samples_that_reach(warp_model, problem):
    """A plan that stays still at the goal configuration costs ~0 for the goal term."""
    state, _, _ = problem
    q = state[:1, :7].clone()
    pose, _ = warp_model.forward_kinematics(q)
    still = torch.zeros(1, 22)
    still[:, :7] = q
    context = TensorDict({"goal": pose[:, :3]}, batch_size=[1])
    c = warp_model.rollout_cost(still, torch.zeros(1, 1, H, 7), FrankaGoalCost(), context)
    assert c.abs().max() < 1e-3


@pytest.mark.gpu
def test_cuda_matches_cpu(warp_model, problem):
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    state, actions, context = problem
    cost = WeightedSum(all_terms(), [1.0] * 5)
    cpu = warp_model.rollout_cost(state, actions, cost, context)
    dev = torch.device("cuda")
    ctx = context.to(dev)
    for _ in range(3):  # first call captures the graph, later calls replay it
        gpu = warp_model.rollout_cost(state.to(dev), actions.to(dev), cost, ctx)
    torch.testing.assert_close(gpu.cpu(), cpu, rtol=1e-4, atol=1e-2)
    # replay with new inputs gives new results
    gpu2 = warp_model.rollout_cost(state.to(dev), (0.5 * actions).to(dev), cost, ctx)
    cpu2 = warp_model.rollout_cost(state, 0.5 * actions, cost, context)
    torch.testing.assert_close(gpu2.cpu(), cpu2, rtol=1e-4, atol=1e-2)
    states = warp_model.rollout(state.to(dev), actions.to(dev))
    torch.testing.assert_close(
        states.cpu(), warp_model.rollout(state, actions), atol=1e-4, rtol=1e-4
    )
    pose, spheres = warp_model.forward_kinematics(state[:, :7].to(dev))
    pose_cpu, spheres_cpu = warp_model.forward_kinematics(state[:, :7])
    torch.testing.assert_close(spheres.cpu(), spheres_cpu, atol=1e-5, rtol=0)


@pytest.mark.gpu
def test_cuda_fk_matches_the_model_on_1000_configurations(warp_model):
    """FK on the GPU: the CUDA Warp kernel against the model's own float64 FK (which the
    CPU tests hold to MuJoCo and pytorch-kinematics) to 1e-5 m, so that the check needs
    neither mujoco nor pytorch-kinematics on a GPU machine."""
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    import numpy as np

    from l2o.robots.panda import rot_to_quat_torch

    robot = warp_model.robot
    q = np.random.default_rng(11).uniform(robot.q_min, robot.q_max, size=(1000, 7))
    want = robot.fk(q)
    pose, spheres = warp_model.forward_kinematics(torch.as_tensor(q, device="cuda"))
    pose, spheres = pose.double().cpu().numpy(), spheres.double().cpu().numpy()
    assert np.abs(pose[:, :3] - want["ee_pos"]).max() < 1e-5
    assert np.abs(spheres - want["spheres"]).max() < 1e-5
    quat = rot_to_quat_torch(torch.as_tensor(want["ee_rot"])).numpy()
    assert np.abs(1 - np.abs((pose[:, 3:] * quat).sum(-1))).max() < 1e-5  # sign-invariant


def test_recorded_launch_swaps_its_inputs(torch_model, problem):
    """On the CPU a launch is recorded once per shape and replayed with the new inputs'
    addresses: every call must still read its own inputs (new tensors, non-contiguous and
    float64 ones converted) and write its own outputs, like the torch reference does."""
    state, actions, context = problem
    cost = WeightedSum(all_terms(), [1.0, 2.0, 0.5, 3.0, 1.5])
    model = FrankaDynamics()
    g = torch.Generator().manual_seed(1)
    for step in range(3):
        acts = actions + 0.5 * step * torch.randn(actions.shape, generator=g)
        if step == 1:  # a strided view: converted to a contiguous copy for the kernel
            acts = acts.transpose(0, 1).contiguous().transpose(0, 1)
        if step == 2:
            acts = acts.double()
        first = model.rollout_cost(state, acts, cost, context)
        again = model.rollout_cost(state.clone(), acts.clone(), cost, context)
        assert torch.equal(first, again)
        ref = torch_model.rollout_cost(state, acts.float(), cost, context)
        torch.testing.assert_close(first.float(), ref, rtol=1e-4, atol=1e-2)
    # states and costs recorded under different shapes keep apart
    states = model.rollout(state[:1], actions[:1, :5])
    torch.testing.assert_close(states, torch_model.rollout(state[:1], actions[:1, :5]),
                               rtol=1e-4, atol=1e-4)  # fmt: skip


@pytest.mark.parametrize("threads", [2, 3, 7])
def test_split_cpu_launch_is_bit_identical(problem, threads):
    """A CPU launch split into sample chunks run from several threads gives the single
    launch's costs and states bit for bit (each thread reads and writes only its sample)."""
    state, actions, context = problem
    cost = WeightedSum(all_terms(), [1.0, 2.0, 0.5, 3.0, 1.5])
    single = FrankaDynamics(FrankaConfig(cpu_threads=1))
    split = FrankaDynamics(FrankaConfig(cpu_threads=threads, cpu_min_chunk=1))
    assert len(split.cpu_chunks(B, N)) == threads
    g = torch.Generator().manual_seed(2)
    for step in range(2):  # the second call replays the recorded launches
        acts = actions + 0.5 * step * torch.randn(actions.shape, generator=g)
        want = single.rollout_cost(state, acts, cost, context)
        assert torch.equal(split.rollout_cost(state, acts, cost, context), want)
        assert torch.equal(split.rollout(state, acts), single.rollout(state, acts))


def test_cpu_chunks_cover_the_samples_in_order():
    model = FrankaDynamics(FrankaConfig(cpu_threads=4, cpu_min_chunk=100))
    assert model.cpu_chunks(1, 1000) == [(0, 250), (250, 500), (500, 750), (750, 1000)]
    assert model.cpu_chunks(2, 100) == [(0, 50), (50, 100)]  # 200 threads: 2 chunks
    assert model.cpu_chunks(1, 99) == [(0, 99)]  # too few to split


def test_bad_cpu_split_settings_are_config_errors():
    from l2o.config import ConfigError

    with pytest.raises(ConfigError, match="cpu_threads"):
        FrankaConfig(cpu_threads=-1)
    with pytest.raises(ConfigError, match="cpu_min_chunk"):
        FrankaConfig(cpu_min_chunk=0)


def test_split_cpu_launch_in_a_forked_child(problem):
    """A child forked after the parent made its launch pool makes its own (the parent's pool
    threads do not exist there) and gets the same costs."""
    import multiprocessing

    state, actions, context = problem
    cost = WeightedSum(all_terms(), [1.0, 2.0, 0.5, 3.0, 1.5])
    model = FrankaDynamics(FrankaConfig(cpu_threads=2, cpu_min_chunk=1))
    want = model.rollout_cost(state, actions, cost, context)  # the pool exists now
    ctx = multiprocessing.get_context("fork")
    queue = ctx.SimpleQueue()

    def child():  # forked: nothing is pickled but the result
        queue.put(model.rollout_cost(state, actions, cost, context).tolist())

    process = ctx.Process(target=child)
    process.start()
    process.join(120)
    assert process.exitcode == 0
    assert torch.equal(torch.tensor(queue.get()), want)


@pytest.mark.parametrize("n", [1, 4, 7, 24, 64, 65, 71])
def test_lanes_kernel_is_bit_identical_to_the_scalar_kernel(n):
    """The CPU's 8-samples-per-thread kernel (costs without orientation) gives the scalar
    kernel's costs bit for bit, for sample counts around its lane count (fewer than one
    group included) and split into uneven chunks, and close to the torch reference."""
    from l2o.kernels.lanes_rule import lanes_rule_matches

    if not lanes_rule_matches():
        pytest.skip("this Warp's scalar max/min differ from the lanes' rule: no lanes kernel")
    from l2o.costs.franka import default_reacher_cost

    state, actions, context = _problem_of(n)
    acts = actions
    cost = default_reacher_cost()
    scalar = FrankaDynamics(FrankaConfig(cpu_lanes=False, cpu_threads=1))
    want = scalar.rollout_cost(state, acts, cost, context)
    for threads in (1, 3):
        lanes = FrankaDynamics(FrankaConfig(cpu_threads=threads, cpu_min_chunk=1))
        chunks = lanes.cpu_chunks(B, n, 8)  # bounds at whole groups of samples
        assert [lo % 8 for lo, _ in chunks] == [0] * min(threads, -(-n // 8))
        for _ in range(2):  # recorded, then replayed
            assert torch.equal(lanes.rollout_cost(state, acts, cost, context), want)
        assert any(key[-1] for key in lanes._launches)  # the lanes kernel ran
    ref = FrankaTorchDynamics().rollout_cost(state, acts, cost, context)
    torch.testing.assert_close(want, ref, rtol=1e-4, atol=1e-2)


def test_cpu_costs_are_a_new_tensor_on_every_call():
    """The CPU launch writes into one kept buffer; what a call returns is its own copy, so
    a caller holding last step's costs (the viewer's snapshot) never sees them change."""
    from l2o.costs.franka import default_reacher_cost

    state, actions, context = _problem_of(9)
    model, cost = FrankaDynamics(FrankaConfig(cpu_threads=1)), default_reacher_cost()
    first = model.rollout_cost(state, actions, cost, context)
    kept = first.clone()
    second = model.rollout_cost(state, actions.flip(1), cost, context)
    assert second.data_ptr() != first.data_ptr()
    assert torch.equal(first, kept) and not torch.equal(second, first)
    assert torch.equal(second, first.flip(1))  # each sample's cost is its own
