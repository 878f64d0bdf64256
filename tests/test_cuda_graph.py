"""The CUDA-graph controller (l2o.cuda_graph) against the eager MPCController.

On a CPU: the clear errors, and the graph wrapper's buffer and TensorDict logic with the
capture replaced by an eager run into the same static buffers (``_emulate``), which must
give the eager controller's outputs bit for bit. On CUDA (``gpu`` marker): the captured
graph, replayed with new inputs for 20 closed-loop steps, against the eager controller.
"""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("warp")
from tensordict import TensorDict  # noqa: E402

from l2o.api import build_controller  # noqa: E402
from l2o.config import ConfigError  # noqa: E402
from l2o.cuda_graph import CudaGraphController, warp_stream  # noqa: E402
from l2o.updates.mppi import MPPIConfig, MPPIUpdate  # noqa: E402

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")

FRANKA = {"task": {"name": "franka_reacher"}}
CARTPOLE = {"task": {"name": "cartpole"}}
GAUSSIAN_CARTPOLE = {"task": {"name": "cartpole"}, "sampler": {"name": "gaussian"}}


class MomentumMPPI(MPPIUpdate):
    """MPPI plus a recurrent momentum term (exercises the ``update_state`` path)."""

    def initial_state(self, batch_size, device, dtype):
        shape = (batch_size, self.horizon, self.action_dim)
        return TensorDict(
            {"velocity": torch.zeros(shape, device=device, dtype=dtype)}, batch_size=[batch_size]
        )

    def _update(self, mean, cov, costs, samples, state):
        new_mean, cov, _ = super()._update(mean, cov, costs, samples, state)
        velocity = state.get("velocity")
        new_mean = new_mean + 0.5 * velocity
        return new_mean, cov, state.empty().set("velocity", new_mean - mean)


def _problem(ctrl, batch: int, device, seed: int = 0):
    """A reset TensorDict (B,) on ``device`` with start states (and Franka goals)."""
    g = torch.Generator().manual_seed(seed)
    td = ctrl.reset(batch_size=batch)
    if ctrl.dynamics.state_dim == 22:
        from l2o.robots.panda import load_panda

        state = torch.zeros(batch, 22)
        state[:, :7] = torch.as_tensor(load_panda().ready, dtype=torch.float32)
        state[:, :7] += 0.05 * torch.randn(batch, 7, generator=g)
        td["goal"] = torch.tensor([0.45, 0.1, 0.45]) + 0.1 * torch.randn(batch, 3, generator=g)
        td["goal_quat"] = torch.tensor([[0.0, 1.0, 0.0, 0.0]]).expand(batch, 4).clone()
    else:
        state = 0.2 * torch.randn(batch, 4, generator=g)
    td["state"] = state
    return td.to(device)


def _closed_loop(eager, graphed, batch, steps, device, change_goal_at=None, exact=True):
    """Run both controllers on their own closed loops; compare every step's outputs."""
    tda = _problem(eager, batch, device)
    tdb = _problem(graphed, batch, device)
    actions = []
    for t in range(steps):
        if change_goal_at is not None and t == change_goal_at:
            for td in (tda, tdb):  # a new context each replay must be seen
                td["goal"] = td["goal"] + torch.tensor([0.0, 0.1, -0.05], device=device)
        tda, tdb = eager(tda), graphed(tdb)
        fa, fb = tda.flatten_keys(), tdb.flatten_keys()
        assert set(fa.keys()) == set(fb.keys())
        for key in fa.keys():
            a, b = fa[key], fb[key]
            assert a.shape == b.shape and a.dtype == b.dtype, key
            if exact or a.dtype == torch.bool:
                assert torch.equal(a, b), (t, key)
            else:
                torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5, msg=f"step {t}, {key}")
        actions.append(tdb["action"])
        for td, ctrl in ((tda, eager), (tdb, graphed)):
            td["state"] = ctrl.dynamics.step(td["state"], td["action"])
    if getattr(graphed, "clone_outputs", True):
        # the inputs changed every step, and outputs kept from earlier steps stay as they were
        assert not torch.equal(actions[0], actions[-1])
    else:  # views of the static buffers: the last step overwrote the first step's action
        assert torch.equal(actions[0], actions[-1])
    return actions


# -- CPU -----------------------------------------------------------------------------------
def test_cpu_tensors_are_refused():
    graphed = build_controller(CARTPOLE, num_samples=4, horizon=10).cuda_graph()
    td = _problem(graphed.controller, 2, "cpu")
    with pytest.raises(ConfigError, match="cuda_graph: the state is on device 'cpu'"):
        graphed(td)


def test_non_capturable_rule_is_refused():
    class HostRule(MPPIUpdate):
        capturable = False

    update = HostRule(MPPIConfig(), 4, 10, 1)
    ctrl = build_controller(CARTPOLE, num_samples=4, horizon=10, update=update)
    with pytest.raises(ConfigError, match="HostRule has capturable = False"):
        CudaGraphController(ctrl)
    with pytest.raises(ConfigError, match="warmup must be >= 1"):
        CudaGraphController(build_controller(CARTPOLE, num_samples=4, horizon=10), warmup=0)


@pytest.mark.parametrize(
    "source, options",
    [
        (CARTPOLE, {"include_mean": True, "include_best": True, "action": "sample"}),
        (GAUSSIAN_CARTPOLE, {"action": "best", "record_samples": True, "tail": "zero"}),
        (FRANKA, {"include_best": True}),
    ],
    ids=["cartpole-sample", "cartpole-fresh-best", "franka"],
)
@pytest.mark.parametrize("clone", [True, False])
def test_static_buffer_logic_matches_eager(monkeypatch, source, options, clone):
    monkeypatch.setattr(CudaGraphController, "_emulate", True)
    eager = build_controller(source, num_samples=8, horizon=12, **options)
    graphed = build_controller(source, num_samples=8, horizon=12, **options)
    graphed = graphed.cuda_graph(clone_outputs=clone)
    change = 3 if source is FRANKA else None
    _closed_loop(eager, graphed, 3, 6, "cpu", change_goal_at=change)
    assert graphed.num_graphs == 1
    assert graphed.config is graphed.controller.config  # attributes pass through


def test_update_state_travels(monkeypatch):
    monkeypatch.setattr(CudaGraphController, "_emulate", True)
    rules = [MomentumMPPI(MPPIConfig(temperature=0.5), 8, 12, 1) for _ in range(2)]
    eager = build_controller(CARTPOLE, num_samples=8, horizon=12, update=rules[0])
    graphed = build_controller(CARTPOLE, num_samples=8, horizon=12, update=rules[1])
    graphed = graphed.cuda_graph()
    _closed_loop(eager, graphed, 2, 5, "cpu")


# -- CUDA ----------------------------------------------------------------------------------
@pytest.mark.gpu
@cuda
@pytest.mark.parametrize(
    "source, options",
    [
        (FRANKA, {"include_best": True, "include_mean": True}),
        (CARTPOLE, {"include_mean": True, "action": "sample"}),
        (GAUSSIAN_CARTPOLE, {"action": "best"}),
    ],
    ids=["franka", "cartpole-sample", "cartpole-fresh-best"],
)
def test_graph_matches_eager_on_cuda(source, options):
    n = 64 if source is FRANKA else 16
    eager = build_controller(source, num_samples=n, horizon=30, **options)
    graphed = build_controller(source, num_samples=n, horizon=30, **options).cuda_graph()
    change = 10 if source is FRANKA else None
    _closed_loop(eager, graphed, 4, 20, "cuda", change_goal_at=change, exact=False)
    assert graphed.num_graphs == 1
    # another batch size is another graph; the first one stays valid
    _closed_loop(eager, graphed, 2, 3, "cuda", exact=False)
    assert graphed.num_graphs == 2


@pytest.mark.gpu
@cuda
def test_update_state_on_cuda():
    rules = [MomentumMPPI(MPPIConfig(temperature=0.5), 16, 30, 1) for _ in range(2)]
    eager = build_controller(CARTPOLE, num_samples=16, update=rules[0])
    graphed = build_controller(CARTPOLE, num_samples=16, update=rules[1]).cuda_graph()
    _closed_loop(eager, graphed, 3, 20, "cuda", exact=False)


@pytest.mark.gpu
@cuda
def test_franka_rollout_inside_a_torch_capture():
    """FrankaDynamics launches its kernel on torch's capturing stream (no Warp graph)."""
    from l2o.costs.franka import default_reacher_cost
    from l2o.dynamics.franka import FrankaDynamics

    model, cost = FrankaDynamics(), default_reacher_cost()
    g = torch.Generator().manual_seed(0)
    dev = torch.device("cuda")
    state = torch.zeros(2, 22, device=dev)
    actions = torch.randn(2, 32, 30, 7, generator=g).to(dev)
    context = TensorDict({"goal": torch.tensor([[0.5, 0.0, 0.4]] * 2, device=dev)}, [2])
    expected = model.rollout_cost(state, actions, cost, context)
    stream = torch.cuda.Stream()
    stream.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(stream):
        warp_stream()  # the Warp stream object is made before the capture, not during it
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph, stream=stream):
        out = model.rollout_cost(state, actions, cost, context)
    graph.replay()
    torch.testing.assert_close(out, expected)
    actions.mul_(0.5)
    graph.replay()
    torch.testing.assert_close(out, model.rollout_cost(state, actions, cost, context))
