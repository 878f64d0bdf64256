"""Cart-pole rollout and swing-up cost fused in one NVIDIA Warp kernel.

One thread per (environment, sample) integrates the whole horizon with RK4 and
accumulates the cost, so a control step is one kernel launch instead of thousands of
small torch operations. Arrays are shared with torch without copies (``wp.from_torch``).
On the CPU (``CartpoleConfig.cpu_lanes``) the launch runs
:func:`l2o.kernels.cartpole_lanes.rollout_cost_lanes_kernel` instead: the same floats, 8
samples per thread in vector form. The torch implementation in :mod:`l2o.dynamics.cartpole` is the reference it is tested
against.
"""

from __future__ import annotations

import functools

import torch
import warp as wp

from l2o._warp import init_warp
from l2o.kernels.lanes_rule import lanes_rule_matches

# Kernel parameter vector layout (one source: the dataclasses; this is just the packing).
_PHYS = (
    "cart_mass",
    "pole_mass",
    "half_length",
    "gravity",
    "max_force",
    "cart_friction",
    "pole_friction",
)
_COST = (
    "angle",
    "position",
    "velocity",
    "angular_velocity",
    "force",
    "terminal",
    "rail_limit",
    "rail_penalty",
)


@wp.func
def _derivative(s: wp.vec4, force: float, p: wp.array(dtype=float)) -> wp.vec4:
    cart_mass = p[0]
    pole_mass = p[1]
    half_length = p[2]
    gravity = p[3]
    total = cart_mass + pole_mass
    pm_l = pole_mass * half_length
    sn = wp.sin(s[2])
    cs = wp.cos(s[2])
    temp = (force - p[5] * s[1] + pm_l * s[3] * s[3] * sn) / total
    pivot = p[6] * s[3] / pm_l
    theta_acc = (gravity * sn - cs * temp - pivot) / (
        half_length * (4.0 / 3.0 - pole_mass * cs * cs / total)
    )
    x_acc = temp - pm_l * theta_acc * cs / total
    return wp.vec4(s[1], x_acc, s[3], theta_acc)


@wp.func
def _state_cost(s: wp.vec4, c: wp.array(dtype=float)) -> float:
    cost = (
        c[0] * (1.0 - wp.cos(s[2])) + c[1] * s[0] * s[0] + c[2] * s[1] * s[1] + c[3] * s[3] * s[3]
    )
    if wp.abs(s[0]) > c[6]:
        cost = cost + c[7]
    return cost


@wp.kernel
def _rollout_cost_kernel(
    start: wp.array(dtype=wp.vec4),
    forces: wp.array3d(dtype=float),
    phys: wp.array(dtype=float),
    weights: wp.array(dtype=float),
    dt: float,
    substeps: int,
    write_states: int,
    costs: wp.array2d(dtype=float),
    states: wp.array3d(dtype=wp.vec4),
):
    b, n = wp.tid()
    s = start[b]
    horizon = forces.shape[2]
    max_force = phys[4]
    h = dt / float(substeps)
    total = float(0.0)  # noqa: UP018 (Warp: a mutable loop variable must be declared so)
    for t in range(horizon):
        u = wp.clamp(forces[b, n, t], -max_force, max_force)
        for _k in range(substeps):
            k1 = _derivative(s, u, phys)
            k2 = _derivative(s + 0.5 * h * k1, u, phys)
            k3 = _derivative(s + 0.5 * h * k2, u, phys)
            k4 = _derivative(s + h * k3, u, phys)
            s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        total = total + _state_cost(s, weights) + weights[4] * u * u
        if write_states != 0:
            states[b, n, t] = s
    costs[b, n] = total + weights[5] * _state_cost(s, weights)


@functools.lru_cache(maxsize=64)
def _params_cached(values: tuple[float, ...], device: torch.device) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32, device=device)


def _params(config, names, device) -> torch.Tensor:
    # Configs are immutable in practice; caching keeps the launch free of host allocations.
    return _params_cached(tuple(float(getattr(config, k)) for k in names), torch.device(device))


def rollout_cost(
    dynamics_config,
    cost_config,
    state: torch.Tensor,
    actions: torch.Tensor,
    return_states: bool = False,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Fused rollout + swing-up cost.

    Args:
        dynamics_config: :class:`~l2o.dynamics.cartpole.CartpoleConfig`.
        cost_config: :class:`~l2o.costs.cartpole.CartpoleSwingupConfig`, or None for the
            states only (zero cost).
        state: (B, 4) start states.
        actions: (B, N, H, 1) forces.
        return_states: also return the (B, N, H, 4) visited states.
    Returns:
        costs (B, N) float32 on the input's device, and the states or None.
    """
    init_warp()
    device = state.device
    b, n, h, _ = actions.shape
    start = state.detach().to(torch.float32).contiguous()
    forces = actions.detach()[..., 0].to(torch.float32).contiguous()
    costs = torch.empty(b, n, dtype=torch.float32, device=device)
    states = torch.empty(
        (b, n, h, 4) if return_states else (1, 1, 1, 4), dtype=torch.float32, device=device
    )
    if cost_config is None:  # states only: zero weights, a rail that is never left
        weights = _params_cached((0.0,) * 6 + (float("inf"), 0.0), torch.device(device))
    else:
        weights = _params(cost_config, _COST, device)
    ctype = dict(return_ctype=True)  # light-weight launch arguments, no wp.array objects
    kernel, dim, lanes_args = _rollout_cost_kernel, (b, n), []
    if device.type == "cpu" and dynamics_config.cpu_lanes and lanes_rule_matches():
        from l2o.kernels import cartpole_lanes

        # from one full group on, the last group's idle lanes cost less than the vector
        # form saves; fewer samples than that run on the scalar kernel
        if b * n >= cartpole_lanes.LANES:
            kernel = cartpole_lanes.rollout_cost_lanes_kernel
            dim = -(-(b * n) // cartpole_lanes.LANES)
            lanes_args = [int(cartpole_lanes.vector_trig_matches())]
    wp.launch(
        kernel,
        dim=dim,
        inputs=[
            wp.from_torch(start, dtype=wp.vec4, **ctype),
            wp.from_torch(forces, **ctype),
            wp.from_torch(_params(dynamics_config, _PHYS, device), **ctype),
            wp.from_torch(weights, **ctype),
            float(dynamics_config.dt),
            int(dynamics_config.substeps),
            int(return_states),
            *lanes_args,
        ],
        outputs=[wp.from_torch(costs, **ctype), wp.from_torch(states, dtype=wp.vec4, **ctype)],
        device=wp.device_from_torch(device),
        stream=_torch_stream(device),
    )
    return costs, (states if return_states else None)


def _torch_stream(device: torch.device):
    """On CUDA, the Warp stream wrapping torch's current stream (None on CPU): the launch
    is then ordered with the caller's torch work, and inside a torch CUDA graph capture it
    is captured on the capturing stream (Warp's own stream would not be)."""
    if torch.device(device).type != "cuda":
        return None
    from l2o.cuda_graph import warp_stream

    return warp_stream(device)
