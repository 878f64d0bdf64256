"""Franka Panda cost terms, each evaluated in the Warp rollout kernel or in torch.

Each term is a registered cost (``l2o.costs``) whose weights live in its ``Config``. On the
fast path :class:`l2o.dynamics.franka.FrankaDynamics` recognises a cost made only of these
terms (one term, or a :class:`~l2o.costs.base.WeightedSum` of them) and evaluates all of
them inside its rollout kernel (:func:`fused_params` turns them into the kernel's parameter
vector, outer weights multiplied in). Their ``running``/``terminal`` methods are the torch
reference of the same formulas (see :mod:`l2o.kernels.franka_warp`), on states
(B, N, H, 22) = (q, dq, ddq, t) and pytorch-kinematics FK.

Context: ``goal`` (B, 3) end-effector goal position, m, world frame; ``goal_quat`` (B, 4)
(w, x, y, z) only when an orientation weight is non-zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import torch

from l2o.config import ConfigError
from l2o.costs.base import Cost, WeightedSum
from l2o.kernels import franka_layout as slots
from l2o.robots.panda import load_panda, make_fk, rot_to_quat_torch

__all__ = [
    "FrankaGoalCost",
    "FrankaJointLimitCost",
    "FrankaVelocityLimitCost",
    "FrankaStopCost",
    "FrankaSmoothnessCost",
    "FrankaCostTerm",
    "fused_params",
    "default_reacher_cost",
]


def _nonneg(config, *names):
    for name in names:
        if getattr(config, name) < 0:
            raise ConfigError(f"{name} must be >= 0, got {getattr(config, name)}")


class FrankaCostTerm(Cost):
    """A term the Warp kernel can evaluate: ``weight_slots`` map Config fields that are
    weights (scaled by an outer weight) to kernel slots, ``param_slots`` other fields."""

    weight_slots: ClassVar[dict[str, int]] = {}
    param_slots: ClassVar[dict[str, int]] = {}

    def __init__(self, config=None):
        super().__init__(config if config is not None else self.Config())

    def kernel_params(self, scale: float) -> dict[int, float]:
        out = {slot: scale * getattr(self.config, f) for f, slot in self.weight_slots.items()}
        out.update({slot: float(getattr(self.config, f)) for f, slot in self.param_slots.items()})
        return out

    @property
    def uses_orientation(self) -> bool:
        return False


# -- goal -----------------------------------------------------------------------------------
@dataclass
class FrankaGoalConfig:
    """Weights of :class:`FrankaGoalCost`."""

    position: float = 10.0
    """Per step, times the end effector's distance to ``goal`` (m)."""
    terminal: float = 50.0
    """Added at the horizon's last step, times the distance."""
    orientation: float = 0.0
    """Per step, times 1 - <q_ee, q_goal>^2 (0 aligned, 1 opposite); needs ``goal_quat``."""
    orientation_terminal: float = 0.0
    """Added at the last step, times the same orientation error."""
    fk: Literal["pk", "torch"] = "pk"
    """FK of the torch path: pytorch-kinematics, or plain torch (no extra dependency)."""

    def __post_init__(self):
        _nonneg(self, "position", "terminal", "orientation", "orientation_terminal")


class FrankaGoalCost(FrankaCostTerm):
    """Reach ``goal``: distance of the end effector (and optionally orientation error)."""

    Config = FrankaGoalConfig
    weight_slots = {
        "position": slots.W_GOAL,
        "terminal": slots.W_GOAL_TERMINAL,
        "orientation": slots.W_ROT,
        "orientation_terminal": slots.W_ROT_TERMINAL,
    }

    def __init__(self, config: FrankaGoalConfig | None = None):
        super().__init__(config or FrankaGoalConfig())
        self._fks: dict = {}

    @property
    def uses_orientation(self) -> bool:
        return self.config.orientation > 0 or self.config.orientation_terminal > 0

    def _fk(self, q: torch.Tensor):
        key = (str(q.device), q.dtype)
        if key not in self._fks:
            self._fks[key] = make_fk(load_panda(), self.config.fk, q.device, q.dtype)
        return self._fks[key](q)

    def _errors(self, states, context):
        pos, rot = self._fk(states[..., :7])
        goal = context.get("goal").to(pos)
        goal = goal.reshape(goal.shape[0], *([1] * (pos.dim() - 2)), 3)
        dist = (pos - goal).norm(dim=-1)
        if not self.uses_orientation:
            return dist, None
        gq = context.get("goal_quat").to(pos)
        gq = gq.reshape(gq.shape[0], *([1] * (pos.dim() - 2)), 4)
        dot = (rot_to_quat_torch(rot) * gq).sum(-1)
        return dist, 1.0 - dot * dot

    def running(self, states, actions, context):
        dist, rot = self._errors(states, context)
        cost = self.config.position * dist
        if rot is not None:
            cost = cost + self.config.orientation * rot
        return cost

    def terminal(self, final_states, context):
        dist, rot = self._errors(final_states, context)
        cost = self.config.terminal * dist
        if rot is not None:
            cost = cost + self.config.orientation_terminal * rot
        return cost


# -- limits ---------------------------------------------------------------------------------
@dataclass
class FrankaJointLimitConfig:
    """Weights of :class:`FrankaJointLimitCost`."""

    weight: float = 100.0
    """Per step, times the summed violation (rad) of the limits narrowed by ``margin``."""
    margin: float = 0.05
    """The limits are narrowed by this much on each side, rad."""

    def __post_init__(self):
        _nonneg(self, "weight", "margin")


class FrankaJointLimitCost(FrankaCostTerm):
    """sum_j relu(q_j - (q_max_j - margin)) + relu((q_min_j + margin) - q_j)."""

    Config = FrankaJointLimitConfig
    weight_slots = {"weight": slots.W_QLIM}
    param_slots = {"margin": slots.QLIM_MARGIN}

    def __init__(self, config: FrankaJointLimitConfig | None = None):
        super().__init__(config or FrankaJointLimitConfig())
        robot = load_panda()
        self._lo, self._hi = torch.as_tensor(robot.q_min), torch.as_tensor(robot.q_max)

    def running(self, states, actions, context):
        q = states[..., :7]
        m = self.config.margin
        lo, hi = self._lo.to(q), self._hi.to(q)
        viol = torch.relu(q - (hi - m)) + torch.relu((lo + m) - q)
        return self.config.weight * viol.sum(-1)


@dataclass
class FrankaVelocityLimitConfig:
    """Weights of :class:`FrankaVelocityLimitCost`."""

    weight: float = 100.0
    """Per step, times the summed excess speed over ``scale`` x the limits (rad/s)."""
    scale: float = 0.9
    """Fraction of the datasheet's velocity limits allowed."""

    def __post_init__(self):
        _nonneg(self, "weight", "scale")


class FrankaVelocityLimitCost(FrankaCostTerm):
    """sum_j relu(|dq_j| - scale v_max_j)."""

    Config = FrankaVelocityLimitConfig
    weight_slots = {"weight": slots.W_VLIM}
    param_slots = {"scale": slots.VLIM_SCALE}

    def __init__(self, config: FrankaVelocityLimitConfig | None = None):
        super().__init__(config or FrankaVelocityLimitConfig())
        self._vmax = torch.as_tensor(load_panda().v_max)

    def running(self, states, actions, context):
        dq = states[..., 7:14]
        excess = torch.relu(dq.abs() - self.config.scale * self._vmax.to(dq))
        return self.config.weight * excess.sum(-1)


# -- stop -----------------------------------------------------------------------------------
@dataclass
class FrankaStopConfig:
    """Weights of :class:`FrankaStopCost`."""

    weight: float = 10.0
    """Per step, times the summed squared speed ((rad/s)^2) above what braking can remove
    in time (squared: a linear hinge is V-shaped at the horizon's end, where the allowed
    speed is 0, and then every small perturbation of a plan at rest costs more)."""
    deceleration: float = 2.5
    """Braking deceleration assumed, rad/s^2: the speed allowed at step h is this times
    the time left to the horizon's end (so the plan can stop by then)."""

    def __post_init__(self):
        _nonneg(self, "weight", "deceleration")


class FrankaStopCost(FrankaCostTerm):
    """sum_j relu(|dq_j| - deceleration (t_end - t_h))^2."""

    Config = FrankaStopConfig
    weight_slots = {"weight": slots.W_STOP}
    param_slots = {"deceleration": slots.STOP_DECEL}

    def running(self, states, actions, context):
        dq = states[..., 7:14]
        t = states[..., 21]
        t_left = t[..., -1:] - t
        excess = torch.relu(dq.abs() - self.config.deceleration * t_left[..., None])
        return self.config.weight * excess.pow(2).sum(-1)


# -- smoothness -----------------------------------------------------------------------------
@dataclass
class FrankaSmoothnessConfig:
    """Weights of :class:`FrankaSmoothnessCost`."""

    weight: float = 0.01
    """Per step h >= 1, times |ddq_h - ddq_{h-1}|^2 ((rad/s^2)^2): jerky plans cost more."""
    effort: float = 0.0
    """Per step, times |ddq_h|^2."""

    def __post_init__(self):
        _nonneg(self, "weight", "effort")


class FrankaSmoothnessCost(FrankaCostTerm):
    """Changes of the (clamped) accelerations along the plan, and optionally their size."""

    Config = FrankaSmoothnessConfig
    weight_slots = {"weight": slots.W_SMOOTH, "effort": slots.W_EFFORT}

    def running(self, states, actions, context):
        ddq = states[..., 14:21]
        cost = self.config.effort * (ddq * ddq).sum(-1)
        diff = (ddq[:, :, 1:] - ddq[:, :, :-1]).pow(2).sum(-1)
        return cost + self.config.weight * torch.nn.functional.pad(diff, (1, 0))


# -- fusing -----------------------------------------------------------------------------------
def fused_params(cost: Cost) -> tuple[torch.Tensor, bool] | None:
    """The kernel's parameter vector (NUM_PARAMS,) and whether orientation is used, when
    ``cost`` is one Franka term or a WeightedSum of distinct Franka terms; else None."""
    if isinstance(cost, FrankaCostTerm):
        terms = [(cost, 1.0)]
    elif isinstance(cost, WeightedSum) and all(isinstance(t, FrankaCostTerm) for t in cost.terms):
        terms = list(zip(cost.terms, cost.weights))
        kinds = [type(t) for t, _ in terms]
        if len(set(kinds)) != len(kinds):
            return None  # two of one kind with different margins: leave it to torch
    else:
        return None
    params = torch.zeros(slots.NUM_PARAMS, dtype=torch.float32)
    for term, weight in terms:
        for slot, value in term.kernel_params(weight).items():
            params[slot] = value
    use_rot = any(t.uses_orientation and w != 0 for t, w in terms)
    return params, use_rot


def default_reacher_cost(weights: dict | None = None) -> WeightedSum:
    """The reacher's cost: every Franka term at its Config defaults (``weights`` may give
    per-term Config overrides, keyed by the term's registered name)."""
    weights = weights or {}
    classes = {
        "franka_goal": FrankaGoalCost,
        "franka_joint_limits": FrankaJointLimitCost,
        "franka_velocity_limits": FrankaVelocityLimitCost,
        "franka_stop": FrankaStopCost,
        "franka_smoothness": FrankaSmoothnessCost,
    }
    terms = [cls(cls.make_config(weights.get(name), prefix=name)) for name, cls in classes.items()]
    return WeightedSum(terms, [1.0] * len(terms))
