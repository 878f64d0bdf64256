"""Scene drawing: a task's plant, its obstacles and goal, and the controller's rollouts.

A :class:`TaskView` owns the viser scene nodes of one runner under ``/<root>``, placed at an
offset (so two controllers can share one scene side by side), and redraws them from a
:class:`~l2o.viz.runner.Snapshot`. Rollouts: the ``top_k`` cheapest candidates of the last
step and the update's solution (the mean plan), rolled out from the state the plan was made
from by a dynamics model of the drawing side's own (the controller's is never touched from
this thread), drawn as line strips coloured by cost (green cheapest, red dearest of the
k).
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from l2o.viz.runner import Runner, Snapshot

logger = logging.getLogger(__name__)

#: Points drawn per rollout path at most (longer horizons are decimated, the ends kept).
MAX_PATH_POINTS = 32
#: Colours (RGB) of the scene.
CHEAP, DEAR, PLAN = np.array([40, 200, 90]), np.array([230, 60, 50]), (40, 110, 255)
ROBOT, GOAL, OBSTACLE = (225, 225, 230), (240, 70, 60), (250, 160, 40)


def cost_colors(costs: np.ndarray) -> np.ndarray:
    """(k,) costs -> (k, 3) uint8 colours, by rank: the cheapest green, the dearest red."""
    k = costs.shape[0]
    rank = np.empty(k)
    rank[np.argsort(costs, kind="stable")] = np.arange(k) / max(k - 1, 1)
    return (CHEAP[None] + rank[:, None] * (DEAR - CHEAP)[None]).astype(np.uint8)


def path_points(length: int, most: int = MAX_PATH_POINTS) -> torch.Tensor:
    """Indices of the points drawn of a path of ``length``: every one up to ``most``, else
    ``most`` evenly spaced ones, the first and last included."""
    if length <= most:
        return torch.arange(length)
    return torch.linspace(0, length - 1, most).round().long()


def strips_to_segments(paths: np.ndarray) -> np.ndarray:
    """(k, P, 3) polylines -> (k * (P - 1), 2, 3) line segments."""
    return np.stack([paths[:, :-1], paths[:, 1:]], axis=2).reshape(-1, 2, 3)


def mats_to_wxyz(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 4) unit quaternions (w, x, y, z)."""
    import mujoco

    flat = np.ascontiguousarray(rot, dtype=np.float64).reshape(-1, 9)
    quat = np.empty((len(flat), 4))
    for q, m in zip(quat, flat):  # MuJoCo's is a C call per matrix: cheaper than batching
        mujoco.mju_mat2Quat(q, m)
    return quat.reshape(*np.shape(rot)[:-2], 4)


class TaskView:
    """The scene nodes of one runner.

    Args:
        server: the ``viser.ViserServer``.
        runner: whose task, config and dynamics to draw.
        root: scene-tree name of this copy, e.g. ``"a"``.
        offset: (3,) where this copy's base frame sits in the scene, m.
        top_k: rollouts drawn per step (the cheapest k candidates).
    """

    def __init__(self, server, runner: Runner, root: str, offset=(0.0, 0.0, 0.0), top_k=8):
        self.server, self.runner, self.top_k = server, runner, top_k
        self.root = "/" + root.strip("/")
        self.offset = np.asarray(offset, dtype=np.float64)
        # The drawing side's own model: the controller's may hold per-thread state.
        self.dynamics = runner.task.make_dynamics(runner.config.dynamics)
        self.frame = server.scene.add_frame(self.root, position=self.offset, show_axes=False)
        server.scene.add_label(
            f"{self.root}/label", runner.label or root, position=self.label_position()
        )
        self.samples_node = None
        self.plan_node = None
        self._scene_key = None

    # -- per task ------------------------------------------------------------------------
    def label_position(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 1.2)

    def points(self, states: torch.Tensor) -> torch.Tensor:
        """The drawn point of model states: (..., S) -> (..., 3)."""
        raise NotImplementedError

    def draw_plant(self, snap: Snapshot) -> None:
        """Pose the robot (or cart and pole) at ``snap.state``."""
        raise NotImplementedError

    def draw_context(self, snap: Snapshot) -> None:
        """Goal and obstacles; called when the episode (or the goal) changes."""

    # -- shared ----------------------------------------------------------------------------
    def draw(self, snap: Snapshot) -> None:
        """Redraw everything that ``snap`` changes."""
        self.draw_plant(snap)
        if self._context_changed(snap):
            self.draw_context(snap)
        self.draw_rollouts(snap)

    def _context_changed(self, snap: Snapshot) -> bool:
        """Whether the episode or a context tensor differs from the last drawn (compared in
        place: no copies to Python lists each frame)."""
        last = self._scene_key
        same = (
            last is not None
            and last[0] == snap.episode
            and last[1].keys() == snap.context.keys()
            and all(torch.equal(last[1][k], v) for k, v in snap.context.items())
        )
        if not same:
            self._scene_key = (snap.episode, {k: v.clone() for k, v in snap.context.items()})
        return not same

    @torch.no_grad()
    def rollout_paths(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Top-k sample paths (k, H + 1, 3), their costs (k,) and the plan's path (H + 1, 3),
        each starting at the planning state's point; None before the first step."""
        if snap.samples is None or snap.costs is None or snap.plan is None:
            return None
        costs = snap.costs
        finite = torch.isfinite(costs)
        k = min(self.top_k, int(finite.sum()))
        if k == 0:
            return None
        order = torch.where(finite, costs, torch.inf).topk(k, largest=False).indices
        # (k + 1, H, A); a learned rule's outputs may carry autograd history
        controls = torch.cat([snap.samples[order], snap.plan[None]]).detach()
        state = snap.plan_state[None]
        states = self.dynamics.rollout(state, controls[None].to(state))[0]  # (k + 1, H, S)
        states = torch.cat([state[None].expand(k + 1, 1, -1), states], 1)
        pts = self.points(states[:, path_points(states.shape[1])])
        pts = pts.double().cpu().numpy()
        return pts[:k], costs[order].double().cpu().numpy(), pts[k]

    def draw_rollouts(self, snap: Snapshot) -> None:
        paths = self.rollout_paths(snap)
        if paths is None:
            return
        samples, costs, plan = paths
        colors = np.repeat(cost_colors(costs), samples.shape[1] - 1, axis=0)
        segs = strips_to_segments(samples).astype(np.float32)
        seg_colors = np.repeat(colors[:, None], 2, axis=1)
        plan_segs = strips_to_segments(plan[None]).astype(np.float32)
        self.samples_node = self._segments(
            self.samples_node, "samples", segs, seg_colors, thickness=2.0
        )
        self.plan_node = self._segments(self.plan_node, "plan", plan_segs, PLAN, thickness=5.0)

    def _segments(self, node, name: str, segs: np.ndarray, colors, thickness: float):
        """``node`` updated in place to ``segs`` (colours sent only when they changed: by
        rank they rarely do), or a new node where the segment count changed."""
        if node is not None and len(node.points) == len(segs):
            node.points = segs
            if not isinstance(colors, tuple) and not np.array_equal(node.colors, colors):
                node.colors = colors
            return node
        if node is not None:
            node.remove()
        return self.server.scene.add_line_segments(
            f"{self.root}/rollouts/{name}",
            segs,
            colors,
            thickness=thickness,
            thickness_units="screen",
        )


class CartpoleView(TaskView):
    """The cart as a box on a rail, the pole as a cylinder; rollouts trace the pole's tip."""

    def __init__(self, server, runner, root, offset=(0.0, 0.0, 0.0), top_k=8):
        super().__init__(server, runner, root, offset, top_k)
        dyn = runner.task.config.dynamics
        self.pole_length = 2.0 * dyn.half_length
        rail = runner.task.config.cost.rail_limit
        scene = server.scene
        scene.add_box(
            f"{self.root}/rail",
            color=(120, 120, 130),
            dimensions=(2 * rail, 0.03, 0.03),
            position=(0.0, 0.0, -0.05),
        )
        self.cart = scene.add_box(
            f"{self.root}/robot/cart", color=(60, 60, 70), dimensions=(0.3, 0.18, 0.12)
        )
        self.pole = scene.add_cylinder(
            f"{self.root}/robot/pole", radius=0.02, height=self.pole_length, color=ROBOT
        )

    def label_position(self):
        return (0.0, 0.0, 1.4)

    def points(self, states):
        x, theta = states[..., 0], states[..., 2]
        tip = torch.stack(
            [
                x + self.pole_length * torch.sin(theta),
                torch.zeros_like(x),
                self.pole_length * torch.cos(theta),
            ],
            -1,
        )
        return tip

    def draw_plant(self, snap):
        x, theta = float(snap.state[0]), float(snap.state[2])
        self.cart.position = (x, 0.0, 0.0)
        # theta from upright, positive toward +x: a rotation about +y by theta.
        half = 0.5 * self.pole_length
        self.pole.position = (x + half * math.sin(theta), 0.0, half * math.cos(theta))
        self.pole.wxyz = (math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)


class FrankaView(TaskView):
    """The Panda as the MuJoCo plant's capsules (posed by MuJoCo's kinematics), the goal as
    a sphere (draggable where ``goal_control``), obstacles from the packed world;
    rollouts trace the end effector."""

    def __init__(self, server, runner, root, offset=(0.0, 0.0, 0.0), top_k=8):
        import mujoco
        import trimesh

        from l2o.robots.panda import TorchFK

        super().__init__(server, runner, root, offset, top_k)
        task = runner.task
        self.model = mujoco.MjModel.from_xml_path(str(task.robot.path))
        self.data = mujoco.MjData(self.model)
        # Rollout paths by the Warp model's own FK where it has one (a third of the torch
        # chain's cost per frame), else the torch chain.
        warp_fk = getattr(self.dynamics, "forward_kinematics", None)
        if warp_fk is not None:
            self._ee = lambda q: warp_fk(q.reshape(-1, 7))[0][:, :3].reshape(*q.shape[:-1], 3)
        else:
            torch_fk = TorchFK(task.robot)
            self._ee = lambda q: torch_fk(q)[0]
        capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
        self.capsules = np.array(
            [g for g in range(self.model.ngeom) if self.model.geom_type[g] == capsule]
        )
        radius, half = (
            self.model.geom_size[self.capsules, 0],
            self.model.geom_size[self.capsules, 1],
        )
        self.half = half[:, None]
        # Each capsule is a scaled unit cylinder and two unit spheres; all of the arm's are
        # two instanced meshes, so a pose costs two messages, not two per capsule.
        n = len(self.capsules)
        unit = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        # Few faces (12-sided cylinders, 80-face spheres): the capsules are 2-12 cm across.
        cylinder = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=12)
        sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        scene = server.scene
        self.links = scene.add_batched_meshes_simple(
            f"{self.root}/robot/links",
            cylinder.vertices,
            cylinder.faces,
            batched_wxyzs=unit,
            batched_positions=np.zeros((n, 3)),
            batched_scales=np.stack([radius, radius, 2 * half], -1),
            batched_colors=ROBOT,
            lod="off",
            cast_shadow=False,
            receive_shadow=False,
        )
        self.joints = scene.add_batched_meshes_simple(
            f"{self.root}/robot/joints",
            sphere.vertices,
            sphere.faces,
            batched_wxyzs=np.tile(unit, (2, 1)),
            batched_positions=np.zeros((2 * n, 3)),
            batched_scales=np.concatenate([radius, radius]),
            batched_colors=ROBOT,
            lod="off",
            cast_shadow=False,
            receive_shadow=False,
        )
        self.goal_node = scene.add_icosphere(
            f"{self.root}/goal", radius=0.025, color=GOAL, position=(0.0, 0.0, -10.0)
        )
        self.obstacle_nodes: list = []
        self.gizmo = None

    def label_position(self):
        return (0.0, 0.0, 1.3)

    def points(self, states):
        return self._ee(states[..., :7].float())

    def draw_plant(self, snap):
        import mujoco

        self.data.qpos[:7] = snap.state[:7].double().cpu().numpy()
        mujoco.mj_kinematics(self.model, self.data)
        pos = self.data.geom_xpos[self.capsules]
        rot = self.data.geom_xmat[self.capsules].reshape(-1, 3, 3)
        axis = self.half * rot[:, :, 2]  # each capsule's half segment, along its local z
        self.links.batched_positions = pos
        self.links.batched_wxyzs = mats_to_wxyz(rot)
        self.joints.batched_positions = np.concatenate([pos + axis, pos - axis])

    def add_goal_control(self, on_move) -> None:
        """A draggable gizmo at the goal; ``on_move(position (3,))`` gets every drag, in the
        plant's base frame."""
        self.gizmo = self.server.scene.add_transform_controls(
            f"{self.root}/goal_control",
            scale=0.15,
            disable_rotations=True,
            position=(0.0, 0.0, -10.0),
        )

        @self.gizmo.on_update
        def _(_event) -> None:
            pos = np.asarray(self.gizmo.position, dtype=np.float64)
            self.goal_node.position = pos
            on_move(pos)

    def draw_context(self, snap):
        from l2o.geometry.world import BOX, CAPSULE, F_POS, F_ROT, F_SIZE, SPHERE

        goal = snap.context.get("goal")
        if goal is not None:
            pos = goal.double().cpu().numpy()
            self.goal_node.position = pos
            if self.gizmo is not None and self.runner.goal is None:
                self.gizmo.position = pos  # a new episode's goal, not a drag
        for node in self.obstacle_nodes:
            node.remove()
        self.obstacle_nodes = []
        kinds, floats = snap.context.get("obstacle_int"), snap.context.get("obstacle_float")
        if kinds is None or floats is None:
            return
        scene = self.server.scene
        for i, (kind, f) in enumerate(zip(kinds[:, 0].tolist(), floats.double().cpu().numpy())):
            pos, size = f[F_POS : F_POS + 3], f[F_SIZE : F_SIZE + 4]
            wxyz = mats_to_wxyz(f[F_ROT : F_ROT + 9].reshape(3, 3))
            name = f"{self.root}/obstacles/{i}"
            if kind == SPHERE:
                node = scene.add_icosphere(
                    name, radius=float(size[0]), color=OBSTACLE, position=pos, opacity=0.8
                )
            elif kind == BOX:
                node = scene.add_box(
                    name, color=OBSTACLE, dimensions=tuple(2 * size[:3]), position=pos, wxyz=wxyz
                )
            elif kind == CAPSULE:
                import trimesh

                mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0])
                mesh.visual.face_colors = (*OBSTACLE, 255)
                node = scene.add_mesh_trimesh(name, mesh, position=pos, wxyz=wxyz)
            else:  # padding slots (and meshes, whose grids the packed world does not carry)
                continue
            self.obstacle_nodes.append(node)


def make_view(server, runner: Runner, root: str, offset=(0.0, 0.0, 0.0), top_k: int = 8):
    """The :class:`TaskView` for ``runner``'s task (Cartpole or a Franka task)."""
    from l2o.config import ConfigError

    task = runner.task
    if hasattr(task, "robot"):
        return FrankaView(server, runner, root, offset, top_k)
    if task.name == "cartpole":
        return CartpoleView(server, runner, root, offset, top_k)
    raise ConfigError(
        f"task: {task.name!r} has no scene in the viewer; choose cartpole, franka_reacher "
        "or franka_obstacles"
    )
