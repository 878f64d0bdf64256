"""Franka benchmarks of ``l2o bench franka`` beside its main modes (:mod:`l2o.bench.franka`):
the rollout kernels' option, and two modes.

* ``--rollout serial|horizon`` (every mode): the Warp model's rollout kernels
  (:class:`~l2o.dynamics.franka.FrankaConfig` ``rollout``);
* ``learned`` mode: the Franka Obstacles controller step (its collision cost on the
  rolled-out states) with the learned_residual rule of the Obstacles preset's shape, p50
  and p99 per step, eager and, on CUDA, as one CUDA graph (:func:`run_learned`);
* ``split`` mode: the fused rollout + cost kernels alone, the serial kernel against the
  horizon-parallel ones at several steps per thread (:func:`run_split`).
"""

from __future__ import annotations

import functools
import logging
import statistics
import time

from l2o.bench.franka import _machine, _problem, _sync

logger = logging.getLogger(__name__)


def add_gpu_arguments(p) -> None:
    """Options of the rollout-kernel choice (every mode) and of ``learned`` mode."""
    p.add_argument("--rollout", choices=["serial", "horizon"], default="serial",
                   help="the Warp model's rollout kernels (dynamics rollout: one thread per "
                   "sample, or the horizon split over threads as well)")  # fmt: skip
    p.add_argument("--checkpoint", default=None,
                   help="learned mode: the learned_residual rule's trained weights (default: "
                   "an untrained network of --width, random initial weights)")  # fmt: skip
    p.add_argument("--width", type=int, default=1024,
                   help="learned mode: hidden width of the untrained network")  # fmt: skip


#: the Obstacles preset's learner (l2o/configs/franka_obstacles_l2o.yaml, train.learner) with
#: its expert's temperature
LEARNER = ("update.name=learned_residual", "update.correction=orthogonal",
           "update.dropout=0.1", "update.temperature=0.01")  # fmt: skip


def _learned_controller(n: int, b: int, h: int, device, rollout: str, checkpoint, width: int):
    """Franka Obstacles' controller (collision cost included) with the learned_residual rule,
    and a (B,) TensorDict: the ready pose, goals ahead of it, two spheres across the way."""
    import torch

    from l2o.api import build_controller
    from l2o.geometry.world import World, pack_worlds

    overrides = [*LEARNER, f"task.dynamics.rollout={rollout}", f"device={device}"]
    overrides.append(f"update.checkpoint={checkpoint}" if checkpoint else f"update.hidden={width}")
    controller = build_controller("franka_obstacles", overrides, num_samples=n, horizon=h)
    controller.eval()  # dropout off, as at inference
    td = controller.reset(batch_size=b)
    state, goal = _problem(b, "cpu")
    td.set("state", state)
    td.set("goal", goal)
    td.set("goal_quat", torch.tensor([[0.0, 1.0, 0.0, 0.0]]).expand(b, 4).clone())
    world = World.from_specs([
        {"type": "sphere", "center": [0.45, 0.05, 0.5], "radius": 0.08},
        {"type": "sphere", "center": [0.4, 0.2, 0.35], "radius": 0.06},
    ])  # fmt: skip
    td.update(pack_worlds([world] * b))
    return controller, td.to(device)


def _step_times(step, reps: int, warmup: int, device) -> list[float]:
    """Seconds of each of ``reps`` steps after ``warmup`` (synchronised after each)."""
    for _ in range(warmup):
        step()
    _sync(device)
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        step()
        _sync(device)
        times.append(time.perf_counter() - start)
    return times


def _p50_p99_ms(times: list[float]) -> tuple[float, float]:
    """Nearest-rank 50th and 99th percentiles, ms."""
    ranked = sorted(times)
    return tuple(1e3 * ranked[max(0, -(-len(ranked) * p // 100) - 1)] for p in (50, 99))


def time_learned(n: int, b: int, h: int, device, args) -> dict:
    """Learned mode's timings of one cell: p50 and p99 (ms) of the eager step and, on CUDA,
    of the graphed step (drop-in, without output copies, bare replay)."""
    import torch

    controller, td = _learned_controller(n, b, h, device, args.rollout, args.checkpoint, args.width)
    steps = {"eager": controller}
    if device.type == "cuda":
        from l2o.cuda_graph import CudaGraphController

        steps["graph"] = CudaGraphController(controller)
        steps["noclone"] = CudaGraphController(controller, clone_outputs=False)
    out = {}
    with torch.no_grad():
        for kind, module in steps.items():
            reps = args.reps if kind != "eager" else max(3, args.reps // 10)
            times = _step_times(functools.partial(module, td.clone()), reps, args.warmup, device)
            out[f"{kind}_p50_ms"], out[f"{kind}_p99_ms"] = _p50_p99_ms(times)
        if device.type == "cuda":
            (g,) = steps["graph"]._graphs.values()
            times = _step_times(g.replay, args.reps, args.warmup, device)
            out["replay_p50_ms"], out["replay_p99_ms"] = _p50_p99_ms(times)
    return out


def run_learned(args, device, samples, batches) -> list[dict]:
    """Learned mode: the Franka Obstacles step with the learned_residual rule of the
    preset's shape (the collision cost on the rolled-out states); see :func:`time_learned`."""
    h = args.horizon
    weights = args.checkpoint or f"untrained, width {args.width} (random initial weights)"
    logger.info("Franka Obstacles learned step, H=%d, rollout %s, device %s (%s); weights: %s",
                h, args.rollout, device, _machine(device), weights)  # fmt: skip
    kinds = ["eager"] + (["graph", "noclone", "replay"] if device.type == "cuda" else [])
    logger.info(f"{'B':>5} {'N':>5} " + " ".join(f"{k + ' p50/p99 ms':>21}" for k in kinds))
    rows = []
    for b in batches:
        for n in samples:
            row = {"B": b, "N": n, "H": h, "rollout": args.rollout, "weights": weights}
            row.update(time_learned(n, b, h, device, args))
            rows.append(row)
            cells = [f"{row[k + '_p50_ms']:>10.4f}/{row[k + '_p99_ms']:<10.4f}" for k in kinds]
            logger.info(f"{b:>5} {n:>5} " + " ".join(cells))
    return rows


#: split mode's steps per thread of the horizon-parallel kernels
SPLITS = (1, 2, 3, 5, 8, 15, 30)


def _kernel_ms(launch, device, reps: int, inner: int = 10) -> float:
    """ms per ``launch(stream)``: on CUDA one Warp graph of ``inner`` launches replayed
    ``reps`` times back to back (the kernels' own time, not the host's launch overhead); on
    the CPU the median process CPU time of ``reps`` launches (Warp's CPU kernels run on the
    calling thread; on a shared machine wall time would add the waits for a core)."""
    if device.type != "cuda":
        launch(None)
        times = []
        for _ in range(reps):
            start = time.process_time()
            launch(None)
            times.append(time.process_time() - start)
        return 1e3 * statistics.median(times)
    import torch
    import warp as wp

    from l2o.dynamics.franka import _wp_device

    side = torch.cuda.Stream(device)
    stream = wp.stream_from_torch(side)
    torch.cuda.synchronize(device)
    launch(stream)  # loads the modules and allocates outside the capture
    with wp.ScopedCapture(device=_wp_device(device), stream=stream) as capture:
        for _ in range(inner):
            launch(stream)
    wp.capture_launch(capture.graph, stream=stream)
    torch.cuda.synchronize(device)
    start = time.perf_counter()
    for _ in range(reps):
        wp.capture_launch(capture.graph, stream=stream)
    torch.cuda.synchronize(device)
    return 1e3 * (time.perf_counter() - start) / (reps * inner)


def run_split(args, device, samples, batches) -> list[dict]:
    """Split mode: the fused rollout + reacher cost alone (no copies, no step around it),
    the serial kernel against the horizon-parallel kernels at L = :data:`SPLITS` steps per
    thread (``auto``: :func:`~l2o.kernels.franka_warp_hpar.steps_per_thread`'s choice)."""
    import torch

    from l2o.costs.franka import default_reacher_cost, fused_params
    from l2o.dynamics.franka import FrankaDynamics
    from l2o.kernels import franka_warp_hpar as hpar

    h = args.horizon
    model = FrankaDynamics()
    params, _ = fused_params(default_reacher_cost())
    params = params.to(device)
    splits = [s for s in SPLITS if s <= h]
    clock = "wall time of graph replays" if device.type == "cuda" else "process CPU time"
    logger.info("Franka rollout + cost kernels, H=%d, device %s (%s), ms per call (%s)", h,
                device, _machine(device), clock)  # fmt: skip
    logger.info(f"{'B':>5} {'N':>5} {'serial':>8} " + " ".join(f"{f'L={s}':>8}" for s in splits)
                + f" {'auto L':>6} {'best/serial':>11}")  # fmt: skip
    rows = []
    for b in batches:
        for n in samples:
            state, goal = _problem(b, device)
            g = torch.Generator().manual_seed(0)
            actions = torch.randn(b, n, h, 7, generator=g).to(device)
            out = torch.empty(b, n, device=device)
            reps = max(3, args.reps if b * n <= 8192 else args.reps // 4)

            args_ = (state, actions, goal, None, params, None, out)
            serial = functools.partial(model._launch, *args_)  # called with the stream
            row = {"B": b, "N": n, "H": h, "clock": clock}
            row["serial_ms"] = _kernel_ms(serial, device, reps)
            for s in splits:
                split = functools.partial(hpar.launch, model, *args_, steps=s)
                row[f"L{s}_ms"] = _kernel_ms(split, device, reps)
            row["auto_L"] = hpar.steps_per_thread(b, n, h, device)
            best = min(row[f"L{s}_ms"] for s in splits)
            rows.append(row)
            cells = " ".join(f"{row[f'L{s}_ms']:>8.4f}" for s in splits)
            logger.info(f"{b:>5} {n:>5} {row['serial_ms']:>8.4f} {cells} {row['auto_L']:>6} "
                        f"{best / row['serial_ms']:>11.2f}")  # fmt: skip
    return rows
