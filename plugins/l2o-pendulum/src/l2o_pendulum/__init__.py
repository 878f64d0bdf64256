"""Pendulum swing-up: dynamics, cost and task as an l2o plugin (frozen as ``pendulum-v1``).

* Model and plant: a uniform rod of mass m and length l on a frictionless pivot, angle
  theta from upright (rad), torque bounded by ``max_torque``:
  ``theta_ddot = 3 g / (2 l) sin(theta) + 3 u / (m l^2) - damping theta_dot``,
  RK4 at dt = 0.05 s. With the default torque bound of 2 N m against a peak gravity
  torque of m g l / 2 = 4.9 N m, the pendulum cannot be lifted directly: it must be
  pumped, which is what makes the task a test of the optimizer.
* Episodes: 150 steps (7.5 s). Initial state: theta ~ pi + U(-0.3, 0.3) rad (hanging),
  theta_dot ~ U(-0.3, 0.3) rad/s.
* Success: on each of the last 20 steps (1 s), |wrap(theta)| < 0.5 rad and
  |theta_dot| < 1 rad/s (MPPI with few samples keeps the pole wobbling within about
  0.3 rad of upright, so a tighter band would judge the noise, not the swing-up).
* Seeds: test 1100, validation 2100, training 3100 (+ iteration).

Shapes: B environments, N samples, H horizon; state (..., 2), action (..., 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase

from l2o.component import resolve
from l2o.config import ConfigError
from l2o.costs.base import Cost
from l2o.dynamics.base import Dynamics
from l2o.envs.model_env import ModelEnv
from l2o.tasks.base import Seeds, Task

__all__ = [
    "PendulumConfig",
    "PendulumDynamics",
    "PendulumSwingupConfig",
    "PendulumSwingupCost",
    "PendulumTaskConfig",
    "PendulumTask",
    "wrap_angle",
]
__version__ = "0.1.0"


def wrap_angle(theta: torch.Tensor) -> torch.Tensor:
    """Angle into [-pi, pi)."""
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


@dataclass
class PendulumConfig:
    """Physical parameters of :class:`PendulumDynamics`."""

    mass: float = 1.0
    """m, kg."""
    length: float = 1.0
    """l, rod length, m (centre of mass at l / 2, inertia m l^2 / 3 about the pivot)."""
    gravity: float = 9.81
    """g, m/s^2."""
    max_torque: float = 2.0
    """Torque bound, N m."""
    damping: float = 0.0
    """Viscous damping, 1/s."""
    dt: float = 0.05
    """Control period, s."""
    substeps: int = 1
    """RK4 steps per control period."""

    def __post_init__(self):
        for name in ("mass", "length", "max_torque", "dt"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.substeps < 1:
            raise ConfigError(f"substeps must be >= 1, got {self.substeps}")


class PendulumDynamics(Dynamics):
    """Batched rigid pendulum; state (theta, theta_dot) (..., 2), torque (..., 1)."""

    Config = PendulumConfig
    state_dim = 2
    action_dim = 1

    def __init__(self, config: PendulumConfig | None = None):
        super().__init__(config or PendulumConfig())

    @property
    def action_low(self) -> torch.Tensor:
        return torch.tensor([-self.config.max_torque])

    @property
    def action_high(self) -> torch.Tensor:
        return torch.tensor([self.config.max_torque])

    def derivative(self, state: torch.Tensor, torque: torch.Tensor) -> torch.Tensor:
        """d(state)/dt, (..., 2), for state (..., 2) and torque (...,)."""
        c = self.config
        theta, theta_dot = state[..., 0], state[..., 1]
        theta_acc = (
            1.5 * c.gravity / c.length * torch.sin(theta)
            + 3.0 * torque / (c.mass * c.length**2)
            - c.damping * theta_dot
        )
        return torch.stack([theta_dot, theta_acc], dim=-1)

    def step(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        torque = action[..., 0].clamp(-self.config.max_torque, self.config.max_torque)
        h = self.config.dt / self.config.substeps
        x = state
        for _ in range(self.config.substeps):
            k1 = self.derivative(x, torque)
            k2 = self.derivative(x + 0.5 * h * k1, torque)
            k3 = self.derivative(x + 0.5 * h * k2, torque)
            k4 = self.derivative(x + h * k3, torque)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def energy(self, state: torch.Tensor) -> torch.Tensor:
        """Mechanical energy (J), (...,): m l^2 theta_dot^2 / 6 + m g (l / 2) cos(theta)."""
        c = self.config
        theta, theta_dot = state[..., 0], state[..., 1]
        inertia = c.mass * c.length**2 / 3.0
        return 0.5 * inertia * theta_dot**2 + c.mass * c.gravity * 0.5 * c.length * torch.cos(theta)


@dataclass
class PendulumSwingupConfig:
    """Weights of :class:`PendulumSwingupCost`."""

    angle: float = 1.0
    """Weight of (1 - cos theta): 0 upright, 2 hanging."""
    angular_velocity: float = 0.02
    """Weight of theta_dot^2."""
    torque: float = 0.001
    """Weight of u^2."""
    terminal: float = 5.0
    """The terminal state costs this many running steps (without the torque term)."""


class PendulumSwingupCost(Cost):
    """c(x, u) = a (1 - cos theta) + w theta_dot^2 + t u^2; terminal = k * state part."""

    Config = PendulumSwingupConfig
    # Lets contract checks (and readers) know the state it expects without a task.
    state_dim = 2
    action_dim = 1

    def _state_cost(self, states: torch.Tensor) -> torch.Tensor:
        c = self.config
        theta, theta_dot = states[..., 0], states[..., 1]
        return c.angle * (1.0 - torch.cos(theta)) + c.angular_velocity * theta_dot**2

    def running(self, states, actions, context):
        return self._state_cost(states) + self.config.torque * actions[..., 0] ** 2

    def terminal(self, final_states, context):
        return self.config.terminal * self._state_cost(final_states)


@dataclass
class PendulumTaskConfig:
    """Parameters of the pendulum task. Changing any of them leaves the frozen task."""

    dynamics: PendulumConfig = field(default_factory=PendulumConfig)
    """Physical parameters, shared by plant and model."""
    cost: PendulumSwingupConfig = field(default_factory=PendulumSwingupConfig)
    """The controller's default cost weights."""
    episode_length: int = 150
    """T, control steps per episode."""
    init_angle: float = 0.3
    """Initial angle ~ pi + U(-init_angle, init_angle), rad."""
    init_velocity: float = 0.3
    """Initial angular velocity ~ U(-init_velocity, init_velocity), rad/s."""
    hold_steps: int = 20
    """Success needs the upright condition on each of the last this many steps."""
    angle_tolerance: float = 0.5
    """|wrap(theta)| below this counts as upright, rad."""
    angular_velocity_tolerance: float = 1.0
    """|theta_dot| below this counts as still, rad/s."""

    def __post_init__(self):
        if self.episode_length < 1:
            raise ConfigError(f"episode_length must be >= 1, got {self.episode_length}")
        if not 1 <= self.hold_steps <= self.episode_length:
            raise ConfigError(
                f"hold_steps must be in [1, episode_length={self.episode_length}], "
                f"got {self.hold_steps}"
            )


class PendulumTask(Task):
    """Swing a torque-limited pendulum up from hanging and hold it upright."""

    Config = PendulumTaskConfig
    name = "pendulum"
    version = "pendulum-v1"
    state_key = "state"
    context_keys = ()

    def __init__(self, config: PendulumTaskConfig | None = None):
        super().__init__(config or PendulumTaskConfig())

    @property
    def episode_length(self) -> int:
        return self.config.episode_length

    @property
    def seeds(self) -> Seeds:
        return Seeds(test=1100, validation=2100, train=3100)

    def controller_defaults(self) -> dict:
        # Noise of the whole torque bound; 1.5 s of look-ahead covers one pumping swing.
        return {"horizon": 30, "noise_std": 2.0, "tail": "zero"}

    def make_dynamics(self, spec=None) -> Dynamics:
        if spec is None:
            return PendulumDynamics(self.config.dynamics)
        cls, cfg = resolve("dynamics", spec, "dynamics")
        return cls(cfg)

    def make_cost(self, specs=None) -> Cost:
        return PendulumSwingupCost(self.config.cost)

    def sample_initial_state(self, generator: torch.Generator) -> torch.Tensor:
        """One episode's initial state (2,) from its own generator."""
        u = torch.rand(2, generator=generator, dtype=torch.float64) * 2 - 1
        theta = math.pi + self.config.init_angle * u[0]
        theta_dot = self.config.init_velocity * u[1]
        return torch.stack([theta, theta_dot]).to(torch.float32)

    def make_env(self, num_envs: int, seed: int, device="cpu") -> ModelEnv:
        return ModelEnv(
            PendulumDynamics(self.config.dynamics),
            PendulumSwingupCost(self.config.cost),
            self.sample_initial_state,
            self.episode_length,
            num_envs,
            seed,
            device,
        )

    def success(self, episode: TensorDictBase) -> torch.Tensor:
        c = self.config
        states = episode.get("state")  # (B, T + 1, 2), initial state first
        theta, theta_dot = states[..., 0], states[..., 1]
        tail = slice(-c.hold_steps, None)
        return (
            (wrap_angle(theta[:, tail]).abs() < c.angle_tolerance)
            & (theta_dot[:, tail].abs() < c.angular_velocity_tolerance)
        ).all(-1)

    def metrics(self, episode: TensorDictBase) -> dict[str, torch.Tensor]:
        """``final_angle``: |wrap(theta)| at the end of each episode, rad, (B,)."""
        theta = episode.get("state")[:, -1, 0]
        return {"final_angle": wrap_angle(theta).abs()}
