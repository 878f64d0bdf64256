"""Cart-pole dynamics (a uniform pole on a cart, Barto et al. 1983), batched in torch.

State (x, x_dot, theta, theta_dot): cart position (m) and velocity, pole angle from upright
(rad, positive toward +x) and angular velocity. Control: horizontal force on the cart (N),
clipped to +-``max_force``. Integration: classic RK4 with ``substeps`` per control period.

With no force and no friction the energy
``E = 1/2 (M + m) x_dot^2 + m l x_dot theta_dot cos(theta) + 2/3 m l^2 theta_dot^2
+ m g l cos(theta)`` (l = half pole length) is conserved, which the tests check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch

from l2o.config import ConfigError
from l2o.dynamics.base import Dynamics


@dataclass
class CartpoleConfig:
    """Physical parameters of :class:`CartpoleDynamics`."""

    cart_mass: float = 1.0
    """M, kg."""
    pole_mass: float = 0.1
    """m, kg."""
    half_length: float = 0.5
    """l, half the pole's length (distance from pivot to its centre of mass), m."""
    gravity: float = 9.81
    """g, m/s^2."""
    max_force: float = 10.0
    """Force bound, N."""
    cart_friction: float = 0.0
    """Viscous friction on the cart, N s/m."""
    pole_friction: float = 0.0
    """Viscous friction at the pivot, N m s/rad."""
    dt: float = 0.05
    """Control period, s."""
    substeps: int = 1
    """RK4 steps per control period."""
    backend: Literal["warp", "torch"] = "warp"
    """Rollout engine for the swing-up cost: one fused Warp kernel, or the torch reference
    (a Python loop over the horizon). Other costs always use the torch path."""
    cpu_lanes: bool = True
    """On the CPU, run the Warp rollout with 8 samples per kernel thread in vector form
    (:mod:`l2o.kernels.cartpole_lanes`; Warp runs a CPU launch's threads one after the
    other in scalar code): the same costs and states bit for bit, one vector instruction
    for 8 samples. Used only where the installed Warp's scalar max and min treat NaN as the
    lanes do (:mod:`l2o.kernels.lanes_rule`). False: one thread per sample, as on CUDA."""

    def __post_init__(self):
        # `not > 0` so that NaN fails too, when a config is built without l2o.config.build.
        for name in ("cart_mass", "pole_mass", "half_length", "max_force", "dt"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("gravity", "cart_friction", "pole_friction"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.substeps < 1:
            raise ConfigError(f"substeps must be >= 1, got {self.substeps}")


class CartpoleDynamics(Dynamics):
    """Batched analytic cart-pole; state (..., 4), action (..., 1)."""

    Config = CartpoleConfig
    state_dim = 4
    action_dim = 1

    def __init__(self, config: CartpoleConfig | None = None):
        super().__init__(config or CartpoleConfig())

    @property
    def action_low(self) -> torch.Tensor:
        return torch.tensor([-self.config.max_force])

    @property
    def action_high(self) -> torch.Tensor:
        return torch.tensor([self.config.max_force])

    def derivative(self, state: torch.Tensor, force: torch.Tensor) -> torch.Tensor:
        """d(state)/dt for state (..., 4) and force (...,)."""
        c = self.config
        x_dot, theta, theta_dot = state[..., 1], state[..., 2], state[..., 3]
        total = c.cart_mass + c.pole_mass
        pm_l = c.pole_mass * c.half_length
        sin, cos = torch.sin(theta), torch.cos(theta)
        temp = (force - c.cart_friction * x_dot + pm_l * theta_dot**2 * sin) / total
        pivot = c.pole_friction * theta_dot / pm_l
        theta_acc = (c.gravity * sin - cos * temp - pivot) / (
            c.half_length * (4.0 / 3.0 - c.pole_mass * cos**2 / total)
        )
        x_acc = temp - pm_l * theta_acc * cos / total
        return torch.stack([x_dot, x_acc, theta_dot, theta_acc], dim=-1)

    def step(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        force = action[..., 0].clamp(-self.config.max_force, self.config.max_force)
        h = self.config.dt / self.config.substeps
        x = state
        for _ in range(self.config.substeps):
            k1 = self.derivative(x, force)
            k2 = self.derivative(x + 0.5 * h * k1, force)
            k3 = self.derivative(x + 0.5 * h * k2, force)
            k4 = self.derivative(x + h * k3, force)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def rollout(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        if self.config.backend == "warp":
            from l2o.dynamics import cartpole_warp

            _, states = cartpole_warp.rollout_cost(self.config, None, state, actions, True)
            return states.to(actions.dtype)
        return super().rollout(state, actions)

    def rollout_cost(self, state, actions, cost, context=None):
        from l2o.costs.cartpole import CartpoleSwingupCost

        if self.config.backend == "warp" and type(cost) is CartpoleSwingupCost:
            from l2o.dynamics import cartpole_warp

            costs, _ = cartpole_warp.rollout_cost(self.config, cost.config, state, actions)
            return costs.to(actions.dtype)
        return cost.total(super().rollout(state, actions), actions, context)

    def energy(self, state: torch.Tensor) -> torch.Tensor:
        """Total mechanical energy, (...,) from state (..., 4) (J)."""
        c = self.config
        x_dot, theta, theta_dot = state[..., 1], state[..., 2], state[..., 3]
        m, cart, half = c.pole_mass, c.cart_mass, c.half_length
        kinetic = (
            0.5 * (cart + m) * x_dot**2
            + m * half * x_dot * theta_dot * torch.cos(theta)
            + (2.0 / 3.0) * m * half**2 * theta_dot**2
        )
        return kinetic + m * c.gravity * half * torch.cos(theta)
