"""Collision cost: the robot as a set of spheres against the world's signed distance.

For each sphere k (centre c_k, radius r_k) at each step, its clearance is
``d_k = sdf(c_k) - r_k`` (< 0: it penetrates an obstacle) and the hinge
``max(0, activation_distance - d_k)`` starts ``activation_distance`` before contact and
grows linearly with the penetration; the running cost is ``weight`` times the hinge summed
(or maxed) over the spheres. STORM's primitive collision cost has this form (weight 5000,
0.05 m); ours are the same numbers, not yet calibrated on our tasks.

The cost is independent of the robot's kernels: :meth:`SphereCollisionCost.from_spheres`
takes sphere centres (B, N, H, K, 3) and radii (K,) from whoever computed them (a fused
rollout kernel can instead call :func:`l2o.geometry.sdf.world_sdf_wp` per sphere);
:meth:`~SphereCollisionCost.running` computes the centres itself from the Panda's joint
angles ``states[..., :7]`` with :class:`SphereFK` (plain torch).

Context (batch B): the packed world of each environment, keys
:data:`l2o.geometry.world.CONTEXT_KEYS` (``obstacle_int``, ``obstacle_float``,
``obstacle_grid``) from :func:`l2o.geometry.world.pack_worlds`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import torch

from l2o.config import ConfigError
from l2o.costs.base import Cost
from l2o.geometry.world import CONTEXT_KEYS
from l2o.robots.panda import NUM_JOINTS, PandaModel, load_panda, quat_to_mat

if TYPE_CHECKING:
    from tensordict import TensorDictBase

__all__ = ["SphereCollisionConfig", "SphereCollisionCost", "SphereFK"]


class SphereFK:
    """Centres of the robot's collision spheres from joint angles, in plain torch.

    The chain is the model's (link i = the frame after joint i, joints about their +z);
    sphere k rides on link ``sphere_link[k]`` at ``sphere_center[k]`` in that link's frame.
    """

    def __init__(self, model: PandaModel, device="cpu", dtype=torch.float32):
        t = functools.partial(torch.as_tensor, device=device, dtype=dtype)
        self.joint_pos = t(model.joint_pos)  # (7, 3)
        self.joint_rot = t(quat_to_mat(model.joint_quat))  # (7, 3, 3)
        self.sphere_link = torch.as_tensor(model.sphere_link, device=device)
        self.sphere_center = t(model.sphere_center)  # (K, 3)
        self.radii = t(model.sphere_radius)  # (K,)

    def links(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """q (..., 7) -> link positions (..., 8, 3) and rotations (..., 8, 3, 3), links 0..7."""
        batch = q.shape[:-1]
        pos = q.new_zeros((*batch, 3))
        rot = torch.eye(3, dtype=q.dtype, device=q.device).expand(*batch, 3, 3)
        cos, sin = torch.cos(q), torch.sin(q)
        zero, one = torch.zeros_like(cos), torch.ones_like(cos)
        rz = torch.stack([cos, -sin, zero, sin, cos, zero, zero, zero, one], -1)
        rz = rz.reshape(*batch, NUM_JOINTS, 3, 3)
        all_pos, all_rot = [pos], [rot]
        for j in range(NUM_JOINTS):
            pos = pos + (rot @ self.joint_pos[j][:, None])[..., 0]
            rot = rot @ self.joint_rot[j] @ rz[..., j, :, :]
            all_pos.append(pos)
            all_rot.append(rot)
        return torch.stack(all_pos, -2), torch.stack(all_rot, -3)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """q (..., 7) -> sphere centres (..., K, 3), world frame."""
        pos, rot = self.links(q)
        link_pos = pos[..., self.sphere_link, :]
        link_rot = rot[..., self.sphere_link, :, :]
        return link_pos + (link_rot @ self.sphere_center[..., None])[..., 0]


@dataclass
class SphereCollisionConfig:
    """Parameters of :class:`SphereCollisionCost`."""

    weight: float = 5000.0
    """Per step, times the hinge (m) reduced over the robot's spheres (STORM: 5000)."""
    activation_distance: float = 0.05
    """The hinge max(0, a - (sdf - r)) starts at this clearance a, m (STORM: 0.05)."""
    reduce: Literal["sum", "max"] = "sum"
    """Combine the spheres' hinges by their sum or by the worst one."""
    backend: Literal["warp", "torch"] = "warp"
    """Signed distances by the Warp kernel (float32, CPU or CUDA) or the torch reference."""
    robot: str = ""
    """MJCF whose sphere set and chain :meth:`running` uses; empty: the packaged Panda."""

    def __post_init__(self):
        if self.weight < 0:
            raise ConfigError(f"weight must be >= 0, got {self.weight}")
        if self.activation_distance < 0:
            raise ConfigError(f"activation_distance must be >= 0, got {self.activation_distance}")


class SphereCollisionCost(Cost):
    """Robot spheres against the world in the context: hinge on each sphere's clearance."""

    Config = SphereCollisionConfig
    context_keys = CONTEXT_KEYS
    #: The Panda model's state (q, dq, ddq, t) and action (joint accelerations) sizes; only
    #: the joint angles ``states[..., :7]`` are read.
    state_dim = 22
    action_dim = 7

    def __init__(self, config: SphereCollisionConfig | None = None):
        super().__init__(config or SphereCollisionConfig())
        self._fks: dict = {}

    @property
    def robot(self) -> PandaModel:
        return load_panda(self.config.robot or None)

    def sphere_fk(self, device, dtype) -> SphereFK:
        """The cached :class:`SphereFK` for a device and dtype."""
        key = (str(device), dtype)
        if key not in self._fks:
            self._fks[key] = SphereFK(self.robot, device, dtype)
        return self._fks[key]

    def evaluate(
        self, centers: torch.Tensor, radii: torch.Tensor, context: TensorDictBase
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Cost and clearance, each (B, ...), of sphere centres (B, ..., K, 3), radii (K,)."""
        from l2o.geometry.sdf import sphere_collision

        if context is None or any(k not in context.keys() for k in CONTEXT_KEYS):
            raise KeyError(f"the collision cost needs the packed world in context: {CONTEXT_KEYS}")
        b, k = centers.shape[0], centers.shape[-2]
        batch = centers.shape[1:-2]
        flat = centers.reshape(b, -1, k, 3)
        cost, clear = sphere_collision(
            flat,
            radii,
            context,
            self.config.activation_distance,
            self.config.weight,
            self.config.reduce,
            self.config.backend,
        )
        return cost.reshape(b, *batch).to(centers.dtype), clear.reshape(b, *batch)

    def from_spheres(
        self, centers: torch.Tensor, radii: torch.Tensor, context: TensorDictBase
    ) -> torch.Tensor:
        """Running cost (B, N, H) of sphere centres (B, N, H, K, 3) with radii (K,)."""
        return self.evaluate(centers, radii, context)[0]

    def example_context(self, num_envs: int):
        """A packed world per env (a sphere and a box in reach of the arm), for contract
        checks and examples: TensorDict (num_envs,)."""
        from l2o.geometry.world import World, pack_worlds

        world = World.from_specs(
            [
                {"type": "sphere", "center": [0.5, 0.0, 0.4], "radius": 0.1},
                {"type": "box", "center": [0.0, 0.5, 0.3], "extents": [0.3, 0.1, 0.6]},
            ]
        )
        return pack_worlds([world] * num_envs)

    def _chain(self, device) -> dict[str, torch.Tensor]:
        """The robot's chain and spheres as float32 tensors for the fused Warp kernel."""
        key = ("chain", str(device))
        if key not in self._fks:
            r = self.robot
            f32 = functools.partial(torch.as_tensor, device=device, dtype=torch.float32)
            self._fks[key] = {
                "joint_pos": f32(r.joint_pos).contiguous(),
                "joint_rot": f32(quat_to_mat(r.joint_quat)).contiguous(),
                "sphere_link": torch.as_tensor(r.sphere_link, dtype=torch.int32, device=device),
                "sphere_center": f32(r.sphere_center).contiguous(),
                "radii": f32(r.sphere_radius).contiguous(),
            }
        return self._fks[key]

    def running(self, states, actions, context):
        """(B, N, H) from the joint angles ``states[..., :7]`` (B, N, H, S): on the Warp
        backend FK and signed distances run in one kernel (no centres in memory); on the
        torch backend through :class:`SphereFK` and :meth:`from_spheres`."""
        if self.config.backend == "torch":
            fk = self.sphere_fk(states.device, states.dtype)
            return self.from_spheres(fk(states[..., :NUM_JOINTS]), fk.radii, context)
        from l2o.geometry.sdf import chain_sphere_collision

        if context is None or any(k not in context.keys() for k in CONTEXT_KEYS):
            raise KeyError(f"the collision cost needs the packed world in context: {CONTEXT_KEYS}")
        b = states.shape[0]
        q = states[..., :NUM_JOINTS].reshape(b, -1, NUM_JOINTS)
        cost, _ = chain_sphere_collision(
            q,
            self._chain(states.device),
            context,
            self.config.activation_distance,
            self.config.weight,
            self.config.reduce,
        )
        return cost.reshape(states.shape[:-1]).to(states.dtype)
