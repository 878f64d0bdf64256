"""Cartpole MPC step time: l2o (Warp and torch backends) against pytorch_mppi's batched MPPI.

All plan with the same RK4 cart-pole model and swing-up cost (running plus terminal) at
the same horizon. The peer is pytorch_mppi's ``MPPI_Batched``, which plans for all B
environments in one call (one dynamics and one cost call per horizon step over B x N
states), eagerly and, with ``--peer-compile``, with its model and cost wrapped in
``torch.compile`` (its own ``compile()``). Its terminal cost is added inside the running
cost at the last step (``MPPI_Batched`` has no terminal-cost hook).

Per cell: median wall time and median process CPU time per control step (all B
environments together) over ``--reps`` steps after ``--warmup`` steps, the same number of
timed steps for every column. On a shared machine the CPU time is what a step costs when
it is not descheduled; the ratios compare columns measured in the same process.
``--table RESULTS`` prints the Markdown table of such a run's ``--out`` file (the docs'
tables are its output, checked by ``tests/test_cartpole_bench_docs.py``).
"""

from __future__ import annotations

import statistics
import time
from typing import TYPE_CHECKING

from l2o.bench import write_result

if TYPE_CHECKING:
    import torch


def add_arguments(p) -> None:

    p.add_argument("--samples", default="8,16,32,64,128,256,512,1024", help="sample counts N")
    p.add_argument("--batch", default="1,30,128", help="environment batch sizes B")
    p.add_argument("--horizon", type=int, default=30, help="H")
    p.add_argument("--reps", type=int, default=20, help="timed steps per cell and column")
    p.add_argument("--warmup", type=int, default=3, help="untimed steps per cell and column")
    p.add_argument("--device", default="cpu", help="torch device of both sides (cpu, cuda)")
    p.add_argument("--no-peer", action="store_true", help="skip pytorch_mppi")
    p.add_argument("--no-torch", action="store_true", help="skip l2o's torch backend")
    p.add_argument("--peer-compile", action="store_true",
                   help="also time pytorch_mppi with its model and cost torch.compile()d")  # fmt: skip
    p.add_argument("--scalar", action="store_true",
                   help="also time l2o's Warp model with cpu_lanes off (one kernel thread "
                        "per sample)")  # fmt: skip
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--table", metavar="RESULTS",
                   help="print the Markdown table of a results file written by --out, "
                        "and time nothing")  # fmt: skip


def median_step(step, reps: int, warmup: int, device: str = "cpu") -> tuple[float, float]:
    """(wall, process CPU) seconds per call of ``step``, medians of ``reps`` timed calls
    (on CUDA each call is followed by a synchronisation, inside the timing)."""
    import torch

    def call():
        step()
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    for _ in range(warmup):
        call()
    wall, cpu = [], []
    for _ in range(reps):
        start, start_cpu = time.perf_counter(), time.process_time()
        call()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def _states(b: int) -> torch.Tensor:
    import torch

    return torch.randn(b, 4, generator=torch.Generator().manual_seed(0)) * 0.5


def time_l2o(
    n: int, b: int, horizon: int, backend: str, reps: int, warmup: int, device="cpu", lanes=True
):
    import torch

    from l2o.api import build_controller, experiment_config

    config = experiment_config(
        "cartpole",
        [
            f"controller.num_samples={n}",
            f"controller.horizon={horizon}",
            f"task.dynamics.backend={backend}",
            f"task.dynamics.cpu_lanes={str(lanes).lower()}",
            f"device={device}",
        ],
    )
    controller = build_controller(config)
    td = controller.reset(batch_size=b)
    td.set("state", _states(b))
    td = td.to(device)

    with torch.no_grad():
        return median_step(lambda: controller(td), reps, warmup, device)


def make_peer(n: int, b: int, horizon: int, compile_: bool = False, device: str = "cpu"):
    """pytorch_mppi's ``MPPI_Batched`` on l2o's cart-pole model and cost, or None when
    pytorch_mppi is not installed."""
    import torch

    try:
        from pytorch_mppi.mppi import MPPI_Batched
    except ImportError:
        return None
    from l2o.costs.cartpole import CartpoleSwingupCost
    from l2o.dynamics.cartpole import CartpoleDynamics

    dynamics = CartpoleDynamics(CartpoleDynamics.Config(backend="torch"))
    cost = CartpoleSwingupCost(CartpoleSwingupCost.Config())
    last = horizon - 1

    def run_cost(state, action):  # (B N, 4), (B N, 1) -> (B N,)
        return cost.running(state[None, :, None], action[None, :, None], None)[0, :, 0]

    def terminal_cost(state):  # (B N, 4) -> (B N,)
        return cost.terminal(state[None], None)[0]

    model = dynamics.step
    if compile_:
        # every cell compiles afresh: the compiled functions' code objects are shared
        # across cells, and past torch's recompile limit (8 input shapes) they would run
        # eagerly
        torch._dynamo.reset()
        # what MPPI_Batched.compile() does, with the step index kept out of the compiled
        # functions (an int argument would recompile them for every step)
        model, run_cost, terminal_cost = (
            torch.compile(f, dynamic=False) for f in (model, run_cost, terminal_cost)
        )

    def step(state, action, t):  # (B N, 4), (B N, 1) -> (B N, 4)
        return model(state, action)

    def running_cost(state, action, t):  # (B N, 4), (B N, 1) -> (B N,)
        c = run_cost(state, action)
        return c + terminal_cost(state) if t == last else c

    high = dynamics.action_high.to(device)
    peer = MPPI_Batched(
        step,
        running_cost,
        4,
        torch.tensor([[25.0]]),
        num_envs=b,
        num_samples=n,
        horizon=horizon,
        lambda_=1.0,
        u_min=-high,
        u_max=high,
        step_dependent_dynamics=True,
        device=device,
    )
    return peer


def time_peer(n, b, horizon, reps, warmup, compile_: bool = False, device: str = "cpu"):
    import torch

    peer = make_peer(n, b, horizon, compile_, device)
    if peer is None:
        return None
    states = _states(b).to(device)
    with torch.no_grad():
        return median_step(lambda: peer.command(states), reps, warmup, device)


def _ms(t) -> float | None:
    return None if t is None else 1e3 * t


def _fmt(ms: float) -> str:
    return f"{ms:.3f}" if ms < 1 else f"{ms:.2f}" if ms < 100 else f"{ms:.1f}"


def _ratio(peer_ms: float, l2o_ms: float) -> str:
    """Another column's time over l2o's, in bold where l2o is the slower."""
    r = peer_ms / l2o_ms
    return f"**{r:.2f}x**" if r < 1 else f"{r:.2f}x"


def markdown_table(result: dict) -> str:
    """The Markdown table of a results record (:func:`run`'s ``--out`` JSON): per (B, N)
    the wall and CPU ms of l2o (Warp) and of each other column timed (l2o with the scalar
    kernel, the peers), and its CPU time over l2o's."""
    rows = result["rows"]
    peers = [(k, name) for k, name in (("pytorch_mppi", "MPPI_Batched"),
             ("pytorch_mppi_compiled", "compiled")) if any(r[f"{k}_ms"] is not None
             for r in rows)]  # fmt: skip
    scalar = any(r.get("l2o_warp_scalar_ms") is not None for r in rows)
    peers = [("l2o_warp_scalar", "l2o scalar")] * scalar + peers
    head = ["B", "N", "l2o wall ms", "l2o CPU ms"]
    for _, name in peers:
        head += [f"{name} wall ms", f"{name} CPU ms"]
    head += [f"{name} / l2o (CPU)" for _, name in peers]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["B"]), str(r["N"]), _fmt(r["l2o_warp_ms"]), _fmt(r["l2o_warp_cpu_ms"])]
        for k, _ in peers:
            cells += [_fmt(r[f"{k}_ms"]), _fmt(r[f"{k}_cpu_ms"])]
        cells += [_ratio(r[f"{k}_cpu_ms"], r["l2o_warp_cpu_ms"]) for k, _ in peers]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(args) -> int:
    import torch

    if args.table:
        import json

        from l2o.config import ConfigError

        try:
            with open(args.table) as fh:
                result = json.load(fh)
        except (OSError, ValueError) as exc:
            raise ConfigError(
                f"--table: cannot read {args.table} as a results file ({exc})"
            ) from None
        if result.get("benchmark") != "cartpole":
            raise ConfigError(f"--table: {args.table} holds no cartpole benchmark results")
        print(markdown_table(result), end="")
        return 0
    from l2o.eval.samples import parse_samples

    samples, batches = parse_samples(args.samples), parse_samples(args.batch, "--batch")
    dev = str(args.device)
    rows = []
    cols = ["l2o warp", "l2o scalar", "l2o torch", "pytorch_mppi", "compiled"]
    print(
        f"{'B':>4} {'N':>5} "
        + " ".join(f"{c + ' ms':>14} {'(cpu)':>8}" for c in cols)
        + f" {'peer/warp':>9} {'(cpu)':>6}"
    )
    for b in batches:
        for n in samples:
            timed = {
                "l2o_warp": time_l2o(n, b, args.horizon, "warp", args.reps, args.warmup, dev),
                "l2o_warp_scalar": time_l2o(
                    n, b, args.horizon, "warp", args.reps, args.warmup, dev, lanes=False
                )
                if args.scalar
                else None,
                "l2o_torch": None
                if args.no_torch
                else time_l2o(n, b, args.horizon, "torch", args.reps, args.warmup, dev),
                "pytorch_mppi": None
                if args.no_peer
                else time_peer(n, b, args.horizon, args.reps, args.warmup, device=dev),
                "pytorch_mppi_compiled": time_peer(
                    n, b, args.horizon, args.reps, args.warmup, compile_=True, device=dev
                )
                if args.peer_compile and not args.no_peer
                else None,
            }
            row = {"B": b, "N": n, "H": args.horizon, "reps": args.reps}
            for name, t in timed.items():
                row[f"{name}_ms"] = None if t is None else _ms(t[0])
                row[f"{name}_cpu_ms"] = None if t is None else _ms(t[1])
            warp, peer = timed["l2o_warp"], timed["pytorch_mppi"]
            row["speedup"] = None if peer is None else peer[0] / warp[0]
            row["speedup_cpu"] = None if peer is None else peer[1] / max(warp[1], 1e-9)
            rows.append(row)
            cells = []
            for t in timed.values():
                cells.append("-".rjust(14) + " " + "-".rjust(8) if t is None else
                             f"{1e3 * t[0]:>14.3f} {1e3 * t[1]:>8.3f}")  # fmt: skip
            ratio = "-" if peer is None else f"{row['speedup']:.1f}x"
            ratio_cpu = "-" if peer is None else f"{row['speedup_cpu']:.1f}x"
            print(f"{b:>4} {n:>5} " + " ".join(cells) + f" {ratio:>9} {ratio_cpu:>6}", flush=True)
    result = write_result("cartpole", rows, args.out, threads=torch.get_num_threads(), device=dev)
    print(f"machine: {result['machine']}; torch threads {result['threads']}; {result['date']}")
    return 0
