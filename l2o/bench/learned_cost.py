"""What a learned step costs against MPPI's at N and at 2N, on the episodes an eval runs.

``l2o bench franka --mode learned_cost --task franka_reacher --samples 2,4,8,16 --batch 150``
builds, as ``l2o eval TASK_l2o --pretrained`` does, tuned MPPI at N and at 2N and the
shipped learner at N (its layers in float32, and in bfloat16 through
``update.matmul_dtype``), all acting on the first state of the test split's episodes
0..B-1 (one batch of B environments, their goals and obstacles included). Each controller
takes ``--warmup`` steps, then the cells are timed in turns of a few steps each, all of
them in every turn, so a shared machine's load falls on every cell alike; a cell's figure
is the median over its ``--reps`` steps (wall and process CPU time). The plant is not
stepped: a step's cost does not depend on where the arm is.

A learned step at N is "cheaper" where its wall time is below MPPI's at 2N: then the
learner's samples-saving is a time-saving too.
"""

from __future__ import annotations

import logging
import statistics
import time

logger = logging.getLogger(__name__)

#: The timed steps of one cell per turn.
STEPS_PER_TURN = 5


def _cells(task_name: str, samples: list[int], b: int, device, dtypes: tuple[str, ...]):
    """(label, N, controller, TensorDict) of every cell: N is the row's sample count (the
    controller of "mppi_2n" has 2N)."""
    from l2o.api import build_controller, experiment_config, make_task, merge, resolve_experiment
    from l2o.config import ConfigError, build
    from l2o.eval.config import EvalConfig
    from l2o.eval.evaluate import method_config, split_task
    from l2o.pretrained import apply_pretrained

    preset = f"{task_name}_l2o"
    config = experiment_config(preset, [f"device={device}"])
    config.eval = apply_pretrained(config.eval, preset)
    methods = build(EvalConfig, config.eval, prefix="eval").methods
    task, seed = split_task(make_task(config), "test", "eval.split")
    td0 = task.make_env(b, seed, str(device)).reset()
    cells = []

    def add(label, method, n, count, extra=None):
        try:
            raw = method_config(config, methods[method], count, None)
        except ConfigError as exc:
            raise ConfigError(f"--mode learned_cost: {method} at N={count}: {exc}") from None
        if extra:
            raw = merge(raw, extra)
        controller = build_controller(resolve_experiment(raw, task=task), task=task)
        controller.eval()
        td = td0.clone()
        controller.reset(td)
        cells.append((label, n, controller, td))

    for n in samples:
        add("mppi", "mppi", n, n)
        add("mppi_2n", "mppi", n, 2 * n)
        for dtype in dtypes:
            add(f"learned_{dtype}", "l2o", n, n, {"update": {"matmul_dtype": dtype}})
    return cells


def run_learned_cost(args, device, samples: list[int], batches: list[int]) -> list[dict]:
    """One row per (B, N): MPPI at N and 2N and the learner at N, ms per step."""
    import torch

    from l2o.bench.franka import _machine, _sync

    dtypes = ("float32", "bfloat16")
    logger.info("%s: learned step against tuned MPPI at N and 2N, device %s (%s)",
                args.task, device, _machine(device))  # fmt: skip
    head = f"{'B':>5} {'N':>5} {'MPPI N':>9} {'MPPI 2N':>9} {'L2O f32':>9} {'L2O bf16':>9}"
    logger.info(head + "   (wall ms per step)")
    rows = []
    for b in batches:
        cells = _cells(args.task, samples, b, device, dtypes)
        wall: dict[tuple, list[float]] = {(label, n): [] for label, n, *_ in cells}
        cpu: dict[tuple, list[float]] = {key: [] for key in wall}
        with torch.no_grad():
            for _label, _n, controller, td in cells:
                for _ in range(args.warmup):
                    controller(td)
            for _turn in range(-(-args.reps // STEPS_PER_TURN)):
                for label, n, controller, td in cells:
                    for _ in range(STEPS_PER_TURN):
                        start, start_cpu = time.perf_counter(), time.process_time()
                        controller(td)
                        _sync(device)
                        wall[label, n].append(time.perf_counter() - start)
                        cpu[label, n].append(time.process_time() - start_cpu)
        for n in samples:
            row = {"task": args.task, "B": b, "N": n}
            for label in ("mppi", "mppi_2n", *(f"learned_{d}" for d in dtypes)):
                row[f"{label}_ms"] = 1e3 * statistics.median(wall[label, n])
                row[f"{label}_cpu_ms"] = 1e3 * statistics.median(cpu[label, n])
            rows.append(row)
            logger.info(f"{b:>5} {n:>5} {row['mppi_ms']:>9.3f} {row['mppi_2n_ms']:>9.3f} "
                        f"{row['learned_float32_ms']:>9.3f} {row['learned_bfloat16_ms']:>9.3f}")  # fmt: skip
    return rows


def markdown_rows(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    """The table's head and cells (``l2o bench franka --table``)."""
    from l2o.bench.franka_table import _ms

    head = ["task", "B", "N", "MPPI at N ms", "MPPI at 2N ms", "learned ms (float32)"]
    head += ["learned ms (bfloat16)", "learned / MPPI at 2N (float32, bfloat16)"]
    lines = []
    for r in rows:
        f32, bf16, double = r["learned_float32_ms"], r["learned_bfloat16_ms"], r["mppi_2n_ms"]
        cells = [r["task"], str(r["B"]), str(r["N"]), _ms(r["mppi_ms"]), _ms(double)]
        cells += [_ms(f32), _ms(bf16), f"{f32 / double:.2f}, {bf16 / double:.2f}"]
        lines.append(cells)
    return head, lines
