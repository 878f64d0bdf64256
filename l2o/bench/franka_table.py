"""Markdown tables of ``l2o bench franka --out`` files, as docs/benchmarks.md shows them.

``l2o bench franka --table RESULTS`` prints the table of one results file: per-stage CPU
times for a ``--profile`` run, the learned and MPPI steps of a ``--mode learned_cost`` run
(:mod:`l2o.bench.learned_cost`), else wall, process-CPU and calling-thread times per cell,
with the torch reference and the state-steps/s and GFLOP/s where the file has them.
"""

from __future__ import annotations

import json
from pathlib import Path

from l2o.config import ConfigError

#: Profile stages, in the step's order (``l2o.bench.profile`` says what each holds).
STAGES = ("episodes", "sample", "candidates", "rollout", "update", "action", "shift", "write")


def _ms(value: float | None) -> str:
    """Milliseconds to 4 significant digits (3 decimals below 10)."""
    if value is None:
        return "skipped"
    return f"{value:.3f}" if value < 10 else f"{value:.4g}"


def read(path: str | Path) -> dict:
    """A franka benchmark's results file, or a one-line error naming it."""
    try:
        result = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--table: cannot read {path} as a results file ({exc})") from None
    if result.get("benchmark") != "franka" or "rows" not in result:
        raise ConfigError(f"--table: {path} holds no franka benchmark results")
    return result


def markdown_table(result: dict) -> str:
    """The Markdown table of one results file (module docstring)."""
    rows = result["rows"]
    if result.get("mode") == "learned_cost":
        from l2o.bench.learned_cost import markdown_rows

        head, lines = markdown_rows(rows)
    elif result.get("mode") == "profile":
        head = ["B", "N", "step", *STAGES, "host", "not rollout", "not rollout (wall)", "ATen ops"]
        lines = []
        for r in rows:
            cells = [str(r["B"]), str(r["N"]), _ms(r["forward_ms"])]
            cells += [_ms(r[f"{s}_ms"]) for s in STAGES]
            cells += [_ms(max(r["host_ms"], 0.0)), f"{100 * r['non_rollout_share']:.1f} %"]
            cells += [f"{100 * r['non_rollout_share_wall']:.1f} %", str(r["aten_ops"])]
            lines.append(cells)
    else:
        head = ["B", "N", "wall ms", "CPU ms", "thread ms", "torch reference ms", "speed-up"]
        head += ["Gstate-steps/s", "GFLOP/s"]
        lines = []
        for r in rows:
            speedup = r.get("speedup")
            cells = [str(r["B"]), str(r["N"]), _ms(r["warp_ms"]), _ms(r.get("warp_cpu_ms"))]
            cells += [_ms(r.get("warp_thread_ms")), _ms(r.get("torch_ms"))]
            cells += [f"{speedup:.1f}x" if speedup else ""]
            steps, flops = r.get("warp_state_steps_per_s"), r.get("warp_gflop_per_s")
            cells += [f"{steps / 1e9:.4f}" if steps else "", f"{flops:.1f}" if flops else ""]
            lines.append(cells)
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(cells) + " |" for cells in lines]
    return "\n".join(out) + "\n"
