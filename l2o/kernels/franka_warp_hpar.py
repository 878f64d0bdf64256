"""The Franka rollout of :mod:`l2o.kernels.franka_warp` parallel over the horizon as well.

The serial ``rollout_kernel`` runs one thread per (environment b, sample n) that walks the
H steps in turn, so at small B x N a GPU step waits on H chained forward kinematics. Here
the horizon is split over threads too:

1. ``hpar_step_kernel``, one thread per (b, n, chunk of L consecutive steps): the state at
   the chunk's start by the serial kernel's semi-implicit Euler recurrence, re-run from the
   start state without costs, then the chunk's L steps with their forward kinematics and
   cost terms, as in the serial kernel. The recurrence is linear in the clamped
   accelerations (the kernel clamps accelerations, never positions), so q_h and dq_h are
   prefix sums; a log-depth scan would reorder their float32 additions, whereas re-running
   the recurrence gives exactly the serial kernel's states (same operations in the same
   order) for a few multiply-adds per joint and skipped step: cheap next to a step's
   forward kinematics (seven sine-cosine pairs and link products). Threads of one sample
   are adjacent, so their action loads coincide.
2. ``hpar_sum_kernel``, one thread per (b, n): the per-step costs (B, N, H) summed over the
   horizon in step order, as the serial kernel accumulates them (skipped when one thread
   walks the whole horizon, L = H, and sums as it goes).

L (:func:`steps_per_thread`) is 1 (one thread per step) while B x N x H threads do not
fill the GPU, larger when they do (up to H: the serial layout), and H on the CPU.

Outputs are the serial kernel's: the total cost (B, N) and, when asked for, the states
(B, N, H, 22). Per-step cost terms are those of the serial kernel, added in its order; the
only difference is that each chunk starts its joint sines and cosines from ``sin`` and
``cos`` (the serial kernel: from the start state), a float32 rounding difference.

:func:`launch` takes the serial launch's arguments (see
:meth:`l2o.dynamics.franka.FrankaDynamics._launch`) and works on Warp's CPU and CUDA
devices, inside CUDA graph captures too (no allocation there once a shape has been seen).
"""

from __future__ import annotations

import torch
import warp as wp

from l2o._warp import init_warp
from l2o.dynamics.franka import _wp_device, _wp_stream
from l2o.kernels.franka_layout import (
    NUM_JOINTS,
    QLIM_MARGIN,
    STOP_DECEL,
    VLIM_SCALE,
    W_EFFORT,
    W_GOAL,
    W_GOAL_TERMINAL,
    W_QLIM,
    W_ROT,
    W_ROT_TERMINAL,
    W_SMOOTH,
    W_STOP,
    W_VLIM,
)
from l2o.kernels.franka_warp import dh_link_cs, hinge, rotate_cs

init_warp()  # one quiet initialisation, shared by every kernel module

vec7 = wp.types.vector(length=7, dtype=wp.float32)


@wp.kernel
def hpar_step_kernel(
    state: wp.array2d(dtype=float),
    actions: wp.array4d(dtype=float),
    dts: wp.array(dtype=float),
    offsets: wp.array(dtype=wp.vec3),
    alphas: wp.array(dtype=wp.vec2),
    ee: wp.array(dtype=wp.transform),
    limits: wp.array2d(dtype=float),
    goal: wp.array2d(dtype=float),
    goal_quat: wp.array2d(dtype=float),
    w: wp.array(dtype=float),
    compute_cost: int,
    use_rot: int,
    write_states: int,
    steps: int,
    states_out: wp.array4d(dtype=float),
    step_cost: wp.array3d(dtype=float),
    cost_out: wp.array2d(dtype=float),
):
    """One thread per (b, n, c): steps [c L, c L + L) of actions (B, N, H, 7) from state
    (B, 22), L = ``steps``; their cost terms into ``step_cost`` (B, N, H) when
    ``compute_cost`` (when one thread walks the whole horizon, L >= H, their sum into
    ``cost_out`` (B, N) instead), their states into ``states_out`` (B, N, H, 22) when
    ``write_states``. Other arguments as the serial ``rollout_kernel``'s."""
    b, n, chunk = wp.tid()
    horizon = actions.shape[2]
    first = chunk * steps
    last = wp.min(first + steps, horizon)
    q = vec7()
    dq = vec7()
    cq = vec7()
    sq = vec7()
    lo = vec7()
    hi = vec7()
    for j in range(NUM_JOINTS):
        q[j] = state[b, j]
        dq[j] = state[b, NUM_JOINTS + j]
        lo[j] = limits[0, j]
        hi[j] = limits[1, j]
    # the serial kernel's sums, in its order: t_end = t0 + dt_0 + ... ; t = t0 + dt_0 + ...
    t = state[b, 3 * NUM_JOINTS]
    t_end = t
    for k in range(horizon):
        t_end += dts[k]
    a_prev = vec7()
    for k in range(first):  # the steps before this thread's, without costs
        dt = dts[k]
        t += dt
        for j in range(NUM_JOINTS):
            a = wp.clamp(actions[b, n, k, j], lo[j], hi[j])
            v = dq[j] + a * dt
            dq[j] = v
            q[j] = q[j] + v * dt
            a_prev[j] = a
    margin = w[QLIM_MARGIN]
    vscale = w[VLIM_SCALE]
    w_qlim = w[W_QLIM]
    w_vlim = w[W_VLIM]
    w_stop = w[W_STOP]
    a_stop = w[STOP_DECEL]
    w_smooth = w[W_SMOOTH]
    w_effort = w[W_EFFORT]
    ee_x = ee[0]
    g = wp.vec3(0.0, 0.0, 0.0)
    gq = wp.quat_identity()
    if compute_cost != 0:
        g = wp.vec3(goal[b, 0], goal[b, 1], goal[b, 2])
        if use_rot != 0:
            gq = wp.quat(goal_quat[b, 1], goal_quat[b, 2], goal_quat[b, 3], goal_quat[b, 0])
    total = float(0.0)  # noqa: UP018  (warp: a dynamic variable, not a constant)
    for h in range(first, last):
        dt = dts[h]
        t += dt
        t_left = t_end - t
        c = float(0.0)  # noqa: UP018  (warp: a dynamic variable, not a constant)
        for j in range(NUM_JOINTS):
            a = wp.clamp(actions[b, n, h, j], lo[j], hi[j])
            v = dq[j] + a * dt
            p = q[j] + v * dt
            dq[j] = v
            q[j] = p
            if compute_cost != 0:
                # sin and cos at the thread's first step, then the serial kernel's rotation
                cs = wp.vec2(0.0, 0.0)
                if h > first:
                    cs = rotate_cs(cq[j], sq[j], v * dt)
                if cs[0] == 0.0 and cs[1] == 0.0:
                    cs = wp.vec2(wp.cos(p), wp.sin(p))
                cq[j] = cs[0]
                sq[j] = cs[1]
                c += w_qlim * (
                    hinge(p - (limits[3, j] - margin)) + hinge((limits[2, j] + margin) - p)
                )
                av = wp.abs(v)
                c += w_vlim * hinge(av - vscale * limits[4, j])
                over = hinge(av - a_stop * t_left)
                c += w_stop * over * over
                c += w_effort * a * a
                if h > 0:
                    da = a - a_prev[j]
                    c += w_smooth * da * da
            if write_states != 0:
                states_out[b, n, h, j] = p
                states_out[b, n, h, NUM_JOINTS + j] = v
                states_out[b, n, h, 2 * NUM_JOINTS + j] = a
            a_prev[j] = a
        if write_states != 0:
            states_out[b, n, h, 3 * NUM_JOINTS] = t
        if compute_cost != 0:
            rot = wp.identity(n=3, dtype=float)
            pos = wp.vec3(0.0, 0.0, 0.0)
            for j in range(NUM_JOINTS):
                rot, pos = dh_link_cs(rot, pos, offsets[j], alphas[j], cq[j], sq[j])
            ee_pos = pos + rot * wp.transform_get_translation(ee_x)
            wg = w[W_GOAL]
            wr = w[W_ROT]
            if h == horizon - 1:
                wg += w[W_GOAL_TERMINAL]
                wr += w[W_ROT_TERMINAL]
            c += wg * wp.length(ee_pos - g)
            if use_rot != 0:
                qee = wp.quat_from_matrix(rot) * wp.transform_get_rotation(ee_x)
                d = wp.dot(qee, gq)
                c += wr * (1.0 - d * d)
            if steps >= horizon:
                total += c
            else:
                step_cost[b, n, h] = c
    if compute_cost != 0 and steps >= horizon:
        cost_out[b, n] = total


@wp.kernel
def hpar_sum_kernel(step_cost: wp.array3d(dtype=float), cost_out: wp.array2d(dtype=float)):
    """One thread per (b, n): ``cost_out`` (B, N) = step costs (B, N, H) summed in step
    order."""
    b, n = wp.tid()
    total = float(0.0)  # noqa: UP018
    for h in range(step_cost.shape[2]):
        total += step_cost[b, n, h]
    cost_out[b, n] = total


def steps_per_thread(b: int, n: int, h: int, device: torch.device) -> int:
    """Steps L each thread walks: on CUDA the fewest that keep B x N x H / L threads within
    the GPU's resident thread slots (2048 per multiprocessor), so small B x N spread the
    horizon over threads (L = 1: one step each) while large ones, which fill the GPU
    anyway, come back to the serial kernel's layout without re-run steps; on the CPU,
    whose Warp threads run one after another, the whole horizon (L = H)."""
    if device.type != "cuda":
        return max(h, 1)
    slots = 2048 * wp.get_device(_wp_device(device)).sm_count
    return min(max(h, 1), max(1, -(-b * n * h // slots)))


def launch(
    model, state, actions, goal, goal_quat, params, states_out, cost_out, stream=None, steps=None
):
    """The serial launch's contract (:meth:`l2o.dynamics.franka.FrankaDynamics._launch`)
    with the horizon-parallel kernels: state (B, 22), actions (B, N, H, 7), goal (B, 3) or
    None, goal_quat (B, 4) or None, params (NUM_PARAMS,); fills ``cost_out`` (B, N) and/or
    ``states_out`` (B, N, H, 22), float32 tensors on the actions' device. ``steps``: steps
    per thread, default :func:`steps_per_thread`."""
    device = actions.device
    consts = model._constants(device)
    c = consts["arrays"]
    b, n, h, _ = actions.shape
    compute_cost = cost_out is not None
    use_rot = goal_quat is not None
    if steps is None:  # per shape: the device query is not free
        key = ("hpar_steps", b, n, h)
        if key not in c:
            c[key] = steps_per_thread(b, n, h, device)
        steps = c[key]
    keep = []  # converted copies must outlive the launch (a descriptor holds no reference)

    def arr(x):
        x = x.to(torch.float32).contiguous()
        keep.append(x)
        return wp.from_torch(x, return_ctype=True)

    if "dummy3" not in c:
        consts["tensors"]["dummy3"] = torch.zeros(1, 1, 1, device=device)
        c["dummy3"] = wp.from_torch(consts["tensors"]["dummy3"])
    step_cost = c["dummy3"]
    summed = compute_cost and steps < h  # else each thread sums its whole horizon itself
    total = arr(cost_out) if compute_cost else c["dummy2"]
    if summed:
        # per-shape scratch, allocated outside any capture on the first (warm-up) call
        key = ("hpar_step_cost", b, n, h)
        if key not in c:
            consts["tensors"][key] = torch.empty(b, n, h, device=device, dtype=torch.float32)
            c[key] = wp.from_torch(consts["tensors"][key])
        step_cost = c[key]
    wp_device = _wp_device(device)
    wp_stream = stream if stream is not None else _wp_stream(device)
    wp.launch(
        hpar_step_kernel,
        dim=(b, n, -(-h // steps)),
        inputs=[
            arr(state),
            arr(actions),
            model._dts_array(h, device, model.dts(h, device)),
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
            steps,
            arr(states_out) if states_out is not None else c["dummy4"],
            step_cost,
            total,
        ],
        device=wp_device,
        stream=wp_stream,
    )
    if summed:
        wp.launch(
            hpar_sum_kernel,
            dim=(b, n),
            inputs=[step_cost, total],
            device=wp_device,
            stream=wp_stream,
        )
