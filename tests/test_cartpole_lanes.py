"""The 8-lane CPU rollout of the cart-pole (``CartpoleConfig.cpu_lanes``) against the
scalar Warp kernel (one thread per sample, the CUDA path's kernel): costs and states bit
for bit the same, for batch and sample counts that leave idle lanes in the last group,
with the lanes' vector sin and cos and with per-lane sinf and cosf calls; and the vector
sin and cos against Warp's scalar wp.sin and wp.cos."""

from __future__ import annotations

import dataclasses

import pytest
import torch

pytest.importorskip("warp")
import warp as wp  # noqa: E402

from l2o.costs.cartpole import CartpoleSwingupConfig, CartpoleSwingupCost  # noqa: E402
from l2o.dynamics import cartpole_warp  # noqa: E402
from l2o.dynamics.cartpole import CartpoleConfig, CartpoleDynamics  # noqa: E402
from l2o.kernels import cartpole_lanes  # noqa: E402
from l2o.kernels.lanes_rule import lanes_rule_matches  # noqa: E402

H = 17


def _problem(b: int, n: int, seed: int = 0):
    """Start states (B, 4) off the rail for some environments and spinning poles, forces
    (B, N, H, 1) beyond the +-10 N bound (clamped), seeded."""
    g = torch.Generator().manual_seed(seed)
    state = torch.randn(b, 4, generator=g) * torch.tensor([2.0, 3.0, 4.0, 8.0])
    actions = 15.0 * torch.randn(b, n, H, 1, generator=g)
    return state, actions


#: The lanes kernel runs only where this Warp's scalar max/min treat NaN as it does
#: (:mod:`l2o.kernels.lanes_rule`); elsewhere the dynamics use the scalar kernel alone.
pytestmark = pytest.mark.skipif(
    not lanes_rule_matches(), reason="this Warp's scalar max/min differ from the lanes' rule"
)


@pytest.fixture
def launched(monkeypatch):
    """The kernels ``wp.launch`` ran, by key, while the test ran."""
    keys = []
    launch = wp.launch

    def spy(kernel, *args, **kwargs):
        keys.append(kernel.key)
        return launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", spy)
    return keys


@pytest.fixture(params=[True, False], ids=["vector-trig", "libm-trig"])
def trig(request, monkeypatch):
    """Both forms of the lanes' sin and cos (the vector form where this machine's C
    library matches it)."""
    if request.param:
        if not cartpole_lanes.vector_trig_matches():
            pytest.skip("this C library's sinf/cosf are not glibc's FMA build")
    else:
        monkeypatch.setattr(cartpole_lanes, "vector_trig_matches", lambda: False)
    return request.param


def _both(dynamics: CartpoleConfig, cost, state, actions, return_states=True):
    lanes = cartpole_warp.rollout_cost(dynamics, cost, state, actions, return_states)
    scalar = dataclasses.replace(dynamics, cpu_lanes=False)
    return lanes, cartpole_warp.rollout_cost(scalar, cost, state, actions, return_states)


@pytest.mark.parametrize(("b", "n"), [(1, 8), (1, 13), (3, 5), (2, 33), (7, 9), (4, 1), (5, 64)])
@pytest.mark.parametrize("substeps", [1, 3])
def test_lanes_kernel_is_bit_identical_to_the_scalar_kernel(b, n, substeps, launched, trig):
    dynamics = CartpoleConfig(substeps=substeps, cart_friction=0.3, pole_friction=0.02)
    cost = CartpoleSwingupConfig(rail_limit=2.0, rail_penalty=50.0)
    state, actions = _problem(b, n, seed=b * 100 + n)
    (costs, states), (want_costs, want_states) = _both(dynamics, cost, state, actions)
    assert costs.shape == (b, n) and states.shape == (b, n, H, 4)
    assert torch.isfinite(costs).all()
    assert torch.equal(costs, want_costs)
    assert torch.equal(states, want_states)
    lanes = int(b * n >= cartpole_lanes.LANES)  # fewer samples: the scalar kernel alone
    assert launched.count(cartpole_lanes.rollout_cost_lanes_kernel.key) == lanes
    # costs alone (no states written) are the same floats as with the states
    costs_only, none = cartpole_warp.rollout_cost(dynamics, cost, state, actions)
    assert none is None and torch.equal(costs_only, costs)


def test_fewer_samples_than_lanes_run_on_the_scalar_kernel(launched):
    state, actions = _problem(1, 5)
    (costs, _), (want, _) = _both(CartpoleConfig(), CartpoleSwingupConfig(), state, actions)
    assert torch.equal(costs, want)
    assert cartpole_lanes.rollout_cost_lanes_kernel.key not in launched


def test_non_finite_forces_are_clamped_as_the_scalar_kernel_does():
    """Warp's clamp is min(max(lo, u), hi) with its NaN rule (max(lo, NaN) = lo); the
    lanes emulate it, so NaN and infinite forces give the scalar kernel's bits too."""
    state, actions = _problem(2, 11)
    actions[0, 3, 4] = float("nan")
    actions[1, 0, 0] = float("inf")
    actions[1, 10, 2] = -float("inf")
    (costs, states), (want, want_states) = _both(
        CartpoleConfig(), CartpoleSwingupConfig(), state, actions
    )
    assert torch.isfinite(costs).all()
    assert torch.equal(costs, want) and torch.equal(states, want_states)


def test_dynamics_rollout_and_cost_take_the_lanes_path_with_the_same_floats(launched):
    """Through :class:`CartpoleDynamics` (the controller's entry points), on a
    non-contiguous action tensor."""
    state, actions = _problem(3, 21)
    actions = actions.transpose(1, 2).contiguous().transpose(1, 2)
    cost = CartpoleSwingupCost(CartpoleSwingupCost.Config())
    lanes = CartpoleDynamics(CartpoleConfig())
    scalar = CartpoleDynamics(CartpoleConfig(cpu_lanes=False))
    assert torch.equal(
        lanes.rollout_cost(state, actions, cost), scalar.rollout_cost(state, actions, cost)
    )
    assert torch.equal(lanes.rollout(state, actions), scalar.rollout(state, actions))
    assert launched.count(cartpole_lanes.rollout_cost_lanes_kernel.key) == 2


def test_angles_in_every_branch_of_sin_and_cos(trig):
    """Start angles at 0, tiny, near pi/4, near multiples of pi/2, and past 120 rad (where
    the vector form hands the lane to sinf and cosf), poles spun fast: some rollouts blow
    up to inf and NaN, whose bits must match too (compared as integers: NaN != NaN)."""
    angles = torch.tensor([0.0, -0.0, 1e-6, -3e-4, 0.785, 1.5707964, -3.1415927, 4.7123890,
                           119.9, -119.99, 120.0, 150.0, -300.0, 1e4, 60.0, 1.0])  # fmt: skip
    b = len(angles)
    state, actions = _problem(b, 9)
    state[:, 2] = angles
    state[::2, 3] *= 10.0
    (costs, states), (want, want_states) = _both(
        CartpoleConfig(), CartpoleSwingupConfig(), state, actions
    )
    assert torch.isnan(states).any() and torch.isfinite(costs).sum() > b * 9 // 2
    assert torch.equal(costs.view(torch.int32), want.view(torch.int32))
    assert torch.equal(states.view(torch.int32), want_states.view(torch.int32))


def test_vector_sin_and_cos_are_those_of_wp_sin_and_wp_cos():
    """On every check argument (tiny, small, reduced, large, inf, NaN; the FMA-sensitive
    ones) the lanes' sin and cos have the bits of the scalar wp.sin and wp.cos; where the
    C library differs, vector_trig_matches says False and the lanes call it instead."""
    if not cartpole_lanes.vector_trig_matches():
        pytest.skip("this C library's sinf/cosf are not glibc's FMA build")
    args = cartpole_lanes.check_arguments()
    assert len(args) % cartpole_lanes.LANES == 0
    assert torch.isnan(args).any() and torch.isinf(args).any() and (args.abs() > 120).any()
    outs = []
    for kernel, dim in (
        (cartpole_lanes._sincos_lanes_kernel, len(args) // cartpole_lanes.LANES),
        (cartpole_lanes._sincos_kernel, len(args)),
    ):
        out = [torch.empty_like(args), torch.empty_like(args)]
        wp.launch(
            kernel, dim=dim, inputs=[wp.from_torch(args), *map(wp.from_torch, out)], device="cpu"
        )
        outs.append(out)
    (sin, cos), (want_sin, want_cos) = outs
    assert torch.equal(sin.view(torch.int32), want_sin.view(torch.int32))
    assert torch.equal(cos.view(torch.int32), want_cos.view(torch.int32))
    # and they are sin and cos: float32 rounding of the float64 values
    finite = torch.isfinite(args)
    exact = args[finite].double()
    assert torch.allclose(sin[finite].double(), exact.sin(), atol=1e-7, rtol=0)
    assert torch.allclose(cos[finite].double(), exact.cos(), atol=1e-7, rtol=0)


def test_probe_follows_the_lanes_rule_and_a_mismatch_falls_back(monkeypatch):
    """The probe compares Warp's scalar max/min/clamp with the lanes' rule written out in
    Python (here, on the pinned Warp, they agree); where it says no, the Cartpole model runs
    its scalar kernel and gives the same floats."""
    from l2o.kernels import lanes_rule

    assert lanes_rule._lanes_max(float("nan"), 1.0) == 1.0  # NaN never wins
    assert (
        lanes_rule._lanes_min(-0.0, 0.0) == 0.0 and str(lanes_rule._lanes_min(-0.0, 0.0)) == "-0.0"
    )
    state, actions = _problem(3, 9)
    dynamics, cost = CartpoleConfig(), CartpoleSwingupConfig()
    want = cartpole_warp.rollout_cost(dynamics, cost, state, actions, True)
    keys = []
    launch = wp.launch

    def spy(kernel, *args, **kwargs):
        keys.append(kernel.key)
        return launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", spy)
    monkeypatch.setattr(cartpole_warp, "lanes_rule_matches", lambda: False)
    got = cartpole_warp.rollout_cost(dynamics, cost, state, actions, True)
    assert cartpole_lanes.rollout_cost_lanes_kernel.key not in keys
    assert all(torch.equal(a, b) for a, b in zip(got, want, strict=True))
