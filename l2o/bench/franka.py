"""Franka MPC step time: the Warp kernels against the torch reference, in the same run.

For every B (environments) and N (samples) at horizon H, times one MPC step for all B
environments together (median of ``--reps`` steps after ``--warmup``):

* ``controller`` mode (default when tensordict is installed): the library's
  :class:`~l2o.controller.MPCController` with the Franka Reacher's default sampler (Halton
  knots through a cubic B-spline), MPPI update and cost, model ``franka`` (Warp) or
  ``franka_torch`` (the torch reference: python loop over H, pytorch-kinematics FK);
* ``kernel`` mode (needs only torch and warp, e.g. on a bare GPU machine): a minimal MPPI
  step in plain torch around the same ``rollout_cost`` (fixed Gaussian perturbations,
  clamp, fused rollout + cost, softmax weights, weighted mean, shift);
* ``rollout`` mode: ``rollout_cost`` alone (the fused rollout and costs of all B x N
  samples), i.e. the model's share of a step;
* ``graph`` mode (CUDA only): the same controller as ``controller`` mode (model
  ``franka``) with its whole step captured in one CUDA graph
  (:class:`~l2o.cuda_graph.CudaGraphController`), timed as a drop-in TensorDict module
  (inputs copied in, outputs copied out), without the output copies
  (``clone_outputs=False``), and as the bare graph replay; its peer is the eager
  controller step with the same model (not the torch reference).

The ``--rollout`` option (the Warp model's rollout kernels, every mode) and the
``learned`` and ``split`` modes are described in :mod:`l2o.bench.franka_gpu`.

The torch peer is skipped where B x N exceeds ``--peer-max`` (it takes minutes per step
there on a CPU). Throughput is reported as state-steps per second, B N H / step time.
"""

from __future__ import annotations

import functools
import json
import logging
import platform
import statistics
import time
from datetime import datetime, timezone
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

logger = logging.getLogger(__name__)


def add_arguments(p) -> None:
    p.add_argument("--samples", default="16,32,64,128,256,512", help="sample counts N")
    p.add_argument("--batch", default="1,128", help="environment batch sizes B")
    p.add_argument("--horizon", type=int, default=30, help="H")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    p.add_argument("--mode", default="auto",
                   choices=["auto", "controller", "kernel", "rollout", "graph", "learned", "split",
                            "learned_cost"],
                   help="whole controller step, a minimal torch MPPI step (no "
                   "tensordict), the rollout alone, or the controller step as one CUDA graph; "
                   "learned and split: see l2o.bench.franka_gpu; learned_cost: the shipped "
                   "learner against tuned MPPI at N and 2N, l2o.bench.learned_cost")  # fmt: skip
    p.add_argument("--task", default="franka_reacher",
                   choices=["franka_reacher", "franka_obstacles"],
                   help="learned_cost mode: whose shipped learners and tuned MPPI")  # fmt: skip
    p.add_argument("--reps", type=int, default=20, help="timed steps per cell")
    p.add_argument("--warmup", type=int, default=3, help="untimed steps per cell")
    p.add_argument("--peer-max", type=int, default=4096,
                   help="skip the torch reference where B x N exceeds this")  # fmt: skip
    p.add_argument("--no-peer", action="store_true", help="skip the torch reference")
    p.add_argument("--profile", action="store_true",
                   help="per-stage breakdown of the controller step (l2o.bench.profile)")  # fmt: skip
    p.add_argument("--cpu-threads", type=int, default=0,
                   help="the Warp model's cpu_threads (chunks of a CPU launch run concurrently; "
                   "0: the usable cores, 1: one launch)")  # fmt: skip
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--table", metavar="RESULTS",
                   help="print the Markdown table of an --out file and exit")  # fmt: skip
    from l2o.bench.franka_gpu import add_gpu_arguments

    add_gpu_arguments(p)


def _sync(device: torch.device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _median_step(step, reps: int, warmup: int, device: torch.device) -> float:
    for _ in range(warmup):
        step()
    _sync(device)
    times, cpu, thread = [], [], []
    for _ in range(reps):
        start, start_cpu, start_thread = (
            time.perf_counter(),
            time.process_time(),
            time.thread_time(),
        )
        step()
        _sync(device)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
        thread.append(time.thread_time() - start_thread)
    _LAST_CPU[0] = statistics.median(cpu)
    _LAST_THREAD[0] = statistics.median(thread)
    return statistics.median(times)


#: process CPU time of the last timed cell (median per step): on a shared machine this is
#: what the step costs when it is not descheduled
_LAST_CPU = [0.0]
#: CPU time of the calling thread alone, same cell: with the rollout split over cores
#: (``--cpu-threads``) it leaves out the pool threads' chunks, so it is a lower bound of
#: the step's wall time on free cores (it omits the hand-off's wake-up latency)
_LAST_THREAD = [0.0]
#: Floating-point operations (add, sub, mul, div, sqrt; min/max/abs not counted) of one
#: state-step of the fused rollout kernel with the reacher's cost (no orientation term),
#: counted from ``l2o/kernels/franka_warp.py``: per joint 4 (integration) + 31 (rotate_cs) +
#: 20 (limit, stop, effort, smoothness terms) and 54 (its FK link), then 15 (end effector)
#: + 9 (distance) + 5 (goal term, time, sums): 7 x 109 + 29 = 792.
FLOPS_PER_STATE_STEP = 792
#: the Warp model's ``cpu_threads`` (``--cpu-threads``), set by :func:`run`
_CPU_THREADS = [0]


def _problem(b: int, device):
    """Start states (B, 22) at the ready pose and goals (B, 3) ahead of it."""
    import torch

    from l2o.robots.panda import load_panda

    robot = load_panda()
    g = torch.Generator().manual_seed(0)
    state = torch.zeros(b, 22)
    state[:, :7] = torch.as_tensor(robot.ready, dtype=torch.float32)
    goal = torch.tensor([0.45, 0.1, 0.45]) + 0.1 * torch.randn(b, 3, generator=g)
    return state.to(device), goal.to(device)


def time_controller(backend: str, n, b, h, device, reps: int, warmup: int, rollout="serial"):
    import torch

    controller, td = _franka_controller(backend, n, b, h, device, rollout)

    def step():
        controller(td)

    with torch.no_grad():
        return _median_step(step, reps, warmup, device)


def _franka_controller(backend: str, n: int, b: int, h: int, device, rollout: str = "serial"):
    """The Franka Reacher's controller and a (B,) TensorDict of start states and goals
    (``rollout``: the Warp model's rollout kernels)."""
    import torch

    from l2o.api import build_controller

    config = {
        "task": {"name": "franka_reacher"},
        "dynamics": {"name": backend}
        if backend != "franka"
        else {"name": backend, "cpu_threads": _CPU_THREADS[0], "rollout": rollout},
        "controller": {"num_samples": n, "horizon": h},
        "device": str(device),
    }
    controller = build_controller(config)
    td = controller.reset(batch_size=b)
    state, goal = _problem(b, "cpu")
    td.set("state", state)
    td.set("goal", goal)
    td.set("goal_quat", torch.tensor([[0.0, 1.0, 0.0, 0.0]]).expand(b, 4).clone())
    return controller, td.to(device)


def time_graph(n: int, b: int, h: int, device, reps: int, warmup: int, rollout="serial") -> dict:
    """Graph mode's four timings of one cell (seconds per step, medians): ``graph`` the
    graphed controller as a drop-in module, ``graph_cpu`` its process CPU time,
    ``noclone`` the same without output copies, ``replay`` the bare graph replay, and
    ``eager`` the eager controller step (same model, same inputs)."""
    import torch

    from l2o.cuda_graph import CudaGraphController

    controller, td = _franka_controller("franka", n, b, h, device, rollout)
    graphed = CudaGraphController(controller)
    noclone = CudaGraphController(controller, clone_outputs=False)
    tds = {name: td.clone() for name in ("eager", "graph", "noclone")}
    out = {}
    with torch.no_grad():
        out["eager"] = _median_step(lambda: controller(tds["eager"]), reps, warmup, device)
        out["graph"] = _median_step(lambda: graphed(tds["graph"]), reps, warmup, device)
        out["graph_cpu"] = _LAST_CPU[0]
        out["noclone"] = _median_step(lambda: noclone(tds["noclone"]), reps, warmup, device)
        (g,) = graphed._graphs.values()
        out["replay"] = _median_step(g.replay, reps, warmup, device)
    return out


def run_graph(args, device, samples, batches) -> list[dict]:
    """Graph mode's table (see :func:`time_graph`)."""
    h = args.horizon
    logger.info("Franka MPC step, H=%d, graph mode, rollout %s, device %s (%s)", h, args.rollout,
                device, _machine(device))  # fmt: skip
    logger.info(
        f"{'B':>5} {'N':>5} {'graph ms':>9} {'(cpu ms)':>9} {'noclone':>8} {'replay':>8} "
        f"{'eager ms':>9} {'speed-up':>8} {'graph Gstate/s':>15}"
    )
    rows = []
    for b in batches:
        for n in samples:
            reps = max(3, args.reps if b * n <= 8192 else args.reps // 4)
            t = time_graph(n, b, h, device, reps, args.warmup, args.rollout)
            row = {
                "B": b,
                "N": n,
                "H": h,
                "rollout": args.rollout,
                "graph_ms": 1e3 * t["graph"],
                "graph_cpu_ms": 1e3 * t["graph_cpu"],
                "graph_noclone_ms": 1e3 * t["noclone"],
                "replay_ms": 1e3 * t["replay"],
                "eager_ms": 1e3 * t["eager"],
                "speedup_vs_eager": t["eager"] / t["graph"],
                "graph_state_steps_per_s": b * n * h / t["graph"],
            }
            rows.append(row)
            logger.info(
                f"{b:>5} {n:>5} {row['graph_ms']:>9.3f} {row['graph_cpu_ms']:>9.3f} "
                f"{row['graph_noclone_ms']:>8.3f} {row['replay_ms']:>8.3f} "
                f"{row['eager_ms']:>9.3f} {row['speedup_vs_eager']:>7.1f}x "
                f"{row['graph_state_steps_per_s'] / 1e9:>15.4f}"
            )
    return rows


def time_kernel(backend: str, n: int, b: int, h: int, device, reps, warmup, rollout="serial"):
    import torch

    from l2o.costs.franka import default_reacher_cost

    model = _model(backend, rollout)
    cost = default_reacher_cost()
    state, goal = _problem(b, device)
    context = {"goal": goal}
    g = torch.Generator().manual_seed(0)
    eps = torch.randn(n, h, 7, generator=g).to(device)
    mean = torch.zeros(b, h, 7, device=device)
    std, temperature = 1.0, 1.0
    low, high = model.action_low.to(device), model.action_high.to(device)

    def step():
        nonlocal mean
        controls = torch.maximum(torch.minimum(mean[:, None] + std * eps, high), low)
        costs = model.rollout_cost(state, controls, cost, context)  # (B, N)
        w = torch.softmax(-costs / temperature, dim=-1)
        new = (w[:, :, None, None] * controls).sum(1)
        mean = torch.cat([new[:, 1:], torch.zeros_like(new[:, :1])], 1)

    with torch.no_grad():
        return _median_step(step, reps, warmup, device)


def time_rollout(backend: str, n: int, b: int, h: int, device, reps, warmup, rollout="serial"):
    import torch

    from l2o.costs.franka import default_reacher_cost

    model = _model(backend, rollout)
    cost = default_reacher_cost()
    state, goal = _problem(b, device)
    context = {"goal": goal}
    g = torch.Generator().manual_seed(0)
    controls = torch.randn(b, n, h, 7, generator=g).to(device)

    def step():
        model.rollout_cost(state, controls, cost, context)

    with torch.no_grad():
        return _median_step(step, reps, warmup, device)


def _model(backend: str, rollout: str = "serial"):
    from l2o.dynamics.franka import FrankaConfig, FrankaDynamics, FrankaTorchDynamics

    if backend == "franka":
        return FrankaDynamics(FrankaConfig(cpu_threads=_CPU_THREADS[0], rollout=rollout))
    return FrankaTorchDynamics()


def _machine(device: torch.device) -> str:
    """The GPU (on CUDA), then the CPU's model, architecture and CPU count."""
    import os

    import torch

    from l2o.eval.provenance import cpu_model

    cpu = f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} CPUs"
    if device.type == "cuda":
        return f"{torch.cuda.get_device_name(device)}, {cpu}"
    return cpu


def run(args) -> int:
    if args.table:
        from l2o.bench.franka_table import markdown_table, read

        print(markdown_table(read(args.table)), end="")
        return 0
    import torch

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        logger.error("no CUDA device")
        return 1
    mode = args.mode
    if mode == "auto":
        try:
            import tensordict  # noqa: F401

            mode = "controller"
        except ImportError:
            mode = "kernel"
    _CPU_THREADS[0] = args.cpu_threads
    samples = [int(v) for v in str(args.samples).split(",")]
    batches = [int(v) for v in str(args.batch).split(",")]
    if args.profile:
        from l2o.bench.profile import run_profile

        logger.info("Franka MPC step by stage, H=%d, device %s (%s), ms per step", args.horizon,
                    device, _machine(device))  # fmt: skip
        rows = run_profile(args, device, samples, batches, _franka_controller, logger.info)
        return _finish(args, "profile", device, rows)
    if mode == "graph":
        if device.type != "cuda":
            logger.error("--mode graph needs a CUDA device (--device cuda), got %s", device)
            return 1
        return _finish(args, mode, device, run_graph(args, device, samples, batches))
    if mode == "learned_cost":
        from l2o.bench.learned_cost import run_learned_cost

        return _finish(args, mode, device, run_learned_cost(args, device, samples, batches))
    if mode in ("learned", "split"):
        from l2o.bench.franka_gpu import run_learned, run_split

        runner = run_learned if mode == "learned" else run_split
        return _finish(args, mode, device, runner(args, device, samples, batches))
    timer = {"controller": time_controller, "kernel": time_kernel, "rollout": time_rollout}[mode]
    timer = functools.partial(timer, rollout=args.rollout)
    h = args.horizon
    rows = []
    header = (
        f"{'B':>5} {'N':>5} {'warp ms':>9} {'(cpu ms)':>9} {'(thread)':>9} {'torch ms':>10} "
        f"{'speed-up':>8} "
        f"{'warp Gstate/s':>14} {'warp GFLOP/s':>13}"
    )
    logger.info("Franka MPC step, H=%d, %s mode, rollout %s, device %s (%s)", h, mode,
                args.rollout, device, _machine(device))  # fmt: skip
    logger.info(header)
    for b in batches:
        for n in samples:
            reps = max(3, args.reps if b * n <= 8192 else args.reps // 4)
            warp_s = timer("franka", n, b, h, device, reps, args.warmup)
            warp_cpu_s, warp_thread_s = _LAST_CPU[0], _LAST_THREAD[0]
            torch_s = None
            if not args.no_peer and b * n <= args.peer_max:
                torch_s = timer("franka_torch", n, b, h, device, max(3, reps // 5), 1)
            row = {
                "B": b,
                "N": n,
                "H": h,
                "rollout": args.rollout,
                "warp_ms": 1e3 * warp_s,
                "warp_cpu_ms": 1e3 * warp_cpu_s,
                "warp_thread_ms": 1e3 * warp_thread_s,
                "torch_ms": None if torch_s is None else 1e3 * torch_s,
                "speedup": None if torch_s is None else torch_s / warp_s,
                "warp_state_steps_per_s": b * n * h / warp_s,
                "warp_gflop_per_s": b * n * h * FLOPS_PER_STATE_STEP / warp_s / 1e9,
            }
            rows.append(row)
            t = "skipped" if torch_s is None else f"{1e3 * torch_s:.2f}"
            s = "" if torch_s is None else f"{torch_s / warp_s:.1f}x"
            logger.info(
                f"{b:>5} {n:>5} {1e3 * warp_s:>9.3f} {1e3 * warp_cpu_s:>9.3f} "
                f"{1e3 * warp_thread_s:>9.3f} {t:>10} {s:>8} "
                f"{b * n * h / warp_s / 1e9:>14.4f} {row['warp_gflop_per_s']:>13.2f}"
            )
    return _finish(args, mode, device, rows)


def _finish(args, mode: str, device: torch.device, rows: list[dict]) -> int:
    import torch

    result = {
        "benchmark": "franka",
        "mode": mode,
        "device": str(device),
        "machine": _machine(device),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cpu_threads": args.cpu_threads,
        "rows": rows,
    }
    try:
        import warp

        result["warp"] = warp.config.version
    except ImportError:
        pass
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
    return 0


def main(argv=None) -> int:
    """``python -m l2o.bench.franka`` without the CLI (e.g. on a bare GPU machine)."""
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
