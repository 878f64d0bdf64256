"""The Franka Panda's kinematic MPC model (STORM's): Warp kernels and a torch reference.

State (22,) = q (7), dq (7), ddq (7), t (1); control = joint accelerations (7,), clamped
to +-``max_acceleration``; semi-implicit Euler over the horizon with uniform steps or
STORM's schedule (``uniform_steps`` steps of ``dt``, then the rest rising linearly to
``max_dt``: 15 x 0.02 s then 15 up to 0.2 s, ~1.95 s look-ahead at H = 30).

* :class:`FrankaDynamics` (``franka``): one Warp kernel per MPC step, one thread per
  (environment, sample) fusing the whole horizon, CPU or CUDA, sharing memory with torch
  (``wp.from_torch``); on CUDA the launch is captured once in a CUDA graph per shape
  (inside a caller's torch CUDA graph capture it is launched directly on the capturing
  stream instead).
  Given the Franka cost terms (:mod:`l2o.costs.franka`), :meth:`FrankaDynamics.rollout_cost`
  evaluates them in the same kernel; any other cost takes the generic path (states, then
  ``cost.total``).
* :class:`FrankaTorchDynamics` (``franka_torch``): the same model in torch, with costs on
  pytorch-kinematics FK (the reference for tests and the benchmark's peer).

Both read the robot from the packaged MJCF (:func:`l2o.robots.panda.load_panda`).
"""

from __future__ import annotations

import functools
import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch

from l2o.config import ConfigError
from l2o.dynamics.base import Dynamics
from l2o.kernels.franka_layout import NUM_PARAMS, STATE_DIM
from l2o.robots.panda import NUM_JOINTS, load_panda

if TYPE_CHECKING:
    from tensordict import TensorDictBase

    from l2o.costs.base import Cost

logger = logging.getLogger(__name__)


@dataclass
class FrankaConfig:
    """Parameters of the Franka kinematic model."""

    model: str = ""
    """Path of the robot's MJCF; empty: the packaged ``l2o/assets/panda/panda.xml``."""
    max_acceleration: float | list[float] = 5.0
    """Joint acceleration bound (rad/s^2), one number or one per joint (STORM: 5)."""
    dt: float = 0.02
    """Step of the control period, s (``step`` uses it; the schedule starts with it)."""
    schedule: Literal["uniform", "storm"] = "storm"
    """Horizon time steps: all ``dt``, or STORM's (``uniform_steps`` of ``dt``, then rising
    linearly to ``max_dt``)."""
    uniform_steps: int = 15
    """Steps of ``dt`` at the start of the STORM schedule."""
    max_dt: float = 0.2
    """Last step of the STORM schedule, s."""
    cuda_graph: bool = True
    """On CUDA, capture the rollout kernel in a CUDA graph per input shape and replay it."""
    rollout: Literal["serial", "horizon"] = "serial"
    """Rollout kernels of the Warp model (the torch reference ignores it): one thread per
    sample walking the horizon, or the horizon split over threads as well, then summed
    (:mod:`l2o.kernels.franka_warp_hpar`: same states, costs equal up to float32 rounding)."""
    cpu_threads: int = 0
    """On the CPU, split the rollout kernel's launch into this many contiguous chunks of
    the samples, launched concurrently from a thread pool (Warp runs one launch's threads
    serially on one core and releases the GIL while it runs); 0: the usable cores."""
    cpu_lanes: bool = True
    """On the CPU, roll out 8 samples per kernel thread in vector form where the kernel
    has that form (costs of Franka terms without orientation, no states) and the installed
    Warp's scalar max and min treat NaN as the lanes do (:mod:`l2o.kernels.lanes_rule`):
    the same floats, one vector instruction for 8 samples."""
    cpu_min_chunk: int = 256
    """Fewest (environment, sample) threads per chunk of a split CPU launch: smaller
    launches are split into fewer chunks (handing a chunk to a pool thread has a fixed
    cost, more than a small chunk's work)."""

    def __post_init__(self):
        if self.dt <= 0 or self.max_dt <= 0:
            raise ConfigError(f"dt and max_dt must be > 0, got {self.dt}, {self.max_dt}")
        if self.uniform_steps < 0:
            raise ConfigError(f"uniform_steps must be >= 0, got {self.uniform_steps}")
        if self.cpu_threads < 0:
            raise ConfigError(
                f"cpu_threads must be >= 0 (0: the usable cores), got {self.cpu_threads}"
            )
        if self.cpu_min_chunk < 1:
            raise ConfigError(f"cpu_min_chunk must be >= 1, got {self.cpu_min_chunk}")
        bounds = (
            self.max_acceleration
            if isinstance(self.max_acceleration, list)
            else [self.max_acceleration]
        )
        if len(bounds) not in (1, NUM_JOINTS) or any(b <= 0 for b in bounds):
            raise ConfigError(
                f"max_acceleration must be > 0, one or 7 values, got {self.max_acceleration}"
            )


def time_steps(config: FrankaConfig, horizon: int) -> torch.Tensor:
    """The horizon's step lengths, (H,) float64."""
    if config.schedule == "uniform":
        return torch.full((horizon,), config.dt, dtype=torch.float64)
    u = min(config.uniform_steps, horizon)
    ramp = torch.linspace(config.dt, config.max_dt, horizon - u, dtype=torch.float64)
    return torch.cat([torch.full((u,), config.dt, dtype=torch.float64), ramp])


class _FrankaBase(Dynamics):
    state_dim = STATE_DIM
    action_dim = NUM_JOINTS

    def __init__(self, config: FrankaConfig | None = None):
        super().__init__(config or FrankaConfig())
        self.robot = load_panda(self.config.model or None)
        bound = torch.as_tensor(self.config.max_acceleration, dtype=torch.float32)
        self._high = bound.expand(NUM_JOINTS).clone()
        self._dts: dict[tuple, torch.Tensor] = {}

    @property
    def action_low(self) -> torch.Tensor:
        return -self._high

    @property
    def action_high(self) -> torch.Tensor:
        return self._high

    def dts(self, horizon: int, device, dtype=torch.float32) -> torch.Tensor:
        """(H,) step lengths on ``device`` (cached)."""
        key = (horizon, str(device), dtype)
        if key not in self._dts:
            self._dts[key] = time_steps(self.config, horizon).to(device=device, dtype=dtype)
        return self._dts[key]

    def limits(self, device, dtype=torch.float32) -> torch.Tensor:
        """(5, 7): a_low, a_high, q_min, q_max, v_max."""
        r = self.robot
        rows = [-self._high.numpy(), self._high.numpy(), r.q_min, r.q_max, r.v_max]
        return torch.as_tensor(np.stack(rows), device=device, dtype=dtype)

    def step(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """One control period ``dt``: state (..., 22), action (..., 7) -> (..., 22)."""
        low, high = self.action_low.to(action), self.action_high.to(action)
        a = torch.maximum(torch.minimum(action, high), low)
        dt = self.config.dt
        q, dq, t = state[..., :7], state[..., 7:14], state[..., 21:]
        dq = dq + a * dt
        q = q + dq * dt
        return torch.cat([q, dq, a, t + dt], -1)

    def torch_rollout(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The model in torch: state (B, 22), actions (B, N, H, 7) -> (B, N, H, 22)."""
        b, n, h, _ = actions.shape
        low, high = self.action_low.to(actions), self.action_high.to(actions)
        a = torch.maximum(torch.minimum(actions, high), low)
        dts = self.dts(h, actions.device, actions.dtype)
        q = state[:, None, :7].expand(b, n, 7)
        dq = state[:, None, 7:14].expand(b, n, 7)
        qs, dqs = [], []
        for k in range(h):
            dq = dq + a[:, :, k] * dts[k]
            q = q + dq * dts[k]
            qs.append(q)
            dqs.append(dq)
        t = state[:, None, None, 21:] + torch.cumsum(dts, 0)[None, None, :, None]
        return torch.cat([torch.stack(qs, 2), torch.stack(dqs, 2), a, t.expand(b, n, h, 1)], -1)


class FrankaTorchDynamics(_FrankaBase):
    """The torch reference (``franka_torch``): python loop over H, costs via their torch
    implementations (pytorch-kinematics FK)."""

    Config = FrankaConfig

    def rollout(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.torch_rollout(state, actions)


class FrankaDynamics(_FrankaBase):
    """The Warp model (``franka``): one fused kernel per MPC step, CPU or CUDA."""

    Config = FrankaConfig

    def __init__(self, config: FrankaConfig | None = None):
        super().__init__(config)
        from l2o.kernels import franka_warp

        self._k = franka_warp
        self._consts: dict[str, dict] = {}
        self._graphs: dict[tuple, dict] = {}
        self._fused: dict[int, tuple] = {}
        self._cost_buffers: dict[tuple, torch.Tensor] = {}  # CPU launches write here
        self._side_streams: dict[str, tuple] = {}
        self._launches: dict[tuple, list] = {}
        self._chunks: dict[tuple, list] = {}

    # -- constant inputs, per device ----------------------------------------------------
    def _constants(self, device: torch.device) -> dict:
        key = str(device)
        if key not in self._consts:
            import warp as wp

            r = self.robot

            def tf(pos, quat):  # warp transforms are (px, py, pz, qx, qy, qz, qw)
                return [*pos, quat[1], quat[2], quat[3], quat[0]]

            f32 = {"device": device, "dtype": torch.float32}
            alpha = torch.as_tensor(r.joint_alpha)
            tensors = {
                "offsets": torch.tensor(r.joint_pos, **f32),
                "alphas": torch.stack([alpha.cos(), alpha.sin()], -1).to(**f32),
                "ee": torch.tensor([tf(r.ee_pos, r.ee_quat)], **f32),
                "limits": self.limits(device).contiguous(),
                "sphere_start": torch.tensor(r.sphere_start, device=device, dtype=torch.int32),
                "sphere_center": torch.tensor(r.sphere_center, **f32),
                "dummy2": torch.zeros(1, 4, **f32),
                "dummy4": torch.zeros(1, 1, 1, 1, **f32),
            }
            arrays = {
                "offsets": wp.from_torch(tensors["offsets"], dtype=wp.vec3),
                "alphas": wp.from_torch(tensors["alphas"], dtype=wp.vec2),
                "ee": wp.from_torch(tensors["ee"], dtype=wp.transform),
                "limits": wp.from_torch(tensors["limits"]),
                "sphere_start": wp.from_torch(tensors["sphere_start"]),
                "sphere_center": wp.from_torch(tensors["sphere_center"], dtype=wp.vec3),
                "dummy2": wp.from_torch(tensors["dummy2"]),
                "dummy4": wp.from_torch(tensors["dummy4"]),
            }
            self._consts[key] = {"tensors": tensors, "arrays": arrays}
        return self._consts[key]

    # -- forward kinematics ----------------------------------------------------------------
    def forward_kinematics(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Warp FK: q (M, 7) -> end-effector pose (M, 7) as (x, y, z, qw, qx, qy, qz) and
        collision-sphere centres (M, K, 3), world frame."""
        import warp as wp

        q = q.detach().to(torch.float32).contiguous()
        c = self._constants(q.device)["arrays"]
        m = q.shape[0]
        ee = torch.empty(m, 7, device=q.device, dtype=torch.float32)
        spheres = torch.empty(m, self.robot.num_spheres, 3, device=q.device, dtype=torch.float32)
        wp.launch(
            self._k.fk_kernel,
            dim=m,
            inputs=[
                wp.from_torch(q),
                c["offsets"],
                c["alphas"],
                c["ee"],
                c["sphere_start"],
                c["sphere_center"],
                wp.from_torch(ee, dtype=wp.transform),
                wp.from_torch(spheres, dtype=wp.vec3),
            ],
            device=_wp_device(q.device),
            stream=_wp_stream(q.device),
        )
        pose = torch.cat([ee[:, :3], ee[:, 6:7], ee[:, 3:6]], -1)
        return pose, spheres

    # -- rollouts -----------------------------------------------------------------------------
    def rollout(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """States after each action, (B, N, H, 22), from the Warp kernel."""
        b, n, h, _ = actions.shape
        out = torch.empty(b, n, h, STATE_DIM, device=actions.device, dtype=torch.float32)
        params = torch.zeros(NUM_PARAMS, device=actions.device)
        self._launch(state, actions, None, None, params, out, None)
        return out.to(actions.dtype)

    def rollout_cost(
        self,
        state: torch.Tensor,
        actions: torch.Tensor,
        cost: Cost,
        context: TensorDictBase | None = None,
    ) -> torch.Tensor:
        """Total cost (B, N): fused in one kernel when ``cost`` is made of Franka terms."""
        from l2o.costs.franka import fused_params

        key = id(cost)
        cached = self._fused.get(key)
        if cached is None or cached[0] is not cost:
            # cost configs are read once per cost object (the kernel's parameter vector)
            cached = (cost, fused_params(cost), {})
            self._fused[key] = cached
        _, fused, per_device = cached
        if fused is None:
            return super().rollout_cost(state, actions, cost, context)
        params, use_rot = fused
        dev_key = str(actions.device)
        if dev_key not in per_device:
            per_device[dev_key] = params.to(actions.device)
        params = per_device[dev_key]
        if context is None or "goal" not in context.keys():
            raise KeyError("the Franka costs need context['goal'] (B, 3)")
        goal = context.get("goal")
        goal_quat = context.get("goal_quat") if use_rot else None
        if use_rot and goal_quat is None:
            raise KeyError("an orientation weight needs context['goal_quat'] (B, 4)")
        b, n = actions.shape[:2]
        # A Warp graph cannot be launched on a stream that torch is capturing (the caller's
        # own CUDA graph, e.g. l2o.cuda_graph): there, launch the kernel itself on torch's
        # capturing stream, so it becomes a node of the caller's graph.
        capturing = actions.is_cuda and torch.cuda.is_current_stream_capturing()
        if actions.is_cuda and self.config.cuda_graph and not capturing:
            return self._graph_launch(state, actions, goal, goal_quat, params)
        if actions.is_cpu:
            out = self._cost_buffers.get((b, n))
            if out is None:
                out = self._cost_buffers[b, n] = torch.empty(b, n, dtype=torch.float32)
            self._launch(state, actions, goal, goal_quat, params, None, out)
            return out.clone() if actions.dtype == out.dtype else out.to(actions.dtype)
        out = torch.empty(b, n, device=actions.device, dtype=torch.float32)
        self._launch(state, actions, goal, goal_quat, params, None, out)
        return out.to(actions.dtype)

    def _launch(self, state, actions, goal, goal_quat, params, states_out, cost_out, stream=None):
        if self.config.rollout == "horizon":
            from l2o.kernels.franka_warp_hpar import launch

            return launch(
                self, state, actions, goal, goal_quat, params, states_out, cost_out, stream
            )
        import warp as wp

        device = actions.device
        c = self._constants(device)["arrays"]
        b, n, h, _ = actions.shape
        f32 = torch.float32
        dts = self.dts(h, device)
        compute_cost = cost_out is not None
        use_rot = goal_quat is not None

        keep = []  # converted copies must outlive the launch (a descriptor holds no reference)

        def arr(t):  # a bare descriptor: cheaper to build and pass than a wp.array
            t = t.to(f32).contiguous()
            keep.append(t)
            return wp.from_torch(t, return_ctype=True)

        if device.type == "cpu":
            # inputs as float32 contiguous tensors (kept alive by ``tensors`` until the
            # launch returns); the outputs are written in place, so they are used as they are
            tensors = {
                0: state.to(f32).contiguous(),
                1: actions.to(f32).contiguous(),
                7: goal.to(f32).contiguous() if compute_cost else None,
                8: goal_quat.to(f32).contiguous() if use_rot else None,
                9: params.to(f32).contiguous(),
                13: states_out,
                14: cost_out,
            }
            flags = (compute_cost, use_rot, states_out is not None)
            self._cpu_launch(c, self._dts_array(h, device, dts), tensors, flags)
            return

        wp.launch(
            self._k.rollout_kernel,
            dim=(b, n),
            inputs=[
                arr(state),
                arr(actions),
                self._dts_array(h, device, dts),
                c["offsets"],
                c["alphas"],
                c["ee"],
                c["limits"],
                arr(goal) if compute_cost else c["dummy2"],
                arr(goal_quat) if use_rot else c["dummy2"],
                arr(params),
                int(compute_cost),
                int(use_rot),
                int(states_out is not None),
                arr(states_out) if states_out is not None else c["dummy4"],
                arr(cost_out) if compute_cost else c["dummy2"],
            ],
            device=_wp_device(device),
            stream=stream if stream is not None else _wp_stream(device),
        )

    def cpu_chunks(self, b: int, n: int, align: int = 1) -> list[tuple[int, int]]:
        """The sample ranges [lo, hi) of a CPU launch over (B, N) threads: up to
        ``cpu_threads`` contiguous chunks of at least ``cpu_min_chunk`` threads each, their
        bounds multiples of ``align`` (but the last)."""
        threads = self.config.cpu_threads or _usable_cores()
        groups = -(-n // align)
        k = max(1, min(threads, (b * n) // self.config.cpu_min_chunk, groups))
        bounds = [min(n, align * ((i * groups) // k)) for i in range(k + 1)]
        return list(zip(bounds[:-1], bounds[1:], strict=True))

    def _cpu_launch(self, c: dict, dts, tensors: dict, flags: tuple) -> None:
        """Launch the rollout kernel on the CPU, split over sample chunks (:meth:`cpu_chunks`).

        ``tensors`` maps the kernel's array argument indices to float32 tensors (None where
        unused); the per-sample ones (actions, states, costs) are (B, N, ...), each chunk
        gets their view ``[:, lo:hi]``. Each chunk is a launch recorded once per shape
        (``wp.launch(..., record_cmd=True)``), its array arguments swapped on later calls
        only where the tensor's address, shape or strides changed: that skips Warp's
        argument checks and packing, most of a small launch's host time. Every thread reads
        and writes only its own sample, so the result does not depend on the split. Costs
        without orientation and states use :func:`rollout_cost_lanes_kernel` (``cpu_lanes``):
        the same floats, several samples per thread.
        """
        import warp as wp

        from l2o.kernels.lanes_rule import lanes_rule_matches

        b, n, h, _ = tensors[1].shape
        width = self._k.LANES
        # the lanes kernel rolls out whole groups of LANES samples at ~4x the scalar
        # kernel's speed per sample, so even a group of 2 used lanes in 8 is cheaper than
        # the scalar kernel (at B = 150 with 4 samples per row: 0.79 against 1.35 ms a
        # step); only where the installed Warp's scalar max/min treat NaN as the lanes do
        # (else the lanes would not give its floats)
        lanes = self.config.cpu_lanes and flags == (True, False, False) and lanes_rule_matches()
        chunks = self._chunks.get((b, n, lanes))
        if chunks is None:
            chunks = self._chunks[b, n, lanes] = self.cpu_chunks(b, n, width if lanes else 1)
        key = (b, n, h, *flags, len(chunks), lanes)
        cmds = self._launches.get(key)
        if lanes:  # rollout_cost_lanes_kernel's arguments: index in ``tensors`` or name
            kernel, order = self._k.rollout_cost_lanes_kernel, _LANES_ORDER
        else:
            kernel, order = self._k.rollout_kernel, _SCALAR_ORDER
        if cmds is None:
            cmds = self._launches[key] = []
            fixed = {**c, "dts": dts, **{f"flag{i}": int(f) for i, f in enumerate(flags)}}
            fixed.update({7: c["dummy2"], 8: c["dummy2"], 13: c["dummy4"], 14: c["dummy2"]})
            for lo, hi in chunks:
                slots: dict[int, tuple] = {}
                args = {**fixed, **_swapped(tensors, lo, hi, slots)}
                threads = -(-(hi - lo) // width) if lanes else hi - lo
                cmd = wp.launch(
                    kernel, dim=(b, threads), inputs=[args[i] for i in order], device="cpu",
                    record_cmd=True,
                )  # fmt: skip
                cmds.append((cmd, lo, hi, slots))
        else:
            position = _POSITIONS[order]
            for cmd, lo, hi, slots in cmds:
                for index, value in _swapped(tensors, lo, hi, slots).items():
                    cmd.set_param_at_index_from_ctype(position[index], value)
        if len(cmds) == 1:
            cmds[0][0].launch()
            return
        pool = _launch_pool()
        futures = [pool.submit(cmd.launch) for cmd, *_ in cmds[1:]]
        cmds[0][0].launch()
        for f in futures:
            f.result()

    def _dts_array(self, horizon: int, device, dts: torch.Tensor):
        """The (H,) step lengths as a cached warp array (``dts`` stays alive in the cache)."""
        import warp as wp

        arrays = self._constants(device)["arrays"]
        key = ("dts", horizon)
        if key not in arrays:
            arrays[key] = wp.from_torch(dts)
        return arrays[key]

    def _graph_launch(self, state, actions, goal, goal_quat, params) -> torch.Tensor:
        """CUDA: copy the inputs into static buffers and replay the captured launch.

        Capture and replay run on a side stream of this model's (CUDA cannot capture the
        legacy default stream that torch uses by default), ordered against the caller's
        stream by events both ways.
        """
        import warp as wp

        b, n, h, _ = actions.shape
        device = actions.device
        key = (str(device), b, n, h, goal_quat is not None)
        caller = torch.cuda.current_stream(device)
        if str(device) not in self._side_streams:
            torch_side = torch.cuda.Stream(device)
            self._side_streams[str(device)] = (torch_side, wp.stream_from_torch(torch_side))
        side, wp_side = self._side_streams[str(device)]
        side.wait_stream(caller)
        with torch.cuda.stream(side):
            g = self._graphs.get(key)
            if g is None:
                g = self._capture(key, b, n, h, device, goal_quat is not None, wp_side)
            g["state"].copy_(state)
            g["actions"].copy_(actions)
            g["goal"].copy_(goal)
            if goal_quat is not None:
                g["goal_quat"].copy_(goal_quat)
            g["params"].copy_(params)
            wp.capture_launch(g["graph"], stream=wp_side)
            out = g["cost"].to(actions.dtype, copy=True)
        caller.wait_stream(side)
        out.record_stream(caller)
        return out

    def _capture(self, key, b, n, h, device, use_rot: bool, stream) -> dict:
        import warp as wp

        f32 = {"device": device, "dtype": torch.float32}
        g = {
            "state": torch.zeros(b, STATE_DIM, **f32),
            "actions": torch.zeros(b, n, h, NUM_JOINTS, **f32),
            "goal": torch.zeros(b, 3, **f32),
            "goal_quat": torch.zeros(b, 4, **f32) if use_rot else None,
            "params": torch.zeros(NUM_PARAMS, **f32),
            "cost": torch.zeros(b, n, **f32),
        }
        args = (g["state"], g["actions"], g["goal"], g["goal_quat"], g["params"], None, g["cost"])
        self._launch(*args, stream=stream)  # loads the module outside the capture
        with wp.ScopedCapture(device=_wp_device(device), stream=stream) as capture:
            self._launch(*args, stream=stream)
        g["graph"] = capture.graph
        self._graphs[key] = g
        logger.debug("captured a CUDA graph for %s", key)
        return g


#: the arguments of the rollout kernels in order: indices into ``_cpu_launch``'s tensors
#: (numbered as the scalar kernel's arguments), or names of constants
_SCALAR_ORDER = (0, 1, "dts", "offsets", "alphas", "ee", "limits", 7, 8, 9,
                 "flag0", "flag1", "flag2", 13, 14)  # fmt: skip
_LANES_ORDER = (0, 1, "dts", "offsets", "alphas", "ee", "limits", 7, 9, 14)
_POSITIONS = {order: {i: k for k, i in enumerate(order)} for order in (_SCALAR_ORDER, _LANES_ORDER)}
#: the rollout kernel's (B, N, ...) array arguments (actions, states_out, cost_out): a split
#: CPU launch passes each chunk its samples' view
_PER_SAMPLE = (1, 13, 14)


def _swapped(tensors: dict, lo: int, hi: int, slots: dict) -> dict:
    """Descriptors of the tensors (index -> tensor or None) whose address, shape or strides
    differ from the last ones passed (``slots``, updated), per-sample ones sliced to
    samples [lo, hi)."""
    import warp as wp

    out = {}
    for index, t in tensors.items():
        if t is None:
            continue
        layout = (t.data_ptr(), t.shape, t.stride())
        if slots.get(index) != layout:
            source = t[:, lo:hi] if index in _PER_SAMPLE else t
            out[index] = wp.from_torch(source, return_ctype=True)
            slots[index] = layout
    return out


@functools.cache
def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


@functools.cache
def _launch_pool() -> ThreadPoolExecutor:
    """The threads that run split CPU launches (made once per process, on first use)."""
    return ThreadPoolExecutor(
        max_workers=max(1, _usable_cores() - 1), thread_name_prefix="l2o-warp"
    )


# a forked child has none of the parent's pool threads: it makes its own pool
os.register_at_fork(after_in_child=_launch_pool.cache_clear)


def _wp_device(device: torch.device) -> str:
    device = torch.device(device)
    if device.type == "cuda":
        return f"cuda:{device.index if device.index is not None else torch.cuda.current_device()}"
    return "cpu"


def _wp_stream(device: torch.device):
    """Warp stream wrapping torch's current stream (so no cross-stream sync is needed; under
    a torch CUDA graph capture it is the capturing stream, so the launch is captured)."""
    if torch.device(device).type != "cuda":
        return None
    from l2o.cuda_graph import warp_stream

    return warp_stream(device)
